//! Bootstrap intervals: a seeded percentile bootstrap of the mean, and a paired bootstrap
//! of the difference of two methods on the same episodes; the nearest-rank percentile the
//! benchmarks report.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Resamples drawn per interval.
pub const RESAMPLES: usize = 2000;

pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.iter().sum::<f64>() / x.len() as f64
}

/// The nearest-rank `q` quantile of sorted values (NaN when there are none).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn percentile_interval(mut means: Vec<f64>) -> (f64, f64) {
    means.sort_by(|a, b| a.total_cmp(b));
    (percentile(&means, 0.025), percentile(&means, 0.975))
}

/// 95 % interval of the mean of `x`.
pub fn bootstrap(x: &[f64], seed: u64) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let means = (0..RESAMPLES)
        .map(|_| {
            mean(
                &(0..x.len())
                    .map(|_| x[rng.gen_range(0..x.len())])
                    .collect::<Vec<_>>(),
            )
        })
        .collect();
    percentile_interval(means)
}

/// 95 % interval of mean(a − b) over paired samples.
pub fn paired(a: &[f64], b: &[f64], seed: u64) -> (f64, f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let (lo, hi) = bootstrap(&d, seed);
    (mean(&d), lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_constant_sample_has_a_point_interval() {
        assert_eq!(bootstrap(&[2.0; 10], 1), (2.0, 2.0));
        assert_eq!(paired(&[3.0; 5], &[1.0; 5], 1), (2.0, 2.0, 2.0));
    }

    #[test]
    fn the_interval_contains_the_mean_and_is_seeded() {
        let x: Vec<f64> = (0..50).map(|i| (i % 7) as f64).collect();
        let (lo, hi) = bootstrap(&x, 7);
        assert!(lo < mean(&x) && mean(&x) < hi);
        assert_eq!(bootstrap(&x, 7), (lo, hi));
    }
}
