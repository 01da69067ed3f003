//! Model inputs sampled from a photo: squares turned to a body's or a
//! face's own up, bilinear, black where they run past the photo's edge.

use image::{Rgb, RgbImage};

/// A model's input square of `size` pixels sampled from the photo through
/// `back` (a crop pixel's centre to photo pixels), bilinear, black outside
/// the photo.
pub fn turned_crop(image: &RgbImage, size: u32, back: impl Fn(f64, f64) -> (f64, f64)) -> RgbImage {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let px = |x: i64, y: i64| -> [f64; 3] {
        if x < 0 || y < 0 || x >= w || y >= h {
            return [0.0; 3];
        }
        let p = image.get_pixel(x as u32, y as u32).0;
        [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
    };
    RgbImage::from_fn(size, size, |u, v| {
        let (x, y) = back(f64::from(u) + 0.5, f64::from(v) + 0.5);
        let (x, y) = (x - 0.5, y - 0.5);
        let (fx, fy) = (x.floor(), y.floor());
        let (ax, ay) = (x - fx, y - fy);
        let (ix, iy) = (fx as i64, fy as i64);
        let (p00, p10, p01, p11) = (
            px(ix, iy),
            px(ix + 1, iy),
            px(ix, iy + 1),
            px(ix + 1, iy + 1),
        );
        let mut out = [0u8; 3];
        for c in 0..3 {
            let top = p00[c] * (1.0 - ax) + p10[c] * ax;
            let bottom = p01[c] * (1.0 - ax) + p11[c] * ax;
            out[c] = (top * (1.0 - ay) + bottom * ay).round().clamp(0.0, 255.0) as u8;
        }
        Rgb(out)
    })
}
