//! The quickstart's pieces on a tiny field study (`QuickstartOpts::tiny`): simulate both
//! moving-arm studies, train a tiny CNN, evaluate the held-out day through the pipeline,
//! and check the tables, the summary and the plots it writes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../examples/study/mod.rs"]
mod study;

use study::{quickstart, sim_name, QuickstartOpts, PAPER_TABLE_II};

#[test]
fn the_quickstart_runs_end_to_end_on_a_tiny_study() {
    let out = std::env::temp_dir().join(format!("aurasense-quickstart-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let summary = quickstart(&QuickstartOpts {
        out: out.clone(),
        seed: 5,
        trials: 1,
        static_trials: 2,
        tiny: true,
    })
    .unwrap();
    // the three operating points, each a full eval report
    for key in ["model_threshold", "knee", "paper_threshold"] {
        let r = &summary[key];
        for k in ["tpr_static", "tpr_moving", "tnr", "per_object", "confusion"] {
            assert!(r.get(k).is_some(), "{key}.{k}");
        }
        // day 2: 24 objects x 1 trial (moving) + 2 static approaches
        assert_eq!(r["n_positive"], 26, "{key}");
        let c = &r["confusion"];
        assert_eq!(c["tp"].as_u64().unwrap() + c["fn"].as_u64().unwrap(), 26);
        // every object of Table II is evaluated, the moving ones once each
        for (object, _) in PAPER_TABLE_II {
            let n = r["per_object"][sim_name(object).as_str()]["n"]
                .as_u64()
                .unwrap_or(0);
            assert!(n >= 1, "{key}: {object}");
        }
        for k in ["tpr_static", "tpr_moving", "tnr"] {
            let v = r[k].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{key}.{k} = {v}");
        }
    }
    // in both tables every moving-object approach is in one bin, and the bins'
    // detections are the model threshold's true positives of moving objects
    for table in ["wave_pct", "fringes"] {
        let bins = summary["detection_by_wave"][table].as_array().unwrap();
        let sum = |k: &str| bins.iter().map(|b| b[k].as_u64().unwrap()).sum::<u64>();
        assert_eq!(sum("approaches"), 24, "{table}");
        let tpr = summary["model_threshold"]["tpr_moving"].as_f64().unwrap();
        assert_eq!(sum("detected"), (24.0 * tpr).round() as u64, "{table}");
        for b in bins {
            let misses: u64 = b["misses"]
                .as_object()
                .unwrap()
                .values()
                .map(|v| v.as_u64().unwrap())
                .sum();
            let (n, hit) = (
                b["approaches"].as_u64().unwrap(),
                b["detected"].as_u64().unwrap(),
            );
            assert_eq!(misses, n - hit, "{table}");
            // an obstacle closing in crosses fringes; the box on its string as well
            assert!(b["mean_fringes"].as_f64().unwrap() > 0.0, "{table}");
            let d = b["mean_distance_m"].as_f64().unwrap();
            assert!((0.0..0.5).contains(&d), "{table}: {d}");
            let w = b["mean_wave"].as_f64().unwrap();
            assert!(w > 0.0 && w < 0.1, "{table}: {w}");
        }
    }
    assert_eq!(summary["paper_threshold"]["threshold"], 0.717);
    assert_eq!(summary["knee"]["threshold_source"], "knee");
    // the written summary is the returned one
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("quickstart.json")).unwrap())
            .unwrap();
    assert_eq!(written, summary);
    for p in [
        "roc.png",
        "window_roc.png",
        "trace_approach.png",
        "trace_negative.png",
    ] {
        let bytes = std::fs::read(out.join("plots").join(p)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{p}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}
