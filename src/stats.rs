//! Rates with their evidence: the exact (Clopper–Pearson) confidence
//! interval of a success rate, and the verdict on a claimed rate it
//! supports. A leaf: it knows no other module.
//!
//! `expect … in P% of runs` passes only when the runs show the rate is at
//! least P (the interval's lower bound reaches P), fails when they show it
//! is below (the upper bound falls below P), and is otherwise undecided,
//! with the number of further successful runs that would decide it.

/// `ln(n!)` for every `n` up to a bound, summed once.
struct LnFactorials(Vec<f64>);

impl LnFactorials {
    fn new(n: u64) -> LnFactorials {
        let mut table = Vec::with_capacity(n as usize + 1);
        let mut sum = 0.0;
        table.push(0.0);
        for i in 1..=n {
            sum += (i as f64).ln();
            table.push(sum);
        }
        LnFactorials(table)
    }

    fn ln_choose(&self, n: u64, k: u64) -> f64 {
        self.0[n as usize] - self.0[k as usize] - self.0[(n - k) as usize]
    }
}

/// `P(X ≤ k)` for `X ~ Binomial(n, p)`.
fn cdf(table: &LnFactorials, k: u64, n: u64, p: f64) -> f64 {
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return if k >= n { 1.0 } else { 0.0 };
    }
    let (lp, lq) = (p.ln(), (1.0 - p).ln());
    (0..=k.min(n))
        .map(|i| (table.ln_choose(n, i) + i as f64 * lp + (n - i) as f64 * lq).exp())
        .sum::<f64>()
        .min(1.0)
}

/// The `p` in [0, 1] where the increasing `f` reaches `target`.
fn solve(f: impl Fn(f64) -> f64, target: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The two-sided Clopper–Pearson interval of a rate from `successes` of
/// `trials`, at `confidence` (0.95 for 95 %): it covers the true rate in at
/// least that share of experiments, whatever the rate.
///
/// ```
/// use sigmatask::stats::clopper_pearson;
/// // Ten successes in ten runs show a rate above 69 % (95 %, two-sided).
/// let (lo, hi) = clopper_pearson(10, 10, 0.95);
/// assert!((lo - 0.6915).abs() < 1e-4 && hi == 1.0);
/// let (lo, hi) = clopper_pearson(5, 10, 0.95);
/// assert!((lo - 0.1871).abs() < 1e-4 && (hi - 0.8129).abs() < 1e-4);
/// ```
pub fn clopper_pearson(successes: u64, trials: u64, confidence: f64) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let k = successes.min(trials);
    let alpha = 1.0 - confidence;
    let table = LnFactorials::new(trials);
    // P(X ≥ k | p) = 1 − P(X ≤ k − 1 | p) grows with p.
    let lower = if k == 0 {
        0.0
    } else {
        solve(|p| 1.0 - cdf(&table, k - 1, trials, p), alpha / 2.0)
    };
    // P(X ≤ k | p) falls with p: solve its complement.
    let upper = if k == trials {
        1.0
    } else {
        solve(|p| 1.0 - cdf(&table, k, trials, p), 1.0 - alpha / 2.0)
    };
    (lower, upper)
}

/// What the runs say of a claimed rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// The interval's lower bound reaches the claim.
    Shown,
    /// The interval's upper bound is below the claim.
    Refuted,
    /// Neither: this many further runs, all successful, would show it (none
    /// when even that would not, within a million runs).
    Undecided {
        /// Further successful runs that would show the claim.
        more_runs: Option<u64>,
    },
}

/// The verdict on "the rate is at least `claim`" from `successes` of
/// `trials`, at `confidence`.
///
/// ```
/// use sigmatask::stats::{verdict, Verdict};
/// // 10/10 does not show 99 %: 358 more successes would (368 in all).
/// assert_eq!(verdict(10, 10, 0.99, 0.95), Verdict::Undecided { more_runs: Some(358) });
/// assert_eq!(verdict(368, 368, 0.99, 0.95), Verdict::Shown);
/// assert_ne!(verdict(367, 367, 0.99, 0.95), Verdict::Shown);
/// assert_eq!(verdict(5, 10, 0.99, 0.95), Verdict::Refuted);
/// ```
pub fn verdict(successes: u64, trials: u64, claim: f64, confidence: f64) -> Verdict {
    let (lower, upper) = clopper_pearson(successes, trials, confidence);
    if lower >= claim {
        return Verdict::Shown;
    }
    if upper < claim {
        return Verdict::Refuted;
    }
    // The lower bound grows with every further success: find the fewest.
    let shows = |more: u64| clopper_pearson(successes + more, trials + more, confidence).0 >= claim;
    let mut hi = 1u64;
    while !shows(hi) {
        if hi > 1_000_000 {
            return Verdict::Undecided { more_runs: None };
        }
        hi *= 2;
    }
    let mut lo = hi / 2;
    while lo + 1 < hi {
        let mid = (lo + hi) / 2;
        if shows(mid) { hi = mid } else { lo = mid }
    }
    Verdict::Undecided {
        more_runs: Some(hi),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn the_interval_covers_the_true_rate_at_least_as_often_as_claimed() {
        // Monte Carlo: 2 000 experiments of n Bernoulli(p) trials for a few
        // (n, p); Clopper–Pearson is conservative, so coverage ≥ 95 % up to
        // the Monte Carlo error (σ ≈ 0.5 % at 2 000 experiments).
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for (n, p) in [(10u64, 0.5), (20, 0.9), (50, 0.97), (200, 0.3)] {
            let mut covered = 0;
            for _ in 0..2000 {
                let k = (0..n).filter(|_| rng.random::<f64>() < p).count() as u64;
                let (lo, hi) = clopper_pearson(k, n, 0.95);
                covered += u32::from(lo <= p && p <= hi);
            }
            let coverage = f64::from(covered) / 2000.0;
            assert!(coverage >= 0.94, "n {n}, p {p}: coverage {coverage}");
        }
    }

    #[test]
    fn the_bounds_solve_their_tail_equations() {
        let table = LnFactorials::new(30);
        let (lo, hi) = clopper_pearson(12, 30, 0.9);
        assert!((1.0 - cdf(&table, 11, 30, lo) - 0.05).abs() < 1e-9);
        assert!((cdf(&table, 12, 30, hi) - 0.05).abs() < 1e-9);
    }
}
