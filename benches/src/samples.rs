//! Exact order statistics of a set of nanosecond samples (sorted, nearest rank): the report
//! quotes tails (p99.9, max) that a bucketed histogram would round.

/// p50 / p99 / p99.9 / max (and a few more) of one set of samples, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Samples.
    pub count: usize,
    /// Smallest, ns.
    pub min_ns: u64,
    /// Median, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// 99.9th percentile, ns.
    pub p999_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Mean, ns.
    pub mean_ns: u64,
}

impl Summary {
    /// The summary of `values` (any order); None when empty.
    pub fn of(values: &[u64]) -> Option<Summary> {
        if values.is_empty() {
            return None;
        }
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        let sum: u128 = sorted.iter().map(|&v| u128::from(v)).sum();
        Some(Summary {
            count: sorted.len(),
            min_ns: sorted[0],
            p50_ns: nearest_rank(&sorted, 0.5),
            p99_ns: nearest_rank(&sorted, 0.99),
            p999_ns: nearest_rank(&sorted, 0.999),
            max_ns: sorted[sorted.len() - 1],
            mean_ns: (sum / sorted.len() as u128) as u64,
        })
    }
}

/// The nearest-rank `q` quantile of `values` (any order); None when empty.
pub fn quantile(values: &[u64], q: f64) -> Option<u64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    Some(nearest_rank(&sorted, q))
}

/// The smallest value with at least a fraction `q` of the samples at or below it.
fn nearest_rank(sorted: &[u64], q: f64) -> u64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// `numerator / denominator` as a report cell ("—" when either side is missing or zero).
pub fn ratio(numerator: Option<u64>, denominator: Option<u64>) -> String {
    match (numerator, denominator) {
        (Some(n), Some(d)) if d > 0 => format!("{:.2}×", n as f64 / d as f64),
        _ => "—".to_string(),
    }
}

/// Nanoseconds as microseconds for a table cell.
pub fn us(ns: u64) -> String {
    let us = ns as f64 / 1e3;
    if us >= 100.0 {
        format!("{us:.0}")
    } else {
        format!("{us:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles_of_one_to_a_thousand() {
        let values: Vec<u64> = (1..=1000).rev().collect();
        let s = Summary::of(&values).expect("not empty");
        assert_eq!((s.min_ns, s.p50_ns, s.p99_ns), (1, 500, 990));
        assert_eq!((s.p999_ns, s.max_ns, s.count), (999, 1000, 1000));
        assert_eq!(s.mean_ns, 500);
        assert!(Summary::of(&[]).is_none());
    }

    #[test]
    fn ratios_and_cells() {
        assert_eq!(ratio(Some(30), Some(10)), "3.00×");
        assert_eq!(ratio(Some(30), Some(0)), "—");
        assert_eq!(ratio(None, Some(1)), "—");
        assert_eq!(us(12_345), "12.3");
        assert_eq!(us(1_234_567), "1235");
    }
}
