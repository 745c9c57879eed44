//! The int8 path (`lsw_nn::engine::{qgemm, Int8Engine}`): every available GEMM kernel
//! equals the portable one exactly on random shapes (odd m and n, kdim not a multiple of
//! 4, overlapping and gapped strided rows, slices with and without slack, 1 and 2
//! threads); a kernel the machine lacks is refused; the int8 engine's probabilities track
//! the f32 engine's on calibration-like windows and are bit-identical across kernels,
//! batches and threads; calibrations round-trip through JSON and a mismatched one is
//! refused; bad forward arguments are typed errors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::perturbed_model as model;
use lsw_nn::engine::{
    qgemm, Engine, EngineConfig, Int8Calibration, Int8Engine, Int8Workspace, Kernel, PackedB,
};
use lsw_nn::{CnnConfig, NnError};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// `C` of every available kernel for one problem, checked equal to the portable one.
fn check_kernels(a: &[u8], m: usize, lda: usize, w: &[i8], kdim: usize, n: usize, threads: usize) {
    let b = PackedB::new(w, kdim, n).unwrap();
    let p = (threads > 1).then(|| pool(threads));
    let mut want = vec![0i32; m * n];
    qgemm(Kernel::Portable, a, m, lda, &b, &mut want, None).unwrap();
    // Spot-check the reference itself.
    for &(r, j) in &[(0, 0), (m - 1, n - 1), (m / 2, n / 2)] {
        let s: i32 = (0..kdim)
            .map(|k| i32::from(a[r * lda + k]) * i32::from(w[k * n + j]))
            .sum();
        assert_eq!(want[r * n + j], s);
    }
    for k in Kernel::available() {
        let mut c = vec![i32::MIN; m * n];
        qgemm(k, a, m, lda, &b, &mut c, p.as_ref()).unwrap();
        assert!(
            c == want,
            "{k} differs from portable: m {m} kdim {kdim} n {n} lda {lda} len {} threads {threads}",
            a.len()
        );
    }
}

fn random_problem(
    seed: u64,
    m: usize,
    kdim: usize,
    n: usize,
    lda: usize,
    slack: usize,
) -> (Vec<u8>, Vec<i8>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let len = (m - 1) * lda + kdim + slack;
    let a = (0..len).map(|_| rng.random::<u8>()).collect();
    let w = (0..kdim * n).map(|_| rng.random::<i8>()).collect();
    (a, w)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn kernels_equal_portable_on_random_shapes(
        seed in any::<u64>(),
        m in 1usize..48,
        kdim in 1usize..300,
        n in 1usize..150,
        lda_delta in -40i64..40,
        slack in 0usize..80,
        threads in 1usize..3,
    ) {
        let lda = (kdim as i64 + lda_delta).max(1) as usize;
        let (a, w) = random_problem(seed, m, kdim, n, lda, slack);
        check_kernels(&a, m, lda, &w, kdim, n, threads);
    }
}

#[test]
fn kernels_equal_portable_on_the_paper_layers() {
    // Layer 1 (2 channels: kdim 14, lda 4), a middle and the last layer (kdim 1792,
    // lda 512), batch 1 and the extreme values of u8 x s8.
    for &(m, kdim, n, lda, slack) in &[
        (480, 14, 256, 4, 0),
        (480, 14, 256, 4, 64),
        (60, 1792, 256, 512, 64),
        (8, 1792, 256, 512, 0),
        (37, 1792, 256, 512, 64),
        // 2.5 windows of layer 2: over every kernel's split limit, so 2 threads split it
        (600, 1792, 256, 512, 64),
    ] {
        let (a, w) = random_problem(m as u64, m, kdim, n, lda, slack);
        check_kernels(&a, m, lda, &w, kdim, n, 1);
        check_kernels(&a, m, lda, &w, kdim, n, 2);
        let a_max = vec![255u8; a.len()];
        let w_min = vec![-128i8; w.len()];
        check_kernels(&a_max, m, lda, &w_min, kdim, n, 1);
    }
}

