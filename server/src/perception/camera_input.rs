//! The camera model for a photo without depth: height and pitch from the
//! user (or the defaults), the field of view from the photo's EXIF
//! 35 mm-equivalent focal length when it has one.

use mars_core::camera::CameraModel;

/// What the user says about the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraOptions {
    /// Height above the floor, metres.
    pub height_m: f64,
    /// Downward tilt, degrees.
    pub pitch_deg: f64,
    /// Horizontal field of view, degrees; from EXIF, else 60, when not given.
    pub hfov_deg: Option<f64>,
}

impl Default for CameraOptions {
    fn default() -> Self {
        CameraOptions {
            height_m: 1.2,
            pitch_deg: 15.0,
            hfov_deg: None,
        }
    }
}

/// The 35 mm-equivalent focal length in the photo's EXIF, millimetres.
pub fn exif_focal_35mm(bytes: &[u8]) -> Option<f64> {
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::Cursor::new(bytes))
        .ok()?;
    let f = exif.get_field(exif::Tag::FocalLengthIn35mmFilm, exif::In::PRIMARY)?;
    let mm = f.value.get_uint(0)?;
    (mm > 0).then_some(f64::from(mm))
}

/// The camera model and a note on where its numbers came from.
pub fn camera_for(
    bytes: &[u8],
    width: u32,
    height: u32,
    o: &CameraOptions,
) -> (CameraModel, String) {
    let (hfov, source) = match (o.hfov_deg, exif_focal_35mm(bytes)) {
        (Some(h), _) => (h, "given".to_string()),
        (None, Some(f)) => (
            CameraModel::hfov_from_35mm(f),
            format!("EXIF focal length {f:.0} mm (35 mm equivalent)"),
        ),
        (None, None) => (60.0, "assumed".to_string()),
    };
    (
        CameraModel::with_fov(width, height, o.height_m, o.pitch_deg, hfov),
        format!("field of view {hfov:.0} deg ({source})"),
    )
}
