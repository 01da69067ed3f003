//! The paper's difficulty levels over one labelled set: L1 simple and L2
//! complex photos, split at the set's median of how much each holds
//! (labelled hazards plus the objects perception saw, so no threshold is
//! fitted to a set), and L3 the same photos drawn by [`crate::cartoon`].

/// A difficulty level of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Difficulty {
    /// Simple: at most the set's median.
    L1,
    /// Complex: above the set's median.
    L2,
    /// Stylised: a photo of either, drawn.
    L3,
}

impl Difficulty {
    /// The table's name of it.
    pub fn name(self) -> &'static str {
        match self {
            Difficulty::L1 => "L1 simple",
            Difficulty::L2 => "L2 complex",
            Difficulty::L3 => "L3 stylised",
        }
    }
}

/// How much a photo holds: its labelled hazards and the objects seen.
pub fn load(hazards: usize, objects: usize) -> usize {
    hazards + objects
}

/// The median of `values` (the mean of the middle two for an even count);
/// `None` for none.
pub fn median(values: &[usize]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_unstable();
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2] as f64),
        _ => Some((v[n / 2 - 1] + v[n / 2]) as f64 / 2.0),
    }
}

/// L1 or L2 for each photo by its load: L2 above the set's median.
pub fn split(loads: &[usize]) -> Vec<Difficulty> {
    let Some(m) = median(loads) else {
        return Vec::new();
    };
    loads
        .iter()
        .map(|&l| {
            if l as f64 > m {
                Difficulty::L2
            } else {
                Difficulty::L1
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use Difficulty::{L1, L2};

    #[test]
    fn photos_above_the_sets_median_are_complex() {
        // Median 2.5: two each side.
        assert_eq!(split(&[1, 2, 3, 4]), vec![L1, L1, L2, L2]);
        // Median 1: only the 5 is above it.
        assert_eq!(split(&[0, 5, 1]), vec![L1, L2, L1]);
        // A set of equals has nothing above its median.
        assert_eq!(split(&[2, 2, 2]), vec![L1, L1, L1]);
        assert_eq!(split(&[]), Vec::<Difficulty>::new());
        assert_eq!(load(2, 7), 9);
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&[4, 1, 3, 2]), Some(2.5));
        assert_eq!(median(&[7]), Some(7.0));
        assert_eq!(median(&[]), None);
        assert_eq!(Difficulty::L3.name(), "L3 stylised");
    }
}
