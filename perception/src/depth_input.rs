//! Reading depth maps and camera intrinsics from files: 16-bit PNG in
//! millimetres (or SUN RGB-D's bit-rotated millimetres), or raw little-endian
//! float32 metres with the image's size.

use mars_core::perception::depth::{DepthError, DepthMap, Intrinsics};
use std::path::Path;

pub use mars_wire::DepthEncoding;

/// Why a depth file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum DepthFileError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The PNG is not 16-bit greyscale.
    #[error("depth {0} must be a 16-bit greyscale PNG")]
    NotDepth(String),
    /// The PNG could not be decoded.
    #[error("depth {path} is damaged: {reason}")]
    Corrupt {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// The PNG claims more pixels than a photo may have.
    #[error("depth {path} is too large: {reason}")]
    TooLarge {
        /// The file.
        path: String,
        /// Its size against the limits.
        reason: String,
    },
    /// The values do not make a map.
    #[error(transparent)]
    Depth(#[from] DepthError),
}

/// Reads a depth map. `size` is the image's size, used for raw float32.
pub fn read_depth(
    path: &Path,
    encoding: DepthEncoding,
    size: (u32, u32),
) -> Result<DepthMap, DepthFileError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| DepthFileError::Io {
        path: name.clone(),
        source,
    })?;
    depth_from_bytes(&bytes, &name, encoding, size)
}

/// Decodes a depth map from its bytes; `name` is for messages.
pub fn depth_from_bytes(
    bytes: &[u8],
    name: &str,
    encoding: DepthEncoding,
    size: (u32, u32),
) -> Result<DepthMap, DepthFileError> {
    let name = name.to_owned();
    if encoding == DepthEncoding::F32 {
        let expect = size.0 as usize * size.1 as usize * 4;
        if bytes.len() != expect {
            return Err(DepthFileError::Depth(DepthError::Buffer {
                got: bytes.len() / 4,
                width: size.0,
                height: size.1,
            }));
        }
        let v = bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        return Ok(DepthMap::from_metres(size.0, size.1, v)?);
    }
    let corrupt = |e: &dyn std::fmt::Display| DepthFileError::Corrupt {
        path: name.clone(),
        reason: e.to_string(),
    };
    // The same header check and limits as photos: a small PNG can claim gigabytes.
    let reader = || {
        let mut r =
            image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
        r.limits(crate::image_input::limits());
        r
    };
    // The size from the header alone (nothing allocated yet), so a file
    // that is too large is told so with its size, not as damaged.
    let (w, h) =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png)
            .into_dimensions()
            .map_err(|e| corrupt(&e))?;
    crate::image_input::check_size(w, h).map_err(|e| DepthFileError::TooLarge {
        path: name.clone(),
        reason: e.to_string(),
    })?;
    let img = {
        let _turn = crate::image_input::DecodeTurn::take();
        reader().decode().map_err(|e| corrupt(&e))?
    };
    let image::DynamicImage::ImageLuma16(g) = img else {
        return Err(DepthFileError::NotDepth(name));
    };
    let (w, h) = g.dimensions();
    let mm: Vec<u16> = match encoding {
        DepthEncoding::Sunrgbd => g
            .into_raw()
            .into_iter()
            .map(|v| v.rotate_right(3))
            .collect(),
        _ => g.into_raw(),
    };
    Ok(DepthMap::from_millimetres(w, h, &mm)?)
}

/// Reads a 3x3 camera matrix from a text file.
pub fn read_intrinsics(path: &Path) -> Result<Intrinsics, DepthFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| DepthFileError::Io {
        path: path.display().to_string(),
        source,
    })?;
    Ok(Intrinsics::parse(&text)?)
}
