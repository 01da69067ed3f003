//! Size priors: the largest extent a real object of a class has. A
//! detection measured larger than that (stair spindles read as a 0.8 m
//! "knife") is down-weighted in proportion, and the reason is kept in the
//! scene's notes, so the caregiver still sees it and why it counts less.

/// The largest extent a real one of this class has (the longest side of
/// its box in the world), metres; `None` for classes without a prior.
pub fn max_extent_m(label: &str) -> Option<f64> {
    Some(match label {
        "knife" | "fork" | "spoon" | "toothbrush" => 0.45,
        "scissors" => 0.35,
        "cell phone" | "remote" | "mouse" | "cup" | "wine glass" => 0.3,
        "bottle" => 0.5,
        // A pair side by side, or a boot lying down.
        "shoes" => 0.6,
        "cat" => 1.0,
        "dog" => 1.6,
        "person" => 2.3,
        _ => return None,
    })
}

/// A detection larger than any real one of its class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Implausible {
    /// Its measured extent, metres.
    pub extent_m: f64,
    /// The class's largest extent, metres.
    pub max_m: f64,
}

impl Implausible {
    /// What its confidence is multiplied by: max / measured, below 1.
    pub fn factor(&self) -> f64 {
        (self.max_m / self.extent_m).clamp(0.0, 1.0)
    }
}

/// Checks a measured extent against the class's prior.
pub fn check(label: &str, extent_m: f64) -> Option<Implausible> {
    let max_m = max_extent_m(label)?;
    (extent_m.is_finite() && extent_m > max_m).then_some(Implausible { extent_m, max_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_knife_longer_than_any_knife_counts_less_in_proportion() {
        let k = check("knife", 0.9).expect("implausible");
        assert_eq!(k.max_m, 0.45);
        assert!((k.factor() - 0.5).abs() < 1e-12);
        assert!(check("knife", 0.3).is_none());
        assert!(check("suitcase", 5.0).is_none());
        assert!(check("person", f64::NAN).is_none());
    }
}
