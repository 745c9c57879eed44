//! Table II over both held-out days (`study::both_days`), the paper's way of counting
//! each object's approaches: its pooled counts against the counts it was given, for
//! any counts, and its refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../examples/study/mod.rs"]
mod study;

use proptest::prelude::*;
use serde_json::{json, Value};
use study::{both_days, sim_name, PAPER_TABLE_II};

/// A run's summary with `(detected, approaches)` per object at its own threshold and
/// at 0.717, reported as the evaluation does: `n` and `tpr`.
fn summary(run: &str, own: &[(u64, u64)], paper: &[(u64, u64)]) -> Value {
    let report = |counts: &[(u64, u64)]| {
        let per_object: serde_json::Map<String, Value> = PAPER_TABLE_II
            .iter()
            .zip(counts)
            .map(|((object, _), &(h, n))| {
                (
                    sim_name(object),
                    json!({"n": n, "tpr": h as f64 / n as f64}),
                )
            })
            .collect();
        json!({ "per_object": per_object })
    };
    json!({"run": run, "model_threshold": report(own), "paper_threshold": report(paper)})
}

/// `(detected, approaches)` for the 24 objects, approaches 1 to 84 (the cardboard box
/// has 84 a day with the static-object approaches).
fn counts() -> impl Strategy<Value = Vec<(u64, u64)>> {
    prop::collection::vec(
        (1u64..=84).prop_flat_map(|n| (0..=n).prop_map(move |h| (h, n))),
        24,
    )
}

proptest! {
    #[test]
    fn both_days_adds_each_objects_approaches_of_the_two_test_days(
        fwd in counts(), rev in counts(), fwd_paper in counts(), rev_paper in counts(),
    ) {
        // the same approaches at 0.717, fewer or as many detected
        let at_paper = |own: &[(u64, u64)], p: &[(u64, u64)]| -> Vec<(u64, u64)> {
            own.iter().zip(p).map(|(&(_, n), &(h, m))| (h * n / m, n)).collect()
        };
        let (fp, rp) = (at_paper(&fwd, &fwd_paper), at_paper(&rev, &rev_paper));
        let t = both_days(&summary("a", &fwd, &fp), &summary("b", &rev, &rp)).unwrap();
        let mut at_95 = 0;
        for (k, (object, _)) in PAPER_TABLE_II.iter().enumerate() {
            let o = &t["per_object"][sim_name(object).as_str()];
            let (n, h) = (fwd[k].1 + rev[k].1, fwd[k].0 + rev[k].0);
            prop_assert_eq!(o["n"].as_u64(), Some(n));
            prop_assert_eq!(o["detected"].as_u64(), Some(h));
            prop_assert_eq!(o["detected_at_paper_threshold"].as_u64(), Some(fp[k].0 + rp[k].0));
            prop_assert!((o["tpr"].as_f64().unwrap() - h as f64 / n as f64).abs() < 1e-12);
            prop_assert!((o["tpr_forward"].as_f64().unwrap() * fwd[k].1 as f64 - fwd[k].0 as f64).abs() < 1e-9);
            prop_assert!((o["tpr_reversed"].as_f64().unwrap() * rev[k].1 as f64 - rev[k].0 as f64).abs() < 1e-9);
            // at least 95 %, in whole numbers: 20 h >= 19 n
            at_95 += u64::from(20 * h >= 19 * n);
        }
        prop_assert_eq!(t["objects"].as_u64(), Some(24));
        prop_assert_eq!(t["objects_at_95"].as_u64(), Some(at_95));
        prop_assert_eq!(&t["forward"], "a");
        prop_assert_eq!(&t["reversed"], "b");
    }
}

#[test]
fn both_days_refuses_an_object_of_one_day_a_count_that_is_not_one_and_a_rate_out_of_range() {
    let ok: Vec<(u64, u64)> = vec![(23, 24); 24];
    let a = summary("a", &ok, &ok);
    // an object the reversed run lacks
    let mut b = summary("b", &ok, &ok);
    b["model_threshold"]["per_object"]
        .as_object_mut()
        .unwrap()
        .remove("paper-towels");
    let e = both_days(&a, &b).unwrap_err().to_string();
    assert!(e.contains("paper-towels"), "{e}");
    // no approach, a rate above 1, a missing report
    for (field, value) in [("n", json!(0)), ("tpr", json!(1.5)), ("n", json!("24"))] {
        let mut b = summary("b", &ok, &ok);
        b["model_threshold"]["per_object"]["stick"][field] = value.clone();
        let e = both_days(&a, &b).unwrap_err().to_string();
        assert!(e.contains("stick"), "{field} {value}: {e}");
    }
    let e = both_days(&a, &json!({"run": "b"})).unwrap_err().to_string();
    assert!(e.contains("per_object"), "{e}");
}

/// The paper's Table II is over both days: each of its figures is a whole number of
/// 48ths (24 approaches a day) to the 0.1 % it prints, and some are no whole number of
/// 24ths, so it cannot be one day's alone.
#[test]
fn the_papers_table_ii_counts_48_approaches_an_object() {
    let whole =
        |p: f64, of: u32| (0..=of).any(|k| (100.0 * f64::from(k) / f64::from(of) - p).abs() < 0.05);
    for (object, p) in PAPER_TABLE_II {
        assert!(whole(p, 48), "{object} {p}");
    }
    let not_24ths: Vec<_> = PAPER_TABLE_II
        .iter()
        .filter(|(_, p)| !whole(*p, 24))
        .collect();
    assert!(not_24ths.len() >= 12, "{not_24ths:?}");
}
