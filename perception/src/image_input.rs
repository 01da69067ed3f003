//! Decoding uploads: only JPEG, PNG and WebP, with limits on bytes, pixels
//! and memory checked before anything large is allocated.

use image::{ImageFormat, ImageReader, Limits, RgbImage};
use std::io::Cursor;

/// Largest upload, bytes.
pub const MAX_BYTES: usize = 32 * 1024 * 1024;
/// Largest side, pixels.
pub const MAX_SIDE_PX: u32 = 8192;
/// Most pixels of a photo or depth map (40 megapixels: a 8192 x 4883 frame).
pub const MAX_PIXELS: u64 = 40_000_000;
/// Largest decoder allocation, bytes: a small compressed file (a
/// "decompression bomb") can claim gigabytes; it is refused from its header
/// or stopped by this limit.
pub const MAX_ALLOC: u64 = 256 * 1024 * 1024;
/// Decodes running at once in this process; more wait their turn, so a
/// burst of uploads needs at most this many decoders' memory.
pub const MAX_PARALLEL_DECODES: usize = 2;

/// A turn to decode: taken before a decode, given back when dropped.
pub struct DecodeTurn(());

static TURNS: std::sync::Mutex<usize> = std::sync::Mutex::new(0);
static FREED: std::sync::Condvar = std::sync::Condvar::new();

impl DecodeTurn {
    /// Waits (blocking the thread: decodes run on blocking threads) for a turn.
    pub fn take() -> Self {
        let mut busy = TURNS.lock().unwrap_or_else(|p| p.into_inner());
        while *busy >= MAX_PARALLEL_DECODES {
            busy = FREED.wait(busy).unwrap_or_else(|p| p.into_inner());
        }
        *busy += 1;
        DecodeTurn(())
    }
}

impl Drop for DecodeTurn {
    fn drop(&mut self) {
        let mut busy = TURNS.lock().unwrap_or_else(|p| p.into_inner());
        *busy = busy.saturating_sub(1);
        FREED.notify_one();
    }
}

/// Decoder limits for uploads: sides and allocation.
pub fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE_PX);
    limits.max_image_height = Some(MAX_SIDE_PX);
    limits.max_alloc = Some(MAX_ALLOC);
    limits
}

/// Refuses sizes over [`MAX_SIDE_PX`] a side or [`MAX_PIXELS`] in all,
/// from the header, before anything is allocated.
pub fn check_size(width: u32, height: u32) -> Result<(), ImageError> {
    if width == 0 || height == 0 {
        return Err(ImageError::NoPixels { width, height });
    }
    if width > MAX_SIDE_PX
        || height > MAX_SIDE_PX
        || u64::from(width) * u64::from(height) > MAX_PIXELS
    {
        return Err(ImageError::TooLarge { width, height });
    }
    Ok(())
}

/// Why an upload is not a usable image.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// Zero bytes.
    #[error("the file is empty")]
    Empty,
    /// More bytes than allowed.
    #[error("the file is {0} bytes; at most {MAX_BYTES} are accepted")]
    TooManyBytes(usize),
    /// Not JPEG, PNG or WebP.
    #[error("not a JPEG, PNG or WebP image{}", .0.as_ref().map(|f| format!(" (looks like {f})")).unwrap_or_default())]
    Unsupported(Option<String>),
    /// Larger than allowed.
    #[error(
        "the image is {width}x{height} pixels; at most {MAX_SIDE_PX} on a side and {MAX_PIXELS} in all are accepted"
    )]
    TooLarge {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// Within the pixel limits, but its samples (16 bits, an alpha
    /// channel) would need more than [`MAX_ALLOC`] bytes decoded.
    #[error(
        "the image is {width}x{height} pixels, but decoding it would need more than {} MiB (16-bit or transparent images take more): save it as an 8-bit JPEG or PNG",
        MAX_ALLOC / (1024 * 1024)
    )]
    NeedsTooMuchMemory {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// Zero pixels on a side.
    #[error("the image has no pixels ({width}x{height})")]
    NoPixels {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The header or data is damaged.
    #[error("the image is damaged or truncated: {0}")]
    Corrupt(String),
}

fn reader(bytes: &[u8]) -> Result<ImageReader<Cursor<&[u8]>>, ImageError> {
    let r = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ImageError::Corrupt(e.to_string()))?;
    match r.format() {
        Some(ImageFormat::Jpeg | ImageFormat::Png | ImageFormat::WebP) => Ok(r),
        other => Err(ImageError::Unsupported(other.map(|f| format!("{f:?}")))),
    }
}