#[test]
fn detect_and_available_agree() {
    let avail = Kernel::available();
    assert!(avail.contains(&Kernel::detect()));
    assert_eq!(avail.first(), Some(&Kernel::detect()));
    assert_eq!(avail.last(), Some(&Kernel::Portable));
    for k in Kernel::ALL {
        assert_eq!(k.is_available(), avail.contains(&k));
        assert_eq!(Kernel::from_name(k.name()), Some(k));
    }
    eprintln!(
        "available kernels: {}",
        avail
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
}

fn small_cfg() -> CnnConfig {
    CnnConfig {
        window: 64,
        context: 128,
        layers: 3,
        channels: 8,
        ..CnnConfig::paper()
    }
}

/// Calibration-like windows: smooth random signals around zero (z-scored features).
fn windows(n: usize, len: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = Vec::with_capacity(n * len);
    for _ in 0..n {
        let (f, ph, amp) = (
            rng.random_range(0.02f32..0.3),
            rng.random_range(0.0f32..6.3),
            rng.random_range(0.3f32..1.5),
        );
        for i in 0..len {
            let noise: f32 = rng.random_range(-0.5..0.5);
            v.push(amp * (f * i as f32 + ph).sin() + noise);
        }
    }
    v
}

#[test]
fn int8_tracks_f32_and_is_identical_across_kernels() {
    for seed in [1u64, 2, 3] {
        let m = model(&small_cfg(), seed);
        let engine = Engine::from_model(&m).unwrap();
        let wl = engine.window_len();
        let calib =
            Int8Calibration::from_windows(&engine, &windows(64, wl, seed + 100), 64).unwrap();
        let n = 200;
        let x = windows(n, wl, seed + 200);
        let mut ws = lsw_nn::engine::Workspace::new(&engine, n);
        let mut p32 = vec![0.0f32; n];
        engine.forward(&x, n, &mut ws, &mut p32).unwrap();

        let mut reference: Option<Vec<f32>> = None;
        for kernel in Kernel::available() {
            for threads in [1usize, 2] {
                let q = Int8Engine::with_kernel(&engine, &calib, EngineConfig { threads }, kernel)
                    .unwrap();
                assert_eq!(q.kernel(), kernel);
                let mut qws = Int8Workspace::new(&q, n);
                let mut p8 = vec![0.0f32; n];
                q.forward(&x, n, &mut qws, &mut p8).unwrap();
                // Smaller batches through the same workspace give the same values.
                let mut p8b = vec![0.0f32; 7];
                q.forward(&x[..7 * wl], 7, &mut qws, &mut p8b).unwrap();
                assert_eq!(&p8[..7], &p8b[..], "{kernel} threads {threads} batch 7");
                match &reference {
                    None => {
                        let diffs: Vec<f32> =
                            p8.iter().zip(&p32).map(|(a, b)| (a - b).abs()).collect();
                        let max = diffs.iter().copied().fold(0.0f32, f32::max);
                        let mean = diffs.iter().sum::<f32>() / n as f32;
                        let agree = p8
                            .iter()
                            .zip(&p32)
                            .filter(|(a, b)| (**a > 0.5) == (**b > 0.5))
                            .count();
                        eprintln!(
                            "seed {seed}: |p_int8 - p_f32| max {max:.4} mean {mean:.5}, \
                             decisions agree {agree}/{n}"
                        );
                        assert!(max < 0.05, "seed {seed}: max |dp| {max}");
                        assert!(mean < 0.01, "seed {seed}: mean |dp| {mean}");
                        assert!(agree >= n * 97 / 100, "seed {seed}: {agree}/{n} agree");
                        reference = Some(p8);
                    }
                    Some(r) => assert_eq!(r, &p8, "{kernel} threads {threads}"),
                }
            }
        }
    }
}

/// The team's split by column panels (AMX, and every kernel's layers with few rows) and
/// by rows: 130 channels are three panels, the last one partial, and with 4 threads one
/// thread has no panel at all; an odd depth and odd batches, so that some layers are
/// shared by rows and some by panels. Every kernel and thread count gives the
/// one-thread portable result, bit for bit.
#[test]
fn team_passes_equal_one_thread_on_odd_widths() {
    let cfg = CnnConfig {
        window: 48,
        context: 96,
        layers: 5,
        channels: 130,
        ..CnnConfig::paper()
    };
    let engine = Engine::from_model(&model(&cfg, 11)).unwrap();
    let wl = engine.window_len();
    let calib = Int8Calibration::from_windows(&engine, &windows(32, wl, 12), 32).unwrap();
    let x = windows(5, wl, 13);
    let reference = {
        let q = Int8Engine::with_kernel(
            &engine,
            &calib,
            EngineConfig { threads: 1 },
            Kernel::Portable,
        )
        .unwrap();
        let mut ws = Int8Workspace::new(&q, 5);
        let mut p = vec![0.0f32; 5];
        q.forward(&x, 5, &mut ws, &mut p).unwrap();
        p
    };
    for kernel in Kernel::available() {
        for threads in [1usize, 2, 3, 4] {
            let q =
                Int8Engine::with_kernel(&engine, &calib, EngineConfig { threads }, kernel).unwrap();
            let mut ws = Int8Workspace::new(&q, 5);
            for batch in [1usize, 3, 5] {
                let mut p = vec![0.0f32; batch];
                q.forward(&x[..batch * wl], batch, &mut ws, &mut p).unwrap();
                assert_eq!(
                    p,
                    reference[..batch],
                    "{kernel} threads {threads} batch {batch}"
                );
            }
        }
    }
}

/// Clones of a 2-thread engine share its team: four threads running passes at once
/// (those that find the team busy run alone) and passes from inside a rayon pool all
/// give the one-thread result, and none deadlocks.
#[test]
fn concurrent_passes_on_one_team_agree() {
    let engine = Engine::from_model(&model(&small_cfg(), 21)).unwrap();
    let wl = engine.window_len();
    let calib = Int8Calibration::from_windows(&engine, &windows(16, wl, 22), 16).unwrap();
    let x = windows(3, wl, 23);
    let forward = |q: &Int8Engine| {
        let mut ws = Int8Workspace::new(q, 3);
        let mut p = vec![0.0f32; 3];
        q.forward(&x, 3, &mut ws, &mut p).unwrap();
        p
    };
    let one = forward(&Int8Engine::new(&engine, &calib, EngineConfig { threads: 1 }).unwrap());
    let team = Int8Engine::new(&engine, &calib, EngineConfig { threads: 2 }).unwrap();
    std::thread::scope(|s| {
        for _ in 0..4 {
            let q = team.clone();
            let (one, forward) = (&one, &forward);
            s.spawn(move || {
                for _ in 0..50 {
                    assert_eq!(&forward(&q), one);
                }
            });
        }
    });
    let outer = pool(2);
    outer.install(|| {
        rayon::scope(|s| {
            for _ in 0..8 {
                s.spawn(|_| assert_eq!(forward(&team), one));
            }
        })
    });
}

#[test]
fn calibration_round_trips_through_json() {
    let engine = Engine::from_model(&model(&small_cfg(), 4)).unwrap();
    let wl = engine.window_len();
    let calib = Int8Calibration::from_windows(&engine, &windows(16, wl, 9), 16).unwrap();
    assert_eq!(calib.version(), Int8Calibration::VERSION);
    assert_eq!(calib.windows(), 16);
    assert_eq!(calib.input_range().len(), 3);
    assert!(calib
        .input_range()
        .iter()
        .all(|m| m.is_finite() && *m > 0.0));
    let json = calib.to_json().unwrap();
    let back = Int8Calibration::from_json(&json).unwrap();
    assert_eq!(back, calib);
    // The engine built from the round-tripped calibration computes the same.
    let a = Int8Engine::new(&engine, &calib, EngineConfig::default()).unwrap();
    let b = Int8Engine::new(&engine, &back, EngineConfig::default()).unwrap();
    let x = windows(3, wl, 10);
    let (mut pa, mut pb) = ([0.0f32; 3], [0.0f32; 3]);
    a.forward(&x, 3, &mut Int8Workspace::new(&a, 3), &mut pa)
        .unwrap();
    b.forward(&x, 3, &mut Int8Workspace::new(&b, 3), &mut pb)
        .unwrap();
    assert_eq!(pa, pb);
}

#[test]
fn mismatched_or_bad_calibration_is_refused() {
    let engine = Engine::from_model(&model(&small_cfg(), 5)).unwrap();
    let wl = engine.window_len();
    let calib = Int8Calibration::from_windows(&engine, &windows(8, wl, 1), 8).unwrap();
    let cfg = EngineConfig::default();
    // the config-only check accepts the calibration's own network
    calib.check_config(&small_cfg()).unwrap();

    // Another network: more channels, another depth.
    for other in [
        CnnConfig {
            channels: 4,
            ..small_cfg()
        },
        CnnConfig {
            layers: 2,
            ..small_cfg()
        },
    ] {
        let e2 = Engine::from_model(&model(&other, 5)).unwrap();
        let err = Int8Engine::new(&e2, &calib, cfg).unwrap_err();
        assert!(matches!(err, NnError::InvalidData { .. }), "{err}");
        // and the config-only check refuses it the same way
        let err = calib.check_config(&other).unwrap_err();
        assert!(matches!(err, NnError::InvalidData { .. }), "{err}");
    }

    let json = calib.to_json().unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut w = v.clone();
        f(&mut w);
        Int8Calibration::from_json(&w.to_string())
    };
    assert!(edit(&|w| w["version"] = 99.into()).is_err());
    assert!(edit(&|w| w["input_range"][1] = 0.0.into()).is_err());
    assert!(edit(&|w| w["input_range"][0] = (-1.0).into()).is_err());
    assert!(edit(&|w| {
        w["input_range"].as_array_mut().unwrap().pop();
    })
    .is_err());
    assert!(edit(&|w| w["input_range"] = "x".into()).is_err());
    assert!(Int8Calibration::from_json("not json").is_err());
    v["windows"] = 3.into();
    assert!(Int8Calibration::from_json(&v.to_string()).is_ok());

    // Calibration inputs are checked too.
    assert!(Int8Calibration::from_windows(&engine, &windows(2, wl, 1), 0).is_err());
    assert!(Int8Calibration::from_windows(&engine, &windows(2, wl, 1), 3).is_err());
    let mut bad = windows(2, wl, 1);
    bad[5] = f32::NAN;
    assert!(matches!(
        Int8Calibration::from_windows(&engine, &bad, 2),
        Err(NnError::NonFinite { .. })
    ));
    // Zero threads.
    assert!(Int8Engine::new(&engine, &calib, EngineConfig { threads: 0 }).is_err());
}

