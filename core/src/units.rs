//! Numbers that carry their unit and range: metres, kilograms, confidences,
//! ratios and evaluation scores, each parsed once at the edge.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Why a number was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// NaN or infinite.
    #[error("{what} must be a finite number, got {value:?}")]
    NotFinite {
        /// What the number was meant to be.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// Outside the closed range `[min, max]`.
    #[error("{what} must be between {min} and {max}, got {value:?}")]
    OutOfRange {
        /// What the number was meant to be.
        what: &'static str,
        /// The value given.
        value: f64,
        /// Lowest value allowed.
        min: f64,
        /// Highest value allowed.
        max: f64,
    },
}

fn check(what: &'static str, value: f64, min: f64, max: f64) -> Result<f64, UnitError> {
    if !value.is_finite() {
        return Err(UnitError::NotFinite { what, value });
    }
    if value < min || value > max {
        return Err(UnitError::OutOfRange {
            what,
            value,
            min,
            max,
        });
    }
    Ok(value)
}

macro_rules! bounded {
    ($(#[$doc:meta])* $name:ident, $what:literal, $min:expr, $max:expr, $suffix:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
        #[serde(try_from = "f64", into = "f64")]
        pub struct $name(f64);

        impl $name {
            /// Lowest value allowed.
            pub const MIN: f64 = $min;
            /// Highest value allowed.
            pub const MAX: f64 = $max;

            /// Parses a raw number, refusing NaN, infinities and values out of range.
            pub fn new(value: f64) -> Result<Self, UnitError> {
                check($what, value, $min, $max).map(Self)
            }

            /// A compile-time constant; panics during const evaluation when out of range.
            pub const fn of(value: f64) -> Self {
                assert!(value >= $min && value <= $max, "constant out of range");
                Self(value)
            }

            /// The raw number.
            pub const fn get(self) -> f64 {
                self.0
            }
        }

        impl TryFrom<f64> for $name {
            type Error = UnitError;
            fn try_from(value: f64) -> Result<Self, UnitError> {
                Self::new(value)
            }
        }

        impl From<$name> for f64 {
            fn from(v: $name) -> f64 {
                v.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{:.2}{}", self.0, $suffix)
            }
        }
    };
}

bounded!(
    /// A non-negative length in metres, at most 1 km (a home, not a map:
    /// larger numbers are typing errors or attacks on the grid's size).
    Metres, "a distance in metres", 0.0, 1000.0, " m"
);
bounded!(
    /// A non-negative mass in kilograms, at most 10 t.
    Kilograms, "a mass in kilograms", 0.0, 10_000.0, " kg"
);
bounded!(
    /// A detector confidence in `[0, 1]`.
    Confidence, "a confidence", 0.0, 1.0, ""
);
bounded!(
    /// A dimensionless ratio or weight in `[0, 1]`.
    Ratio, "a ratio", 0.0, 1.0, ""
);
bounded!(
    /// An evaluation score in `[0, 10]`.
    Score, "a score", 0.0, 10.0, "/10"
);
bounded!(
    /// A non-negative speed in metres per second, at most 100.
    MetresPerSecond, "a speed in metres per second", 0.0, 100.0, " m/s"
);

bounded!(
    /// A non-negative rate per metre (the urgency decay alpha), at most 100.
    PerMetre, "a rate per metre", 0.0, 100.0, " /m"
);
bounded!(
    /// A positive multiplier such as beta, at most 10.
    Factor, "a factor", 0.0, 10.0, ""
);
bounded!(
    /// A non-negative duration in seconds, at most a day.
    Seconds, "a duration in seconds", 0.0, 86_400.0, " s"
);

impl Metres {
    /// Zero metres.
    pub const ZERO: Metres = Metres(0.0);
}

impl Score {
    /// Clamps any finite number into `[0, 10]`; NaN becomes 0.
    pub fn clamped(value: f64) -> Self {
        if value.is_nan() {
            Score(0.0)
        } else {
            Score(value.clamp(0.0, 10.0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_metres_are_refused_with_the_value() {
        let err = Metres::new(-0.5).unwrap_err();
        assert!(err.to_string().contains("-0.5"), "{err}");
        assert!(Metres::new(f64::NAN).is_err());
        assert!(Metres::new(0.0).is_ok());
    }

    #[test]
    fn confidence_outside_unit_interval_is_refused() {
        assert!(Confidence::new(1.01).is_err());
        assert!(Confidence::new(-0.01).is_err());
        assert_eq!(Confidence::new(1.0).unwrap().get(), 1.0);
    }

    #[test]
    fn metres_deserialise_through_validation() {
        let err = serde_json::from_str::<Metres>("-1").unwrap_err();
        assert!(
            err.to_string().contains("must be between 0 and 1000"),
            "{err}"
        );
        // Not a home: 1e308 m once sized grids and loops.
        assert!(serde_json::from_str::<Metres>("1e308").is_err());
        assert!(serde_json::from_str::<Kilograms>("1e308").is_err());
        let ok: Metres = serde_json::from_str("0.8").unwrap();
        assert_eq!(ok.get(), 0.8);
    }

    #[test]
    fn score_clamps() {
        assert_eq!(Score::clamped(11.0).get(), 10.0);
        assert_eq!(Score::clamped(-3.0).get(), 0.0);
        assert_eq!(Score::clamped(f64::NAN).get(), 0.0);
    }
}
