//! Decoding uploads: only JPEG, PNG and WebP, with limits on bytes, pixels
//! and memory checked before anything large is allocated.

use image::{ImageFormat, ImageReader, Limits, RgbImage};
use std::io::Cursor;

/// Largest upload, bytes.
pub const MAX_BYTES: usize = 32 * 1024 * 1024;
/// Largest side, pixels.
pub const MAX_SIDE_PX: u32 = 8192;
/// Largest decoder allocation, bytes.
pub const MAX_ALLOC: u64 = 512 * 1024 * 1024;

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
    #[error("the image is {width}x{height} pixels; at most {MAX_SIDE_PX} on a side are accepted")]
    TooLarge {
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
    if width == 0 || height == 0 {
        return Err(ImageError::NoPixels { width, height });
    }
    if width > MAX_SIDE_PX || height > MAX_SIDE_PX {
        return Err(ImageError::TooLarge { width, height });
    }
    let mut r = reader(bytes)?;
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE_PX);
    limits.max_image_height = Some(MAX_SIDE_PX);
    limits.max_alloc = Some(MAX_ALLOC);
    r.limits(limits);
    let img = r.decode().map_err(|e| ImageError::Corrupt(e.to_string()))?;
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
