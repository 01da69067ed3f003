//! A photo made ready for a model: people pixelated when the endpoint is
//! not on this machine (or when asked), at most 1024 px a side, as a JPEG
//! data URL, with the hash of the original for the record.

use super::client::ImagePart;
use base64::Engine;
use image::{RgbImage, imageops};
use mars_core::semantic::PhotoSent;

/// Longest side sent, pixels.
pub const MAX_SIDE_PX: u32 = 1024;
/// Pixelation cell, pixels of the sent image.
const CELL_PX: u32 = 12;

/// Pixelates each box (image pixels of `img`): a person cannot be recognised,
/// that a person is there still shows.
pub fn pixelate(img: &mut RgbImage, boxes: &[[f64; 4]]) {
    let (w, h) = img.dimensions();
    for b in boxes {
        let x0 = (b[0].max(0.0) as u32).min(w);
        let y0 = (b[1].max(0.0) as u32).min(h);
        let x1 = (b[2].ceil().max(0.0) as u32).min(w);
        let y1 = (b[3].ceil().max(0.0) as u32).min(h);
        let mut y = y0;
        while y < y1 {
            let mut x = x0;
            let ch = CELL_PX.min(y1 - y);
            while x < x1 {
                let cw = CELL_PX.min(x1 - x);
                let mut sum = [0u64; 3];
                for yy in y..y + ch {
                    for xx in x..x + cw {
                        let p = img.get_pixel(xx, yy).0;
                        for c in 0..3 {
                            sum[c] += u64::from(p[c]);
                        }
                    }
                }
                let n = u64::from(cw * ch).max(1);
                let avg = image::Rgb([(sum[0] / n) as u8, (sum[1] / n) as u8, (sum[2] / n) as u8]);
                for yy in y..y + ch {
                    for xx in x..x + cw {
                        img.put_pixel(xx, yy, avg);
                    }
                }
                x += cw;
            }
            y += ch;
        }
    }
}

/// The image as sent: shrunk to at most [`MAX_SIDE_PX`] a side, then the
/// people's boxes pixelated in its pixels, so each cell is [`CELL_PX`] wide
/// in what the model sees (pixelating first and shrinking after left cells
/// of a few pixels, and faces recognisable).
fn sent_image(photo: &RgbImage, people: &[[f64; 4]], blur: bool) -> RgbImage {
    let (w, h) = photo.dimensions();
    let scale = f64::from(MAX_SIDE_PX) / f64::from(w.max(h).max(1));
    let (mut img, scale) = if scale < 1.0 {
        let nw = ((f64::from(w) * scale).round() as u32).max(1);
        let nh = ((f64::from(h) * scale).round() as u32).max(1);
        (
            imageops::resize(photo, nw, nh, imageops::FilterType::Triangle),
            scale,
        )
    } else {
        (photo.clone(), 1.0)
    };
    if blur {
        let scaled: Vec<[f64; 4]> = people
            .iter()
            .map(|b| [b[0] * scale, b[1] * scale, b[2] * scale, b[3] * scale])
            .collect();
        pixelate(&mut img, &scaled);
    }
    img
}

/// Prepares `photo` (decoded from the bytes whose hash is `hash`); `people`
/// are the boxes of people in its pixels, pixelated when `blur`.
pub fn prepare(
    photo: &RgbImage,
    hash: &str,
    people: &[[f64; 4]],
    blur: bool,
) -> Result<ImagePart, String> {
    let img = sent_image(photo, people, blur);
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
        .encode_image(&img)
        .map_err(|e| format!("encoding the photo for the model: {e}"))?;
    Ok(ImagePart {
        data_url: format!(
            "data:image/jpeg;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&jpeg)
        ),
        sent: PhotoSent {
            hash: hash.to_owned(),
            people_blurred: blur && !people.is_empty(),
        },
        size_px: img.dimensions(),
    })
}

/// The photo of a perceived scene for the risk agent: the scene's people
/// and `also` (boxes in px, such as the ones a detector found that the
/// scene does not list) pixelated when `blur`; `None` when it cannot be
/// encoded.
pub fn for_scene(
    scene: &mars_core::SceneDescription,
    also: &[[f64; 4]],
    photo: &RgbImage,
    hash: &str,
    blur: bool,
) -> Option<ImagePart> {
    let people: Vec<[f64; 4]> = scene
        .objects
        .iter()
        .filter(|o| o.category == mars_core::scene::Category::Person)
        .filter_map(|o| o.box_px.map(Into::into))
        .chain(also.iter().copied())
        .collect();
    prepare(photo, hash, &people, blur).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn people_are_pixelated_in_the_pixels_that_are_sent() {
        // A large photo of fine noise, shrunk 4 times on the way out.
        let mut seed = 7u32;
        let photo = RgbImage::from_fn(4096, 4096, |_, _| {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            let v = (seed >> 16) as u8;
            image::Rgb([v, v.wrapping_mul(3), v.wrapping_mul(7)])
        });
        let sent = sent_image(&photo, &[[1024.0, 1024.0, 2048.0, 2048.0]], true);
        assert_eq!(sent.dimensions(), (MAX_SIDE_PX, MAX_SIDE_PX));
        // The box is (256, 256)-(512, 512) there: whole cells of CELL_PX.
        let (x, y) = (256 + CELL_PX, 256 + CELL_PX);
        let cell = sent.get_pixel(x, y);
        for d in 1..CELL_PX {
            assert_eq!(
                sent.get_pixel(x + d, y + d),
                cell,
                "a cell is {CELL_PX} px sent"
            );
        }
        // Outside the box the detail stays.
        assert_ne!(sent.get_pixel(100, 100), sent.get_pixel(101, 101));
    }

    #[test]
    fn a_pixelated_box_loses_its_detail_and_the_rest_stays() {
        let mut img = RgbImage::from_fn(64, 64, |x, y| {
            if (x + y) % 2 == 0 {
                image::Rgb([255, 255, 255])
            } else {
                image::Rgb([0, 0, 0])
            }
        });
        let before = img.clone();
        pixelate(&mut img, &[[0.0, 0.0, 24.0, 24.0]]);
        // Inside: each 12x12 cell is one grey; outside: untouched.
        assert_eq!(img.get_pixel(0, 0), img.get_pixel(11, 11));
        assert_ne!(img.get_pixel(0, 0), before.get_pixel(0, 0));
        assert_eq!(img.get_pixel(40, 40), before.get_pixel(40, 40));
        let part = prepare(&before, "abc", &[[0.0, 0.0, 24.0, 24.0]], true).expect("prepared");
        assert!(part.data_url.starts_with("data:image/jpeg;base64,"));
        assert!(part.sent.people_blurred);
        let part = prepare(&before, "abc", &[[0.0, 0.0, 24.0, 24.0]], false).expect("prepared");
        assert!(!part.sent.people_blurred);
    }
}
