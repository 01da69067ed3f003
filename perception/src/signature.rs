//! A frame's signature: the photo decoded with the upload limits and
//! averaged into 32x24 cells of red, green and blue, what a watched viewpoint's frames are
//! compared by ([`mars_core::watch`]). About a decode's cost: no model runs.

use crate::image_input::{ImageError, decode_image};
use mars_core::watch::{SIGNATURE_H, SIGNATURE_W, Signature};

/// The signature of an encoded photo (JPEG, PNG or WebP).
pub fn signature(bytes: &[u8]) -> Result<Signature, ImageError> {
    let img = decode_image(bytes)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut sums = vec![0u64; Signature::LEN];
    let mut counts = vec![0u64; SIGNATURE_W * SIGNATURE_H];
    // Each pixel's cell, by column, worked out once.
    let column: Vec<usize> = (0..w).map(|x| x * SIGNATURE_W / w).collect();
    for (y, row) in img.as_raw().chunks_exact(w * 3).enumerate() {
        let first = (y * SIGNATURE_H / h) * SIGNATURE_W;
        for (px, cx) in row.chunks_exact(3).zip(&column) {
            let cell = first + cx;
            for (c, v) in px.iter().enumerate() {
                sums[cell * 3 + c] += u64::from(*v);
            }
            counts[cell] += 1;
        }
    }
    let cells = sums
        .iter()
        .enumerate()
        .map(|(i, s)| (s / counts[i / 3].max(1)) as u8)
        .collect();
    Signature::new(cells).map_err(|e| ImageError::Corrupt(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageFormat, Rgb, RgbImage};

    fn jpeg(img: &RgbImage) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, ImageFormat::Jpeg).expect("encodes");
        out.into_inner()
    }

    #[test]
    fn the_same_room_is_unchanged_and_a_person_on_its_floor_is_a_change() {
        // A room: a gradient wall over a darker floor.
        let room = RgbImage::from_fn(640, 480, |x, y| {
            if y > 300 {
                Rgb([90, 70, 50])
            } else {
                Rgb([180, 180, (150 + x / 8) as u8])
            }
        });
        let a = signature(&jpeg(&room)).expect("decodes");
        // The same room re-encoded is within noise.
        let mut again = room.clone();
        again.put_pixel(10, 10, Rgb([0, 0, 0]));
        let b = signature(&jpeg(&again)).expect("decodes");
        assert!(!b.compare(&a).changed(), "{}", b.compare(&a));
        // A person lying on the floor: a 160 x 40 px figure.
        let mut fallen = room.clone();
        for y in 380..420 {
            for x in 200..360 {
                fallen.put_pixel(x, y, Rgb([200, 40, 40]));
            }
        }
        let c = signature(&jpeg(&fallen)).expect("decodes");
        assert!(c.compare(&a).changed(), "{}", c.compare(&a));
        assert!(signature(b"not an image").is_err());
    }
}
