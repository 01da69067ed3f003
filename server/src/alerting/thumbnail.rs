//! The small photo a channel marked for thumbnails gets with a
//! notification: the analysed photo scaled to at most [`MAX_SIDE_PX`] a
//! side, every person in it pixelated into blocks (their box grown by a
//! tenth on each side, so an arm or hair at the edge goes too), as a JPEG.
//! Channels not so marked get no photo at all.

use image::{GenericImageView, ImageEncoder, RgbImage};

/// The thumbnail's longest side, pixels.
pub const MAX_SIDE_PX: u32 = 320;
/// JPEG quality, 1 to 100.
const QUALITY: u8 = 70;
/// A person's box is split into about this many blocks across its shorter side.
const BLOCKS_ACROSS: u32 = 6;
/// The smallest block side, thumbnail pixels.
const MIN_BLOCK_PX: u32 = 6;

/// A person's box in the original photo, pixels: `[xmin, ymin, xmax, ymax]`.
pub type PersonBox = [f64; 4];

/// The thumbnail of `photo` with `people` pixelated; why not, when the
/// photo cannot be read.
pub fn make(photo: &[u8], people: &[PersonBox]) -> Result<Vec<u8>, String> {
    let img =
        image::load_from_memory(photo).map_err(|e| format!("the photo cannot be read: {e}"))?;
    let (w, h) = img.dimensions();
    if w == 0 || h == 0 {
        return Err("the photo is empty".into());
    }
    let scale = (f64::from(MAX_SIDE_PX) / f64::from(w.max(h))).min(1.0);
    let (tw, th) = (
        ((f64::from(w) * scale).round() as u32).max(1),
        ((f64::from(h) * scale).round() as u32).max(1),
    );
    let mut small: RgbImage = image::imageops::resize(
        &img.to_rgb8(),
        tw,
        th,
        image::imageops::FilterType::Triangle,
    );
    for b in people {
        pixelate(&mut small, b, scale);
    }
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, QUALITY)
        .write_image(small.as_raw(), tw, th, image::ExtendedColorType::Rgb8)
        .map_err(|e| format!("the thumbnail cannot be encoded: {e}"))?;
    Ok(out)
}

/// Replaces the box (original pixels, scaled by `scale`, grown by a tenth)
/// with blocks of its mean colour.
fn pixelate(img: &mut RgbImage, b: &PersonBox, scale: f64) {
    let (w, h) = img.dimensions();
    if !b.iter().all(|v| v.is_finite()) || b[2] <= b[0] || b[3] <= b[1] {
        return;
    }
    let (gx, gy) = ((b[2] - b[0]) * 0.1, (b[3] - b[1]) * 0.1);
    let clamp = |v: f64, max: u32| (v * scale).round().clamp(0.0, f64::from(max)) as u32;
    let (x0, y0) = (clamp(b[0] - gx, w), clamp(b[1] - gy, h));
    let (x1, y1) = (clamp(b[2] + gx, w), clamp(b[3] + gy, h));
    if x1 <= x0 || y1 <= y0 {
        return;
    }
    let block = ((x1 - x0).min(y1 - y0) / BLOCKS_ACROSS).max(MIN_BLOCK_PX);
    for by in (y0..y1).step_by(block as usize) {
        for bx in (x0..x1).step_by(block as usize) {
            let (ex, ey) = ((bx + block).min(x1), (by + block).min(y1));
            let mut sum = [0u64; 3];
            let mut n = 0u64;
            for y in by..ey {
                for x in bx..ex {
                    let p = img.get_pixel(x, y).0;
                    for c in 0..3 {
                        sum[c] += u64::from(p[c]);
                    }
                    n += 1;
                }
            }
            let mean = image::Rgb(sum.map(|s| (s / n.max(1)) as u8));
            for y in by..ey {
                for x in bx..ex {
                    img.put_pixel(x, y, mean);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 640x480 photo of fine noise: every detail shows.
    fn noise() -> Vec<u8> {
        let mut state = 0x2545_f491_u32;
        let img = RgbImage::from_fn(640, 480, |_, _| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            image::Rgb([state as u8, (state >> 8) as u8, (state >> 16) as u8])
        });
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(img.as_raw(), 640, 480, image::ExtendedColorType::Rgb8)
            .expect("png");
        out
    }

    /// The mean difference between horizontal neighbours in a region.
    fn detail(img: &RgbImage, x0: u32, y0: u32, x1: u32, y1: u32) -> f64 {
        let mut sum = 0.0;
        let mut n = 0.0;
        for y in y0..y1 {
            for x in x0..x1 - 1 {
                let (a, b) = (img.get_pixel(x, y).0, img.get_pixel(x + 1, y).0);
                sum += f64::from((i16::from(a[0]) - i16::from(b[0])).unsigned_abs());
                n += 1.0;
            }
        }
        sum / n
    }

    #[test]
    fn a_person_is_pixelated_and_the_rest_of_the_small_photo_kept() {
        let jpeg = make(&noise(), &[[200.0, 100.0, 400.0, 400.0]]).expect("made");
        assert_eq!(&jpeg[..2], &[0xff, 0xd8], "a JPEG");
        let t = image::load_from_memory(&jpeg).expect("reads").to_rgb8();
        assert_eq!(t.dimensions(), (320, 240));
        // The person (100..200 x 50..200 at half scale, inside its grown box)
        // is flat blocks; the rest keeps its detail.
        let person = detail(&t, 110, 60, 190, 190);
        let rest = detail(&t, 10, 10, 80, 230);
        assert!(person * 4.0 < rest, "person {person:.1}, rest {rest:.1}");
        assert!(jpeg.len() < 40_000, "{} bytes", jpeg.len());
    }

    #[test]
    fn a_photo_that_cannot_be_read_is_said_and_odd_boxes_are_skipped() {
        assert!(
            make(b"not a photo", &[])
                .unwrap_err()
                .contains("cannot be read")
        );
        let ok = make(
            &noise(),
            &[
                [f64::NAN, 0.0, 1.0, 1.0],
                [500.0, 10.0, 100.0, 20.0],
                [-50.0, -50.0, 10_000.0, 10_000.0],
            ],
        );
        assert!(ok.is_ok(), "an odd box is no failure");
    }
}
