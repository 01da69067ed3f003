//! Metric values that say where they came from and how sure they are.

use crate::units::Metres;
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;

/// Where a metric value came from, from most to least certain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasureSource {
    /// Entered by a person or a scene file.
    Given,
    /// Back-projected from a depth map with camera intrinsics.
    Depth,
    /// From a camera model and the flat-floor assumption.
    CameraModel,
    /// A typical value for the object class.
    ClassPrior,
}

/// A length in metres with its source and one-sigma uncertainty in metres.
///
/// In JSON either a bare number (source `given`, no uncertainty) or
/// `{"value_m": 0.45, "source": "depth", "uncertainty_m": 0.03}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measured {
    /// The value, metres.
    pub value_m: Metres,
    /// Where it came from.
    pub source: MeasureSource,
    /// One-sigma uncertainty, metres.
    pub uncertainty_m: Metres,
}

impl Measured {
    /// A value entered by hand, with no uncertainty.
    pub fn given(value_m: Metres) -> Self {
        Measured {
            value_m,
            source: MeasureSource::Given,
            uncertainty_m: Metres::ZERO,
        }
    }

    /// The value in metres.
    pub fn get(&self) -> f64 {
        self.value_m.get()
    }
}

impl fmt::Display for Measured {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.uncertainty_m.get() > 0.0 {
            write!(f, "{:.2} ± {:.2} m", self.get(), self.uncertainty_m.get())
        } else {
            write!(f, "{:.2} m", self.get())
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FullMeasured {
    value_m: Metres,
    source: MeasureSource,
    #[serde(default = "zero")]
    uncertainty_m: Metres,
}

fn zero() -> Metres {
    Metres::ZERO
}

impl<'de> Deserialize<'de> for Measured {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Measured;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a length in metres, or {\"value_m\", \"source\", \"uncertainty_m\"}")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Measured, E> {
                Metres::new(v).map(Measured::given).map_err(E::custom)
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Measured, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Measured, E> {
                self.visit_f64(v as f64)
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Measured, A::Error> {
                let full = FullMeasured::deserialize(de::value::MapAccessDeserializer::new(map))?;
                Ok(Measured {
                    value_m: full.value_m,
                    source: full.source,
                    uncertainty_m: full.uncertainty_m,
                })
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bare_and_full_forms_parse() {
        let bare: Measured = serde_json::from_str("0.45").unwrap();
        assert_eq!(bare.source, MeasureSource::Given);
        let full: Measured =
            serde_json::from_str(r#"{"value_m": 0.5, "source": "depth", "uncertainty_m": 0.03}"#)
                .unwrap();
        assert_eq!(full.source, MeasureSource::Depth);
        assert_eq!(full.uncertainty_m.get(), 0.03);
        let round: Measured = serde_json::from_str(&serde_json::to_string(&full).unwrap()).unwrap();
        assert_eq!(round, full);
    }

    #[test]
    fn negative_and_malformed_are_refused() {
        assert!(serde_json::from_str::<Measured>("-0.2").is_err());
        assert!(serde_json::from_str::<Measured>(r#"{"value_m": 1, "source": "guess"}"#).is_err());
        assert!(serde_json::from_str::<Measured>(r#""wide""#).is_err());
    }
}
