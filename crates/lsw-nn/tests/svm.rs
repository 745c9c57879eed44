//! SVM tests: scikit-learn reference, separable and non-linear sets, cross-validation.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;

use lsw_nn::{svm_features, Svm, SvmConfig, SvmFeatureConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[derive(serde::Deserialize)]
struct Case {
    c: f64,
    gamma: f64,
    n_support: usize,
    decision: Vec<f64>,
}
#[derive(serde::Deserialize)]
struct Reference {
    x: Vec<Vec<f64>>,
    y: Vec<bool>,
    x_test: Vec<Vec<f64>>,
    cases: Vec<Case>,
}

#[test]
fn matches_scikit_learn_svc() {
    let r: Reference = serde_json::from_str(include_str!("fixtures/svm_reference.json")).unwrap();
    for case in &r.cases {
        let m = Svm::fit(&r.x, &r.y, case.c, case.gamma, &SvmConfig::default()).unwrap();
        let diff = (m.support().len() as f64 - case.n_support as f64).abs();
        assert!(
            diff <= 2.0,
            "C {} gamma {}: {} support vectors, sklearn {}",
            case.c,
            case.gamma,
            m.support().len(),
            case.n_support
        );
        for (x, want) in r.x_test.iter().zip(&case.decision) {
            let got = m.decision(x).unwrap();
            assert!(
                (got - want).abs() < 2e-2,
                "C {} gamma {}: {got} vs sklearn {want}",
                case.c,
                case.gamma
            );
        }
    }
}

fn circles(n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<bool>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..n {
        let inner = i % 2 == 0;
        let r = if inner { 1.0 } else { 2.5 } + rng.random_range(-0.3..0.3);
        let t = rng.random_range(0.0..std::f64::consts::TAU);
        x.push(vec![r * t.cos(), r * t.sin()]);
        y.push(inner);
    }
    (x, y)
}

fn accuracy(m: &Svm, x: &[Vec<f64>], y: &[bool]) -> f64 {
    x.iter()
        .zip(y)
        .filter(|(x, y)| m.predict(x).unwrap() == **y)
        .count() as f64
        / y.len() as f64
}

#[test]
fn learns_separable_and_circles_and_cv_picks_a_nonlinear_kernel() {
    // Linearly separable blobs.
    let blobs = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for i in 0..100 {
            let pos = i % 2 == 0;
            let c = if pos { 2.0 } else { -2.0 };
            x.push(vec![
                c + rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-5.0..5.0),
            ]);
            y.push(pos);
        }
        (x, y)
    };
    let (x, y) = blobs(1);
    let (xt, yt) = blobs(11);
    let (m, rep) = Svm::fit_cv(&x, &y, &SvmConfig::default()).unwrap();
    assert!(rep.best.balanced_accuracy >= 0.99, "{rep:?}");
    assert!(
        accuracy(&m, &xt, &yt) >= 0.98,
        "separable test accuracy {}",
        accuracy(&m, &xt, &yt)
    );
    // Circles: no linear separator exists; a too-wide kernel (tiny gamma) underfits, the
    // CV choice must generalise to a fresh draw.
    let (xc, yc) = circles(200, 2);
    let (xt, yt) = circles(200, 3);
    let (m, rep) = Svm::fit_cv(&xc, &yc, &SvmConfig::default()).unwrap();
    assert!(
        accuracy(&m, &xt, &yt) >= 0.97,
        "test accuracy {}",
        accuracy(&m, &xt, &yt)
    );
    assert!(rep.best.balanced_accuracy >= 0.97);
    let worst = rep
        .grid
        .iter()
        .map(|p| p.balanced_accuracy)
        .fold(1.0, f64::min);
    assert!(
        worst < 0.8,
        "the grid contains underfitting points ({worst})"
    );
    // Sensible: not the widest kernel with the weakest C.
    assert!(!(rep.best.c == 0.1 && rep.best.gamma == 0.03 / 2.0));
    // Round trip through JSON.
    let p = std::env::temp_dir().join(format!("lsw-nn-svm-{}.json", std::process::id()));
    m.save(&p).unwrap();
    let back = Svm::load(&p).unwrap();
    assert_eq!(back.support().len(), m.support().len());
    for x in &xt {
        assert!((back.decision(x).unwrap() - m.decision(x).unwrap()).abs() < 1e-9);
    }
    std::fs::write(&p, "{\"standardizer\":1}").unwrap();
    assert!(Svm::load(&p).is_err());
    let _ = std::fs::remove_file(&p);
}

