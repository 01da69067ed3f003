//! Photos shrunk to a model's input size. A phone's photo (4032 x 3024
//! pixels) is ten times a model's input or more, and the image crate's
//! filters cost in proportion to the source's pixels times the filter's
//! reach, which grows with the ratio: five models' resizes took most of a
//! second on such a photo. So a photo at least twice [`MIN_LEFT`] times the
//! size asked for is first averaged down in whole blocks of pixels, which
//! reads each source pixel once, to no less than [`MIN_LEFT`] times that
//! size; the filter then does the last, smooth step. A photo smaller than
//! that goes to the filter as it is, so its result is the filter's alone.

use image::{RgbImage, imageops};

pub use image::imageops::FilterType;

/// The block step leaves at least this many times the size asked for.
pub const MIN_LEFT: u32 = 3;

/// `image` resized to `width` x `height` pixels with `filter`.
pub fn resize(image: &RgbImage, width: u32, height: u32, filter: FilterType) -> RgbImage {
    resize_region(
        image,
        (0, 0, image.width(), image.height()),
        width,
        height,
        filter,
    )
}

/// The region `(x, y, w, h)` of `image` (pixels, clamped to the image)
/// resized to `width` x `height` pixels with `filter`, without copying the
/// region first.
pub fn resize_region(
    image: &RgbImage,
    (x, y, w, h): (u32, u32, u32, u32),
    width: u32,
    height: u32,
    filter: FilterType,
) -> RgbImage {
    let x = x.min(image.width());
    let y = y.min(image.height());
    let w = w.min(image.width() - x);
    let h = h.min(image.height() - y);
    let k = block(w, h, width, height);
    if k < 2 {
        let view = imageops::crop_imm(image, x, y, w, h);
        return imageops::resize(&*view, width, height, filter);
    }
    let small = block_average(image, (x, y, w, h), k);
    imageops::resize(&small, width, height, filter)
}

/// The block side for shrinking `w` x `h` towards `width` x `height`: the
/// largest that leaves [`MIN_LEFT`] times the size asked for on both axes
/// (1: no block step).
fn block(w: u32, h: u32, width: u32, height: u32) -> u32 {
    let along = |from: u32, to: u32| from / to.max(1).saturating_mul(MIN_LEFT);
    along(w, width).min(along(h, height)).max(1)
}

/// The mean of each `k` x `k` block of the region, rounded; a block cut by
/// the region's right or bottom edge is the mean of the pixels it holds.
fn block_average(image: &RgbImage, (x, y, w, h): (u32, u32, u32, u32), k: u32) -> RgbImage {
    let (ow, oh) = (w.div_ceil(k), h.div_ceil(k));
    let stride = image.width() as usize * 3;
    let raw = image.as_raw();
    let mut out = Vec::with_capacity(ow as usize * oh as usize * 3);
    let mut sums = vec![0u32; ow as usize * 3];
    for by in 0..oh {
        sums.iter_mut().for_each(|s| *s = 0);
        let rows = k.min(h - by * k);
        for row in 0..rows {
            let start = (y + by * k + row) as usize * stride + x as usize * 3;
            let line = &raw[start..start + w as usize * 3];
            for (sum, run) in sums.chunks_exact_mut(3).zip(line.chunks(k as usize * 3)) {
                let (mut r, mut g, mut b) = (0u32, 0u32, 0u32);
                for px in run.chunks_exact(3) {
                    r += u32::from(px[0]);
                    g += u32::from(px[1]);
                    b += u32::from(px[2]);
                }
                sum[0] += r;
                sum[1] += g;
                sum[2] += b;
            }
        }
        for bx in 0..ow {
            let n = k.min(w - bx * k) * rows;
            for c in 0..3 {
                let s = sums[bx as usize * 3 + c];
                out.push(((s + n / 2) / n) as u8);
            }
        }
    }
    RgbImage::from_raw(ow, oh, out).unwrap_or_else(|| RgbImage::new(ow, oh))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_photo_gets_the_filter_alone_and_a_large_one_the_same_picture() {
        let photo = RgbImage::from_fn(640, 480, |x, y| {
            image::Rgb([(x % 251) as u8, (y % 241) as u8, 7])
        });
        // Under three times the size asked for: exactly the filter's result.
        assert_eq!(
            resize(&photo, 416, 312, FilterType::Triangle),
            imageops::resize(&photo, 416, 312, FilterType::Triangle)
        );
        assert_eq!(block(640, 480, 416, 312), 1);
        // A phone's photo towards YOLO's 416: blocks of 3, leaving 1344 x 1008.
        assert_eq!(block(4032, 3024, 416, 312), 3);
        assert_eq!(block(4032, 3024, 280, 280), 3);
        assert_eq!(block(4032, 3024, 0, 0), 1008);
        // Flat colour stays flat; each block is its mean, edges included.
        let flat = RgbImage::from_pixel(4000, 3001, image::Rgb([200, 100, 50]));
        let out = resize(&flat, 280, 280, FilterType::Triangle);
        assert_eq!(out.dimensions(), (280, 280));
        assert!(out.pixels().all(|p| p.0 == [200, 100, 50]));
        let two = RgbImage::from_fn(5, 3, |x, _| {
            image::Rgb([if x < 4 { 10 } else { 40 }, 0, 255])
        });
        let b = block_average(&two, (0, 0, 5, 3), 2);
        assert_eq!(b.dimensions(), (3, 2));
        assert_eq!(b.get_pixel(0, 0).0, [10, 0, 255]);
        assert_eq!(b.get_pixel(2, 1).0, [40, 0, 255]);
        // A gradient keeps its shape: the two paths differ by rounding only.
        let big = RgbImage::from_fn(3000, 2400, |x, y| {
            image::Rgb([(x / 12) as u8, (y / 10) as u8, 128])
        });
        let fast = resize(&big, 300, 240, FilterType::Triangle);
        let slow = imageops::resize(&big, 300, 240, FilterType::Triangle);
        let worst = fast
            .as_raw()
            .iter()
            .zip(slow.as_raw())
            .map(|(a, b)| a.abs_diff(*b))
            .max();
        assert!(worst <= Some(2), "{worst:?}");
    }

    #[test]
    fn a_region_is_resized_in_place_and_clamped_to_the_photo() {
        let photo = RgbImage::from_fn(4000, 3000, |x, _| {
            image::Rgb([if x < 2000 { 0 } else { 255 }, 0, 0])
        });
        let right = resize_region(
            &photo,
            (2000, 0, 2000, 3000),
            100,
            100,
            FilterType::Triangle,
        );
        assert!(right.pixels().all(|p| p.0[0] == 255));
        let left = resize_region(
            &photo,
            (0, 1500, 2000, 1500),
            100,
            100,
            FilterType::Triangle,
        );
        assert!(left.pixels().all(|p| p.0[0] == 0));
        // Past the edge: only what is inside the photo.
        let over = resize_region(
            &photo,
            (3000, 2000, 5000, 5000),
            50,
            50,
            FilterType::Triangle,
        );
        assert!(over.pixels().all(|p| p.0[0] == 255));
        // A region under three times the size: the filter's result on the crop.
        let crop = imageops::crop_imm(&photo, 1900, 100, 300, 200).to_image();
        assert_eq!(
            resize_region(
                &photo,
                (1900, 100, 300, 200),
                150,
                100,
                FilterType::Triangle
            ),
            imageops::resize(&crop, 150, 100, FilterType::Triangle)
        );
    }
}