/// Decodes an upload into 8-bit RGB.
pub fn decode_image(bytes: &[u8]) -> Result<RgbImage, ImageError> {
    if bytes.is_empty() {
        return Err(ImageError::Empty);
    }
    if bytes.len() > MAX_BYTES {
        return Err(ImageError::TooManyBytes(bytes.len()));
    }
    let (width, height) = reader(bytes)?
        .into_dimensions()
        .map_err(|e| ImageError::Corrupt(e.to_string()))?;
    check_size(width, height)?;
    let mut r = reader(bytes)?;
    r.limits(limits());
    let _turn = DecodeTurn::take();
    let img = r.decode().map_err(|e| match e {
        image::ImageError::Limits(_) => ImageError::NeedsTooMuchMemory { width, height },
        e => ImageError::Corrupt(e.to_string()),
    })?;
    Ok(img.to_rgb8())
}

/// Checks an upload by decoding it whole (a truncated or damaged file fails
/// here, not later); returns its MIME type and size in pixels.
pub fn probe(bytes: &[u8]) -> Result<(&'static str, u32, u32), ImageError> {
    let image = decode_image(bytes)?;
    let mime = match reader(bytes)?.format() {
        Some(ImageFormat::Png) => "image/png",
        Some(ImageFormat::WebP) => "image/webp",
        _ => "image/jpeg",
    };
    Ok((mime, image.width(), image.height()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for b in bytes {
            c ^= u32::from(*b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    /// A PNG whose header claims `w` x `h` pixels of 16-bit RGBA, with a few
    /// bytes of data: what a decompression bomb looks like from outside.
    pub(crate) fn claimed_png(w: u32, h: u32, colour: u8) -> Vec<u8> {
        let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut chunk = |kind: &[u8], data: &[u8]| {
            out.extend((data.len() as u32).to_be_bytes());
            let mut body = kind.to_vec();
            body.extend(data);
            out.extend(&body);
            out.extend(crc32(&body).to_be_bytes());
        };
        let mut ihdr = w.to_be_bytes().to_vec();
        ihdr.extend(h.to_be_bytes());
        ihdr.extend([16, colour, 0, 0, 0]);
        chunk(b"IHDR", &ihdr);
        chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]);
        chunk(b"IEND", &[]);
        out
    }

    #[test]
    fn a_header_claiming_too_many_pixels_is_refused_before_decoding() {
        // 8000 x 8000 x 8 bytes = 512 MB claimed by a file of 60 bytes.
        let bomb = claimed_png(8000, 8000, 6);
        assert!(bomb.len() < 100);
        let e = decode_image(&bomb).expect_err("refused");
        assert!(matches!(e, ImageError::TooLarge { .. }), "{e}");
        // Within the sides but over the pixel count.
        assert!(matches!(
            check_size(8192, 8192),
            Err(ImageError::TooLarge { .. })
        ));
        assert!(check_size(8192, 4800).is_ok());
    }

    #[test]
    fn decodes_wait_for_a_turn() {
        let turns: Vec<DecodeTurn> = (0..MAX_PARALLEL_DECODES)
            .map(|_| DecodeTurn::take())
            .collect();
        let (tx, rx) = std::sync::mpsc::channel();
        let waiting = std::thread::spawn(move || {
            let _t = DecodeTurn::take();
            tx.send(()).expect("send");
        });
        assert!(
            rx.recv_timeout(std::time::Duration::from_millis(200))
                .is_err(),
            "a third decode started while two ran"
        );
        drop(turns);
        rx.recv_timeout(std::time::Duration::from_secs(5))
            .expect("the waiting decode got its turn");
        waiting.join().expect("thread");
    }
}

#[cfg(test)]
mod fuzz {
    use super::*;
    use proptest::prelude::*;

    /// A small valid image of a format and size, encoded.
    fn encoded(w: u32, h: u32, format: ImageFormat, seed: u8) -> Vec<u8> {
        let img = RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([seed ^ x as u8, seed.wrapping_add(y as u8), (x * y) as u8])
        });
        let mut out = Cursor::new(Vec::new());
        image::DynamicImage::ImageRgb8(img)
            .write_to(&mut out, format)
            .expect("encode");
        out.into_inner()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        #[test]
        fn random_and_damaged_images_are_refused_or_decoded_never_a_panic(
            w in 1u32..64, h in 1u32..64, seed in any::<u8>(),
            format in prop_oneof![Just(ImageFormat::Png), Just(ImageFormat::Jpeg), Just(ImageFormat::WebP)],
            flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
            cut in any::<prop::sample::Index>(),
            truncate in any::<bool>(),
            noise in prop::collection::vec(any::<u8>(), 0..256),
        ) {
            let mut bytes = encoded(w, h, format, seed);
            for (at, v) in &flips {
                let i = at.index(bytes.len());
                bytes[i] ^= v;
            }
            if truncate {
                bytes.truncate(cut.index(bytes.len()));
            }
            // Either a whole image of at most the limits, or a reason.
            match decode_image(&bytes) {
                Ok(img) => prop_assert!(img.width() <= MAX_SIDE_PX && img.height() <= MAX_SIDE_PX),
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
            let _ = decode_image(&noise);
            let _ = probe(&noise);
        }
    }
}