#[test]
fn bad_data_is_an_error() {
    let cfg = SvmConfig::default();
    assert!(Svm::fit(&[vec![1.0], vec![2.0]], &[true, true], 1.0, 1.0, &cfg).is_err());
    assert!(Svm::fit(&[vec![1.0], vec![2.0, 3.0]], &[true, false], 1.0, 1.0, &cfg).is_err());
    assert!(Svm::fit(&[vec![f64::NAN], vec![2.0]], &[true, false], 1.0, 1.0, &cfg).is_err());
    assert!(Svm::fit(&[vec![1.0], vec![2.0]], &[true, false], -1.0, 1.0, &cfg).is_err());
    let m = Svm::fit(&[vec![1.0], vec![2.0]], &[true, false], 1.0, 1.0, &cfg).unwrap();
    assert!(m.decision(&[1.0, 2.0]).is_err());
}

#[test]
fn window_features_follow_their_definitions() {
    let cfg = SvmFeatureConfig::default();
    let n = cfg.window;
    let fs = cfg.sample_rate_hz;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let white: Vec<f64> = (0..n)
        .map(|_| rng.random_range(-1.0..1.0) * 3f64.sqrt())
        .collect(); // unit variance
    let make = |gain: f64, noise: f64, ripple: f64| -> (Vec<f32>, Vec<f32>) {
        let env = (0..n)
            .map(|i| {
                (gain
                    * (1.0
                        + noise * white[i]
                        + ripple * (std::f64::consts::TAU * 15.0 * i as f64 / fs).sin()))
                    as f32
            })
            .collect();
        let ph = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                (std::f64::consts::TAU * cfg.carrier_hz * t + 2.0 * t + 0.01 * white[(i * 7) % n])
                    .rem_euclid(std::f64::consts::TAU) as f32
            })
            .collect();
        (env, ph)
    };
    let (e, p) = make(1.0, 1e-3, 0.0);
    let base = svm_features(&cfg, &common::polar(&e, &p)).unwrap();
    assert_eq!(base.len(), cfg.n_features());
    // Noise only: the ripple-over-noise features sit near their white-noise values
    // (log10 1 = 0 for the band ratios) ...
    for (i, v) in base[5..10].iter().enumerate() {
        assert!(v.abs() < 1.3, "band {i}: {v}"); // chi-square with 2 x bins dof
    }
    // ... and do not change with the coupling gain or the noise level.
    let (e2, p2) = make(3.0, 3e-3, 0.0);
    let other = svm_features(&cfg, &common::polar(&e2, &p2)).unwrap();
    for i in [0, 1, 3, 4, 5, 6, 7, 8, 9] {
        assert!(
            (base[i] - other[i]).abs() < 1e-4,
            "feature {i}: {} vs {}",
            base[i],
            other[i]
        );
    }
    // A 15 Hz ripple well above the noise: the 10-20 Hz band stands out by its SNR:
    // ripple power (A/2)^2 * 2 (both halves of one bin pair counted once: one-sided (A/2)^2)
    let (e3, p3) = make(1.0, 1e-3, 1e-3);
    let rip = svm_features(&cfg, &common::polar(&e3, &p3)).unwrap();
    let bands = &rip[5..10];
    let top = bands
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    assert_eq!(top, 2, "bands {bands:?}");
    // sigma_d = 1e-3 / sqrt(2) * sqrt(2) / sqrt(480) (diff of unit white noise has std sqrt 2)
    let sd2 = 1e-6 / 480.0;
    let k = 60.0;
    let want = ((0.5e-3f64).powi(2) / (3.0 * sd2 / k)).log10(); // 3 bins in 10-20 Hz
    assert!((bands[2] - want).abs() < 0.15, "{} vs {want}", bands[2]);
    assert!(rip[0] > base[0] + 0.5);
    assert!(svm_features(&cfg, &common::polar(&e[1..], &p[1..])).is_err());
}
