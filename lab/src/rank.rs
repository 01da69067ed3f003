//! The statistics the paper's tables are made of: fractional ranks of the
//! systems on one photo (ties share the mean of the places they hold),
//! average ranks over photos, and the agreement of two judges: Kendall's
//! tau-b between their rankings and Cohen's kappa on a yes/no verdict.

/// Ranks of `scores` (higher is better): 1 for the best; systems that tie
/// share the mean of the places they hold (9, 7, 7, 3 rank 1, 2.5, 2.5, 4).
/// A score that is not a number ranks last, with the others that are not.
pub fn fractional_ranks(scores: &[f64]) -> Vec<f64> {
    let key = |s: f64| if s.is_nan() { f64::NEG_INFINITY } else { s };
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| key(scores[b]).total_cmp(&key(scores[a])));
    let mut ranks = vec![0.0; scores.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && key(scores[order[end]]) == key(scores[order[start]]) {
            end += 1;
        }
        // Places start+1 ..= end, as ranks; their mean.
        let mean = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = mean;
        }
        start = end;
    }
    ranks
}

/// The mean rank of each system over photos: `ranks[photo][system]`.
/// `None` without photos, or when the photos rank different numbers of
/// systems.
pub fn mean_ranks(ranks: &[Vec<f64>]) -> Option<Vec<f64>> {
    let systems = ranks.first()?.len();
    if ranks.iter().any(|r| r.len() != systems) {
        return None;
    }
    let n = ranks.len() as f64;
    Some(
        (0..systems)
            .map(|s| ranks.iter().map(|r| r[s]).sum::<f64>() / n)
            .collect(),
    )
}

/// Kendall's tau-b between two judges' scores of the same systems: 1 when
/// they order every pair alike, -1 when opposite, with ties corrected for.
/// `None` when the lengths differ, a score is not a number, or either
/// judge ties every system (no order to agree with).
pub fn kendall_tau_b(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() != b.len() {
        return None;
    }
    let (mut concordant, mut discordant, mut ties_a, mut ties_b, mut pairs) =
        (0i64, 0i64, 0i64, 0i64, 0i64);
    for i in 0..a.len() {
        for j in i + 1..a.len() {
            pairs += 1;
            let da = (a[i] - a[j]).partial_cmp(&0.0)?;
            let db = (b[i] - b[j]).partial_cmp(&0.0)?;
            use std::cmp::Ordering::Equal;
            match (da, db) {
                (Equal, Equal) => {
                    ties_a += 1;
                    ties_b += 1;
                }
                (Equal, _) => ties_a += 1,
                (_, Equal) => ties_b += 1,
                (x, y) if x == y => concordant += 1,
                _ => discordant += 1,
            }
        }
    }
    let denominator = (((pairs - ties_a) * (pairs - ties_b)) as f64).sqrt();
    (denominator > 0.0).then(|| (concordant - discordant) as f64 / denominator)
}

/// Cohen's kappa between two judges' yes/no verdicts on the same items:
/// their agreement beyond what chance gives, 1 when they always agree.
/// `None` when the lengths differ, there are no items, or chance alone
/// agrees always (both say the same one thing throughout).
pub fn cohen_kappa(a: &[bool], b: &[bool]) -> Option<f64> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let n = a.len() as f64;
    let agree = a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / n;
    let yes_a = a.iter().filter(|x| **x).count() as f64 / n;
    let yes_b = b.iter().filter(|x| **x).count() as f64 / n;
    let chance = yes_a * yes_b + (1.0 - yes_a) * (1.0 - yes_b);
    (chance < 1.0).then(|| (agree - chance) / (1.0 - chance))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn ties_share_the_mean_of_their_places() {
        assert_eq!(
            fractional_ranks(&[9.0, 7.0, 7.0, 3.0]),
            vec![1.0, 2.5, 2.5, 4.0]
        );
        assert_eq!(fractional_ranks(&[5.0, 5.0, 5.0]), vec![2.0, 2.0, 2.0]);
        assert_eq!(fractional_ranks(&[1.0, 8.0, f64::NAN]), vec![2.0, 1.0, 3.0]);
        assert_eq!(fractional_ranks(&[]), Vec::<f64>::new());
        // Every ranking's places add up to 1 + 2 + ... + n.
        let r = fractional_ranks(&[4.0, 4.0, 2.0, 9.0, 2.0]);
        assert_eq!(r, vec![2.5, 2.5, 4.5, 1.0, 4.5]);
        assert!(close(r.iter().sum::<f64>(), 15.0));
    }

    #[test]
    fn mean_ranks_average_each_system_over_the_photos() {
        // Two photos, three systems: (1, 2, 3) and (2.5, 2.5, 1).
        let m = mean_ranks(&[vec![1.0, 2.0, 3.0], vec![2.5, 2.5, 1.0]]).expect("ranks");
        assert_eq!(m, vec![1.75, 2.25, 2.0]);
        assert_eq!(mean_ranks(&[]), None);
        assert_eq!(mean_ranks(&[vec![1.0, 2.0], vec![1.0]]), None);
    }

    #[test]
    fn kendall_tau_b_counts_pairs_ordered_alike_with_ties_corrected() {
        let same = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(kendall_tau_b(&same, &same), Some(1.0));
        assert_eq!(kendall_tau_b(&same, &[4.0, 3.0, 2.0, 1.0]), Some(-1.0));
        // One swapped pair of six: (5 - 1) / 6.
        let t = kendall_tau_b(&same, &[1.0, 3.0, 2.0, 4.0]).expect("tau");
        assert!(close(t, 4.0 / 6.0), "{t}");
        // A tie in each: 4 concordant, none discordant, 6 pairs with one
        // tied in each: 4 / sqrt(5 * 5).
        let t = kendall_tau_b(&[1.0, 2.0, 2.0, 3.0], &[1.0, 2.0, 3.0, 3.0]).expect("tau");
        assert!(close(t, 0.8), "{t}");
        assert_eq!(kendall_tau_b(&[2.0, 2.0], &[1.0, 2.0]), None);
        assert_eq!(kendall_tau_b(&[1.0], &[1.0, 2.0]), None);
    }

    #[test]
    fn cohen_kappa_is_agreement_beyond_chance() {
        // Agree on 3 of 4; chance agrees 0.5 * 0.25 + 0.5 * 0.75 = 0.5.
        let k =
            cohen_kappa(&[true, true, false, false], &[true, false, false, false]).expect("kappa");
        assert!(close(k, 0.5), "{k}");
        assert_eq!(cohen_kappa(&[true, false], &[true, false]), Some(1.0));
        // Always opposite, at even odds: as far below chance as it goes.
        assert_eq!(cohen_kappa(&[true, false], &[false, true]), Some(-1.0));
        assert_eq!(cohen_kappa(&[true, true], &[true, true]), None);
        assert_eq!(cohen_kappa(&[], &[]), None);
    }
}
