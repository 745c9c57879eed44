//! The binomial chance of meeting a rate target (`study::at_least`, `study::least_count`,
//! used by `held_out_days`): against the closed forms for the top counts, against a
//! direct sum of the probability mass function built by the multiplicative recurrence
//! (no logarithms), and the least count against its definition, for any inputs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../examples/study/mod.rs"]
mod study;

use proptest::prelude::*;
use study::{at_least, least_count};

/// `P(X >= m)` as a direct sum of the pmf, built by its recurrence (no logarithms): up
/// from `pmf(0) = q^n` for `p < 1/2`, down from `pmf(n) = p^n` otherwise, so that the
/// start never underflows (it is at least `2^-n`).
fn direct(n: u64, m: u64, p: f64) -> f64 {
    let q = 1.0 - p;
    let mut pmf = vec![0.0; n as usize + 1];
    if p < 0.5 {
        pmf[0] = q.powi(n as i32);
        for j in 0..n as usize {
            pmf[j + 1] = pmf[j] * (n as usize - j) as f64 / (j + 1) as f64 * p / q;
        }
    } else {
        pmf[n as usize] = p.powi(n as i32);
        for j in (1..=n as usize).rev() {
            pmf[j - 1] = pmf[j] * j as f64 / (n as usize - j + 1) as f64 * q / p;
        }
    }
    pmf[m as usize..].iter().sum()
}

#[test]
fn top_counts_have_closed_forms() {
    // the every-object target's count: 23 of 24 (docs/results.md's P = p^24 + 24 p^23 (1 - p))
    for p in [0.9_f64, 0.95, 0.988, 0.995] {
        let closed = p.powi(24) + 24.0 * p.powi(23) * (1.0 - p);
        assert!((at_least(24, 23, p) - closed).abs() < 1e-12, "p = {p}");
        assert!((at_least(24, 24, p) - p.powi(24)).abs() < 1e-12, "p = {p}");
    }
    assert_eq!(at_least(24, 0, 0.3), 1.0);
    assert_eq!(at_least(24, 25, 0.99), 0.0);
    assert_eq!(at_least(24, 1, 0.0), 0.0);
    assert_eq!(at_least(24, 24, 1.0), 1.0);
}

#[test]
fn least_counts_of_the_field_study_targets() {
    // 23 of 24 objects' approaches, 606 true negatives of 609, 559 of 576 moving, 60 of 60
    assert_eq!(least_count(24, 0.95), 23);
    assert_eq!(least_count(609, 0.995), 606);
    assert_eq!(least_count(576, 0.97), 559);
    assert_eq!(least_count(60, 0.995), 60);
    assert_eq!(least_count(10, 1.5), 11, "no count meets a rate above 1");
}

proptest! {
    #[test]
    fn at_least_equals_the_direct_sum(n in 1u64..200, m_frac in 0.0f64..=1.0, p in 0.01f64..0.99) {
        let m = (m_frac * n as f64).round() as u64;
        let (a, b) = (at_least(n, m, p), direct(n, m, p));
        prop_assert!((a - b).abs() < 1e-9, "n {n} m {m} p {p}: {a} against {b}");
        prop_assert!((0.0..=1.0).contains(&a));
    }

    #[test]
    fn at_least_falls_with_the_count_and_rises_with_p(n in 1u64..120, m in 1u64..120, p in 0.01f64..0.98) {
        let m = m.min(n);
        prop_assert!(at_least(n, m, p) <= at_least(n, m - 1, p) + 1e-12);
        prop_assert!(at_least(n, m, p) <= at_least(n, m, p + 0.01) + 1e-12);
    }

    #[test]
    fn least_count_is_the_fewest_hits_that_meet_the_rate(n in 1u64..5000, rate in 0.0f64..=1.0) {
        let m = least_count(n, rate);
        prop_assert!(m <= n);
        prop_assert!(m as f64 / n as f64 >= rate);
        if m > 0 {
            prop_assert!(((m - 1) as f64 / n as f64) < rate);
        }
    }
}