#[test]
fn forcing_an_unavailable_kernel_is_an_error() {
    let engine = Engine::from_model(&model(&small_cfg(), 6)).unwrap();
    let calib =
        Int8Calibration::from_windows(&engine, &windows(4, engine.window_len(), 2), 4).unwrap();
    let b = PackedB::new(&[1, 2, 3, 4], 2, 2).unwrap();
    for k in Kernel::ALL {
        let built = Int8Engine::with_kernel(&engine, &calib, EngineConfig::default(), k);
        let mut c = [0i32; 2];
        let direct = qgemm(k, &[1, 2], 1, 2, &b, &mut c, None);
        if k.is_available() {
            assert_eq!(built.unwrap().kernel(), k);
            direct.unwrap();
            assert_eq!(c, [1 + 2 * 3, 2 + 2 * 4]);
        } else {
            assert!(matches!(built, Err(NnError::InvalidConfig { .. })));
            assert!(matches!(direct, Err(NnError::InvalidConfig { .. })));
            assert!(k.require().is_err());
        }
    }
}

#[test]
fn forward_refuses_bad_arguments() {
    let engine = Engine::from_model(&model(&small_cfg(), 7)).unwrap();
    let wl = engine.window_len();
    let calib = Int8Calibration::from_windows(&engine, &windows(4, wl, 3), 4).unwrap();
    let q = Int8Engine::new(&engine, &calib, EngineConfig::default()).unwrap();
    assert_eq!(q.window_len(), wl);
    assert_eq!(q.threads(), 1);
    let mut ws = Int8Workspace::new(&q, 2);
    assert_eq!(ws.max_batch(), 2);
    let x = windows(3, wl, 4);
    let mut out = [0.0f32; 3];
    assert!(matches!(
        q.forward(&x[..0], 0, &mut ws, &mut out[..0]),
        Err(NnError::InvalidConfig { .. })
    ));
    assert!(matches!(
        q.forward(&x, 3, &mut ws, &mut out),
        Err(NnError::InvalidConfig { .. })
    ));
    assert!(matches!(
        q.forward(&x[..wl], 2, &mut ws, &mut out[..2]),
        Err(NnError::LengthMismatch { .. })
    ));
    assert!(matches!(
        q.forward(&x[..wl], 1, &mut ws, &mut out[..2]),
        Err(NnError::LengthMismatch { .. })
    ));
    let mut bad = x[..wl].to_vec();
    bad[3] = f32::INFINITY;
    assert!(matches!(
        q.forward(&bad, 1, &mut ws, &mut out[..1]),
        Err(NnError::NonFinite { index: 3, .. })
    ));
    // A workspace of another network.
    let other = Engine::from_model(&model(
        &CnnConfig {
            channels: 4,
            ..small_cfg()
        },
        7,
    ))
    .unwrap();
    let oc = Int8Calibration::from_windows(&other, &windows(2, wl, 3), 2).unwrap();
    let oq = Int8Engine::new(&other, &oc, EngineConfig::default()).unwrap();
    let mut ows = Int8Workspace::new(&oq, 2);
    assert!(matches!(
        q.forward(&x[..wl], 1, &mut ows, &mut out[..1]),
        Err(NnError::InvalidConfig { .. })
    ));
    // Extreme (but finite) inputs saturate instead of failing.
    let big = vec![1e30f32; wl];
    q.forward(&big, 1, &mut ws, &mut out[..1]).unwrap();
    assert!((0.0..=1.0).contains(&out[0]));
}
