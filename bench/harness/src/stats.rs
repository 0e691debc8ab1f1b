//! Summary statistics of timing samples. A sample that is not finite (NaN for a lost
//! answer, say) is skipped by every statistic and counted by [`lost`]; a statistic of no
//! samples is NaN.

/// The finite values of `v`, ascending.
pub fn sorted(v: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    s
}

/// Nearest-rank quantile (`q` in 0 … 1) of unsorted samples: the `ceil(q·n)`-th smallest
/// of the `n` finite ones, at least the first (so `q = 0` is the minimum and `q = 1` the
/// maximum). NaN when there is none.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let s = sorted(v);
    if s.is_empty() {
        return f64::NAN;
    }
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[k - 1]
}

/// Nearest-rank median ([`quantile`] at 0.5): the lower middle value of an even count,
/// always one of the samples. NaN when there is none.
pub fn median(v: &[f64]) -> f64 {
    quantile(v, 0.5)
}

/// The median that averages the two middle values of an even count (NaN when there is
/// none): for a handful of paired ratios, where the nearest rank would be the lower one.
pub fn median_mean(v: &[f64]) -> f64 {
    let s = sorted(v);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Quantile (`q` in 0 … 1) by rounded index: the value at `round((n − 1)·q)` of the `n`
/// finite samples sorted, so 0.5 of an even count is the upper middle value. The
/// datagram guard's statistic; NaN when there is none.
pub fn quantile_rounded(v: &[f64], q: f64) -> f64 {
    let s = sorted(v);
    if s.is_empty() {
        return f64::NAN;
    }
    let at = ((s.len() - 1) as f64 * q).round() as usize;
    s.get(at).copied().unwrap_or(f64::NAN)
}

/// The smallest finite sample: best-of-N of times (the least-disturbed run). NaN when
/// there is none.
pub fn best(v: &[f64]) -> f64 {
    sorted(v).first().copied().unwrap_or(f64::NAN)
}

/// The largest finite sample: best-of-N of rates, where higher is better. NaN when there
/// is none.
pub fn highest(v: &[f64]) -> f64 {
    sorted(v).last().copied().unwrap_or(f64::NAN)
}

/// How many samples are lost (not finite).
pub fn lost(v: &[f64]) -> usize {
    v.iter().filter(|x| !x.is_finite()).count()
}

/// `a[i] / b[i]`: same-round ratios of two series (as long as the shorter).
pub fn ratios(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x / y).collect()
}

/// `a[i] + b[i]` (as long as the shorter series).
pub fn sums(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// `a[i] - b[i]`: same-round differences (as long as the shorter series).
pub fn differences(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        // nearest rank: the lower middle value, always a sample
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.0);
        assert_eq!(median_mean(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_mean(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[7.0]), 7.0);
        assert_eq!(median_mean(&[7.0]), 7.0);
    }

    #[test]
    fn no_samples_give_nan() {
        for f in [median, median_mean, best, highest] {
            assert!(f(&[]).is_nan());
            assert!(f(&[f64::NAN, f64::INFINITY]).is_nan());
        }
        assert!(quantile(&[], 0.99).is_nan());
        assert!(quantile_rounded(&[], 0.5).is_nan());
        assert_eq!(lost(&[]), 0);
        assert!(sorted(&[]).is_empty());
    }

    #[test]
    fn lost_samples_are_skipped_and_counted() {
        let v = [5.0, 1.0, f64::NAN, 3.0, 2.0, 4.0];
        assert_eq!(sorted(&v), [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(median(&v), 3.0);
        assert_eq!(quantile(&v, 0.99), 5.0);
        assert_eq!(best(&v), 1.0);
        assert_eq!(highest(&v), 5.0);
        assert_eq!(median_mean(&[4.0, 1.0, f64::NAN]), 2.5);
        assert_eq!(lost(&v), 1);
        assert_eq!(lost(&[f64::INFINITY, f64::NEG_INFINITY, 0.0]), 2);
    }

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 0.991), 100.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
    }

    #[test]
    fn rounded_index_quantiles() {
        // 0.5 of an even count is the upper middle value (index round(1.5) = 2)
        assert_eq!(quantile_rounded(&[4.0, 1.0, 3.0, 2.0], 0.5), 3.0);
        assert_eq!(quantile_rounded(&[3.0, 1.0, 2.0], 0.5), 2.0);
        let v: Vec<f64> = (0..=8).map(f64::from).collect();
        assert_eq!(quantile_rounded(&v, 0.25), 2.0);
        assert_eq!(quantile_rounded(&v, 0.75), 6.0);
        assert_eq!(quantile_rounded(&v, 0.0), 0.0);
        assert_eq!(quantile_rounded(&v, 1.0), 8.0);
        assert_eq!(quantile_rounded(&[f64::NAN, 2.0], 1.0), 2.0);
    }

    #[test]
    fn pairs_are_element_wise_and_as_long_as_the_shorter() {
        assert_eq!(ratios(&[2.0, 9.0, 1.0], &[1.0, 3.0]), [2.0, 3.0]);
        assert_eq!(sums(&[2.0, 9.0], &[1.0, 3.0]), [3.0, 12.0]);
        assert_eq!(differences(&[2.0, 9.0], &[1.0, 3.0, 5.0]), [1.0, 6.0]);
        assert!(ratios(&[], &[1.0]).is_empty());
        assert!(ratios(&[1.0], &[0.0])[0].is_infinite());
    }
}
