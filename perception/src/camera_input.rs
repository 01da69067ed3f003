//! The camera model for a photo without depth: height and pitch from the
//! user (or the defaults), the field of view from the photo's EXIF
//! 35 mm-equivalent focal length when it has one.

use mars_core::perception::camera::CameraModel;
use mars_core::perception::projection::{CameraSource, FlatFloorCamera};

/// What the user says about the camera; `None` is "not given".
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct CameraOptions {
    /// Height above the floor, metres; [`ASSUMED_HEIGHT_M`] when not given.
    pub height_m: Option<f64>,
    /// Downward tilt, degrees; [`ASSUMED_PITCH_DEG`] when not given.
    pub pitch_deg: Option<f64>,
    /// Horizontal field of view, degrees; from EXIF, else [`ASSUMED_HFOV_DEG`], when not given.
    pub hfov_deg: Option<f64>,
}

use mars_core::perception::camera::{ASSUMED_HEIGHT_M, ASSUMED_HFOV_DEG, ASSUMED_PITCH_DEG};

/// The 35 mm-equivalent focal length in the photo's EXIF, millimetres.
pub fn exif_focal_35mm(bytes: &[u8]) -> Option<f64> {
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::Cursor::new(bytes))
        .ok()?;
    let f = exif.get_field(exif::Tag::FocalLengthIn35mmFilm, exif::In::PRIMARY)?;
    let mm = f.value.get_uint(0)?;
    (mm > 0).then_some(f64::from(mm))
}

/// The flat-floor camera for a photo of `width` x `height` pixels (its
/// encoded `bytes` are read for EXIF), each number with where it came from.
pub fn camera_for(bytes: &[u8], width: u32, height: u32, o: &CameraOptions) -> FlatFloorCamera {
    let given = |v: Option<f64>, assumed: f64| match v {
        Some(v) => (v, CameraSource::Given),
        None => (assumed, CameraSource::Assumed),
    };
    let (height_m, height_from) = given(o.height_m, ASSUMED_HEIGHT_M);
    let (pitch_deg, pitch_from) = given(o.pitch_deg, ASSUMED_PITCH_DEG);
    let (hfov_deg, hfov_from) = match (o.hfov_deg, exif_focal_35mm(bytes)) {
        (Some(h), _) => (h, CameraSource::Given),
        (None, Some(f)) => (
            CameraModel::hfov_from_35mm(f),
            CameraSource::Exif { focal_35mm: f },
        ),
        (None, None) => (ASSUMED_HFOV_DEG, CameraSource::Assumed),
    };
    FlatFloorCamera {
        camera: CameraModel::with_fov(width, height, height_m, pitch_deg, hfov_deg),
        hfov_deg,
        height_from,
        pitch_from,
        hfov_from,
    }
}
