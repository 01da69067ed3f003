//! The camera model for a photo without depth: height and pitch from the
//! user (or the defaults), the field of view from the photo's EXIF
//! 35 mm-equivalent focal length when it has one.

use mars_core::optics::camera::CameraModel;
use mars_core::optics::projection::{CameraSource, FlatFloorCamera};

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

use mars_core::optics::camera::{ASSUMED_HEIGHT_M, ASSUMED_HFOV_DEG, ASSUMED_PITCH_DEG};

/// The camera heights a caregiver may give, metres.
pub const HEIGHT_RANGE_M: (f64, f64) = (0.05, 5.0);
/// The downward tilts, degrees (the flat-floor model needs the floor in view).
pub const PITCH_RANGE_DEG: (f64, f64) = (0.0, 89.0);
/// The horizontal fields of view, degrees.
pub const HFOV_RANGE_DEG: (f64, f64) = (10.0, 170.0);

/// `v` if it is a finite number within `range`, else why not, naming `what`.
pub fn within(what: &str, v: f64, range: (f64, f64)) -> Result<f64, String> {
    if v.is_finite() && (range.0..=range.1).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{what} must be a number from {} to {}; got {v:?}",
            range.0, range.1
        ))
    }
}

impl CameraOptions {
    /// Checks every given number against its range; the error names the field.
    pub fn check(&self) -> Result<(), String> {
        for (what, v, range) in [
            ("camera height (metres)", self.height_m, HEIGHT_RANGE_M),
            ("camera pitch (degrees)", self.pitch_deg, PITCH_RANGE_DEG),
            (
                "camera field of view (degrees)",
                self.hfov_deg,
                HFOV_RANGE_DEG,
            ),
        ] {
            if let Some(v) = v {
                within(what, v, range)?;
            }
        }
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_numbers_out_of_range_are_refused_by_name() {
        assert!(CameraOptions::default().check().is_ok());
        let ok = CameraOptions {
            height_m: Some(0.9),
            pitch_deg: Some(30.0),
            hfov_deg: Some(75.0),
        };
        assert!(ok.check().is_ok());
        for (o, field) in [
            (
                CameraOptions {
                    height_m: Some(-1.0),
                    ..ok
                },
                "height",
            ),
            (
                CameraOptions {
                    height_m: Some(f64::NAN),
                    ..ok
                },
                "height",
            ),
            (
                CameraOptions {
                    pitch_deg: Some(90.0),
                    ..ok
                },
                "pitch",
            ),
            (
                CameraOptions {
                    hfov_deg: Some(1e308),
                    ..ok
                },
                "field of view",
            ),
            (
                CameraOptions {
                    hfov_deg: Some(0.0),
                    ..ok
                },
                "field of view",
            ),
        ] {
            let e = o.check().expect_err("refused");
            assert!(e.contains(field), "{e}");
        }
    }
}
