//! Train and evaluate the SVM and the CNN on simulated field studies (lsw-sim).
//!
//! ```text
//! cargo run --release -p lsw-nn --example sim_eval -- [--seed 1] [--static-trials 4]
//!     [--moving-trials 60] [--preset fast|paper] [--out target/sim_eval] [--only static|moving]
//!     [--lr X] [--epochs N] [--steps N] [--patience N]
//!     [--features envelope,phase,context,context_phase] [--norm zscore|carrier]
//!     [--unit X] [--order N] [--cosine FINAL_FRACTION] [--recal BATCHES]
//!     [--dump DIR] [--resume OUT/cnn/last]
//! ```
//!
//! `--resume` continues a CNN run exactly from its `last` checkpoint (network and training
//! config from the checkpoint; `--epochs` raises the epoch limit).
//!
//! `--features`, `--norm`, `--unit`, `--order` set `CnnConfig::features`,
//! `normalisation`, `relative_unit`, `detrend_order`; `--cosine F` sets
//! `TrainConfig::lr_schedule` to a cosine decay to `F` times the learning rate, `--recal N`
//! sets `bn_recalibration_batches`; `--dump DIR` writes the moving-arm
//! recordings' envelope and phase (raw little-endian f32) and `index.json`, then exits.
//!
//! * `field-static-arm`: SVM (RBF, C and gamma by 5-fold CV on day 1 only) on 0.3 s
//!   windows, train day 1, test day 2; TPR and TNR.
//! * `field-moving-arm-static-object`: CNN trained on day 1 (20 % of day-1 recordings
//!   held out for validation / early stopping), per-0.01 s-window accuracy on day 2; the
//!   SVM's 0.3 s figure beside it.
//!
//! Labels (paper, section VI): a positive is the 0.3 s before `impact - 0.2 s`
//! (`[impact - 0.5 s, impact - 0.2 s]`); negatives are recordings without an obstacle
//! (0.3 s windows, or every 0.01 s window for the CNN). The signal chain is lsw-dsp's
//! Butterworth band-pass around the carrier and its streaming FIR Hilbert transformer;
//! envelope `|z|` and phase `arg z` go to lsw-nn.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use lsw_dsp::frontend::{FrontEnd, FrontEndConfig};
use lsw_dsp::Complex32;
use lsw_nn::svm::{svm_features, Svm, SvmConfig, SvmFeatureConfig};
use lsw_nn::{
    split_validation, Class, CnnConfig, CnnModel, Device, FeatureSeries, LabeledSequence, Preset,
    Trainer,
};
use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator};

/// Seconds dropped at the start of every obstacle-free recording: the band-pass filter's
/// start-up transient (about 3 ms to settle below 1e-3 of the carrier) must not enter
/// a negative window's context.
const WARMUP_S: f64 = 0.02;

/// Seconds before impact where the positive window starts and ends.
const POS_START_S: f64 = 0.5;
const POS_END_S: f64 = 0.2;

struct Rec {
    /// The aligned analytic signal (lsw-dsp's front end).
    z: Vec<Complex32>,
    day: u32,
    /// Positive label range in samples of the (cropped) signal.
    positive: Option<std::ops::Range<usize>>,
    fs: f64,
    carrier: f64,
}

struct Args {
    seed: u64,
    static_trials: usize,
    moving_trials: usize,
    preset: Preset,
    out: PathBuf,
    only: Option<String>,
    lr: Option<f64>,
    features: Option<Vec<lsw_nn::Feature>>,
    epochs: Option<usize>,
    steps: Option<usize>,
    dump: Option<PathBuf>,
    norm: Option<lsw_nn::Normalisation>,
    unit: Option<f64>,
    order: Option<usize>,
    patience: Option<usize>,
    resume: Option<PathBuf>,
    cosine: Option<f64>,
    recal: Option<usize>,
}

fn parse() -> Result<Args> {
    let mut a = Args {
        seed: 1,
        static_trials: 4,
        moving_trials: 60,
        preset: Preset::Fast,
        out: PathBuf::from("target/sim_eval"),
        only: None,
        lr: None,
        features: None,
        epochs: None,
        steps: None,
        dump: None,
        norm: None,
        unit: None,
        order: None,
        patience: None,
        resume: None,
        cosine: None,
        recal: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--seed" => a.seed = v()?.parse()?,
            "--static-trials" => a.static_trials = v()?.parse()?,
            "--moving-trials" => a.moving_trials = v()?.parse()?,
            "--preset" => a.preset = v()?.parse()?,
            "--out" => a.out = PathBuf::from(v()?),
            "--only" => a.only = Some(v()?),
            "--lr" => a.lr = Some(v()?.parse()?),
            "--epochs" => a.epochs = Some(v()?.parse()?),
            "--steps" => a.steps = Some(v()?.parse()?),
            "--dump" => a.dump = Some(PathBuf::from(v()?)),
            "--norm" => {
                a.norm = Some(match v()?.as_str() {
                    "zscore" => lsw_nn::Normalisation::ZScore,
                    "carrier" => lsw_nn::Normalisation::CarrierRelative,
                    n => bail!("unknown normalisation {n} (zscore, carrier)"),
                })
            }
            "--unit" => a.unit = Some(v()?.parse()?),
            "--order" => a.order = Some(v()?.parse()?),
            "--patience" => a.patience = Some(v()?.parse()?),
            "--resume" => a.resume = Some(PathBuf::from(v()?)),
            "--cosine" => a.cosine = Some(v()?.parse()?),
            "--recal" => a.recal = Some(v()?.parse()?),
            "--features" => {
                a.features = Some(
                    v()?.split(',')
                        .map(|f| match f {
                            "envelope" => Ok(lsw_nn::Feature::Envelope),
                            "phase" => Ok(lsw_nn::Feature::PhaseDeviation),
                            "context" => Ok(lsw_nn::Feature::ContextEnvelope),
                            "context_phase" => Ok(lsw_nn::Feature::ContextPhase),
                            _ => bail!(
                                "unknown feature {f} (envelope, phase, context, context_phase)"
                            ),
                        })
                        .collect::<Result<_>>()?,
                )
            }
            "--help" | "-h" => {
                println!("sim_eval [--seed N] [--static-trials N] [--moving-trials N] [--preset fast|paper] [--out DIR] [--only static|moving] [--lr X] [--epochs N] [--steps N] [--features envelope,phase,context,context_phase] [--norm zscore|carrier] [--unit X] [--order N] [--patience N] [--cosine FINAL_FRACTION] [--recal BATCHES] [--resume DIR] [--dump DIR]");
                std::process::exit(0);
            }
            _ => bail!("unknown argument {k}"),
        }
    }
    Ok(a)
}

/// The front end every recording goes through: lsw-dsp's default (band-pass, streaming
/// FIR Hilbert transformer, latency dropped) without its warm-up crop, which the
/// negatives' `WARMUP_S` does here.
fn front_end(fs: f64, carrier: f64) -> FrontEndConfig {
    FrontEndConfig {
        warmup_s: 0.0,
        ..FrontEndConfig::for_signal(fs, carrier)
    }
}

fn analytic(samples: &[f32], fs: f64, carrier: f64) -> Result<Vec<Complex32>> {
    Ok(FrontEnd::analytic(&front_end(fs, carrier), samples)?)
}

/// Simulate a scenario and keep, per recording, the analytic signal (positives cropped to
/// the 0.8 s before `impact - 0.2 s`, enough for the positive range and its context).
fn simulate(scenario: Scenario, trials: usize, seed: u64) -> Result<Vec<Rec>> {
    let cfg = SimConfig::default();
    let opts = ScenarioOptions {
        trials: Some(trials),
        ..ScenarioOptions::default()
    };
    let specs = scenario_trials(&cfg, scenario, seed, &opts)?;
    let sim = Simulator::new(cfg, seed)?;
    let t0 = Instant::now();
    let n = specs.len();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = (|| -> Result<Rec> {
                    let rec = sim.simulate_recording(&specs[i])?;
                    let fs = f64::from(rec.meta.sample_rate);
                    let carrier = rec.meta.carrier_hz;
                    let z = analytic(&rec.samples, fs, carrier)?;
                    let env_len = z.len();
                    let (lo, positive) = match rec.meta.impact_time_s {
                        Some(t) => {
                            let a = ((t - POS_START_S) * fs).round() as usize;
                            let b = (((t - POS_END_S) * fs).round() as usize).min(env_len);
                            let lo = a.saturating_sub((0.3 * fs) as usize + 960);
                            if a >= b {
                                bail!("{}: impact at {t} s leaves no positive window", rec.meta.id);
                            }
                            (lo, Some((a - lo)..(b - lo)))
                        }
                        None => (((WARMUP_S * fs).round() as usize).min(env_len), None),
                    };
                    let hi = positive.as_ref().map_or(env_len, |p| p.end + lo);
                    Ok(Rec {
                        z: z[lo..hi].to_vec(),
                        day: rec.meta.day,
                        positive,
                        fs,
                        carrier,
                    })
                })();
                if let Ok(mut v) = results.lock() {
                    v.push((i, r));
                }
            });
        }
    });
    let mut v = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("poisoned"))?;
    v.sort_by_key(|(i, _)| *i);
    let recs: Vec<Rec> = v.into_iter().map(|(_, r)| r).collect::<Result<_>>()?;
    let pos = recs.iter().filter(|r| r.positive.is_some()).count();
    eprintln!(
        "{scenario}: {} recordings ({pos} positive) simulated in {:.1} s",
        recs.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok(recs)
}

/// SVM feature rows and labels of the 0.3 s windows of `recs` on `day`.
fn svm_rows(recs: &[Rec], day: u32, fcfg: &SvmFeatureConfig) -> Result<(Vec<Vec<f64>>, Vec<bool>)> {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let w = fcfg.window;
    for r in recs.iter().filter(|r| r.day == day) {
        match &r.positive {
            Some(p) => {
                let s = p.end.saturating_sub(w).max(p.start);
                if s + w <= r.z.len() {
                    x.push(svm_features(fcfg, &r.z[s..s + w])?);
                    y.push(true);
                }
            }
            None => {
                for s in (0..r.z.len().saturating_sub(w - 1)).step_by(w) {
                    x.push(svm_features(fcfg, &r.z[s..s + w])?);
                    y.push(false);
                }
            }
        }
    }
    Ok((x, y))
}

#[derive(serde::Serialize, Default, Clone, Copy)]
struct Rates {
    tpr: f64,
    tnr: f64,
    accuracy: f64,
    balanced: f64,
    positives: usize,
    negatives: usize,
}

fn rates(pred: &[bool], truth: &[bool]) -> Rates {
    let p = truth.iter().filter(|&&t| t).count();
    let n = truth.len() - p;
    let tp = pred.iter().zip(truth).filter(|(a, b)| **a && **b).count();
    let tn = pred.iter().zip(truth).filter(|(a, b)| !**a && !**b).count();
    let tpr = tp as f64 / p.max(1) as f64;
    let tnr = tn as f64 / n.max(1) as f64;
    Rates {
        tpr,
        tnr,
        accuracy: (tp + tn) as f64 / truth.len().max(1) as f64,
        balanced: 0.5 * (tpr + tnr),
        positives: p,
        negatives: n,
    }
}

fn svm_eval(recs: &[Rec], train_day: u32, test_day: u32) -> Result<(Rates, serde_json::Value)> {
    let fs = recs.first().map_or(96_000.0, |r| r.fs);
    let carrier = recs.first().map_or(19_000.0, |r| r.carrier);
    let fcfg = SvmFeatureConfig {
        sample_rate_hz: fs,
        carrier_hz: carrier,
        ..SvmFeatureConfig::default()
    };
    let (xtr, ytr) = svm_rows(recs, train_day, &fcfg)?;
    let (xte, yte) = svm_rows(recs, test_day, &fcfg)?;
    let t0 = Instant::now();
    let (svm, cv) = Svm::fit_cv(&xtr, &ytr, &SvmConfig::default())?;
    let pred: Vec<bool> = xte
        .iter()
        .map(|x| svm.predict(x))
        .collect::<lsw_nn::Result<_>>()?;
    let r = rates(&pred, &yte);
    eprintln!(
        "SVM: {} train / {} test windows, CV best C {} gamma {:.4} (CV balanced acc {:.3}), {} SVs, {:.1} s",
        xtr.len(),
        xte.len(),
        cv.best.c,
        cv.best.gamma,
        cv.best.balanced_accuracy,
        svm.support.len(),
        t0.elapsed().as_secs_f64()
    );
    Ok((
        r,
        serde_json::json!({"c": cv.best.c, "gamma": cv.best.gamma, "cv_balanced_accuracy": cv.best.balanced_accuracy, "support_vectors": svm.support.len()}),
    ))
}

fn sequences(recs: &[Rec], day: u32, cfg: &CnnConfig) -> Result<Vec<LabeledSequence>> {
    let mut v = Vec::new();
    for r in recs.iter().filter(|r| r.day == day) {
        let s = Arc::new(FeatureSeries::from_analytic(cfg, &r.z)?);
        v.push(match &r.positive {
            Some(p) => LabeledSequence {
                series: s,
                class: Class::Positive,
                range: p.clone(),
            },
            None => LabeledSequence::whole(s, Class::Negative),
        });
    }
    Ok(v)
}

fn cnn_eval(model: &CnnModel, seqs: &[LabeledSequence]) -> Result<Rates> {
    let cfg = model.config();
    let (mut pred, mut truth) = (Vec::new(), Vec::new());
    for s in seqs {
        let ends = s.ends(cfg, cfg.window);
        let p = model.score_series(&s.series, &ends, 64)?;
        pred.extend(p.iter().map(|&v| v > 0.5));
        truth.extend(std::iter::repeat_n(s.class == Class::Positive, p.len()));
    }
    Ok(rates(&pred, &truth))
}

/// Write each recording's envelope and phase as raw little-endian f32 files
/// (`{i}.env.f32`, `{i}.phase.f32`) and `index.json` (day, positive range, rates).
fn dump(recs: &[Rec], dir: &std::path::Path) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut index = Vec::new();
    for (i, r) in recs.iter().enumerate() {
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let env: Vec<f32> = r.z.iter().map(|c| c.norm()).collect();
        let phase: Vec<f32> = r.z.iter().map(|c| c.arg()).collect();
        std::fs::write(dir.join(format!("{i}.env.f32")), bytes(&env))?;
        std::fs::write(dir.join(format!("{i}.phase.f32")), bytes(&phase))?;
        index.push(serde_json::json!({"i": i, "day": r.day, "len": r.z.len(),
            "positive": r.positive.as_ref().map(|p| [p.start, p.end]), "fs": r.fs, "carrier": r.carrier}));
    }
    std::fs::write(
        dir.join("index.json"),
        serde_json::to_string_pretty(&index)?,
    )?;
    eprintln!("dumped {} recordings to {}", recs.len(), dir.display());
    Ok(())
}

fn main() -> Result<()> {
    let a = parse()?;
    std::fs::create_dir_all(&a.out)?;
    let mut report = serde_json::Map::new();
    let (train_day, test_day) = (1u32, 2u32); // lsw-sim numbers the field-study days 1 and 2
    if a.only.as_deref() != Some("moving") {
        let recs = simulate(Scenario::FieldStaticArm, a.static_trials, a.seed)?;
        let (r, info) = svm_eval(&recs, train_day, test_day)?;
        println!("field-static-arm  SVM (0.3 s windows, day 1 -> day 2): TPR {:.2} %  TNR {:.2} %  ({} pos / {} neg test windows)", 100.0 * r.tpr, 100.0 * r.tnr, r.positives, r.negatives);
        report.insert(
            "static_svm".into(),
            serde_json::json!({"rates": r, "model": info}),
        );
    }
    if a.only.as_deref() != Some("static") {
        let recs = simulate(
            Scenario::FieldMovingArmStaticObject,
            a.moving_trials,
            a.seed,
        )?;
        if let Some(dir) = &a.dump {
            dump(&recs, dir)?;
            return Ok(());
        }
        let (sr, info) = svm_eval(&recs, train_day, test_day)?;
        let fs = recs.first().map_or(96_000.0, |r| r.fs);
        let carrier = recs.first().map_or(19_000.0, |r| r.carrier);
        let mut cfg = CnnConfig {
            sample_rate_hz: fs,
            carrier_hz: carrier,
            front_end: Some(front_end(fs, carrier)),
            ..a.preset.cnn()
        };
        if let Some(f) = &a.features {
            cfg.features = f.clone();
        }
        if let Some(n) = a.norm {
            cfg.normalisation = n;
        }
        if let Some(u) = a.unit {
            cfg.relative_unit = u;
        }
        if let Some(o) = a.order {
            cfg.detrend_order = o;
        }
        let mut tcfg = lsw_nn::TrainConfig {
            seed: a.seed,
            ..a.preset.train()
        };
        if let Some(lr) = a.lr {
            tcfg.learning_rate = lr;
        }
        if let Some(e) = a.epochs {
            tcfg.max_epochs = e;
        }
        if let Some(p) = a.patience {
            tcfg.patience = p;
        }
        if let Some(st) = a.steps {
            tcfg.steps_per_epoch = st;
        }
        if let Some(f) = a.cosine {
            tcfg.lr_schedule = lsw_nn::LrSchedule::Cosine { final_fraction: f };
        }
        if let Some(n) = a.recal {
            tcfg.bn_recalibration_batches = n;
        }
        let resumed = match &a.resume {
            Some(dir) => {
                let mut t = Trainer::resume(dir, &Device::Cpu)?;
                if let Some(e) = a.epochs {
                    t.set_max_epochs(e);
                }
                cfg = t.model().config().clone();
                Some(t)
            }
            None => None,
        };
        let day1 = sequences(&recs, train_day, &cfg)?;
        let test = sequences(&recs, test_day, &cfg)?;
        drop(recs);
        let (train, val) = split_validation(&day1, 0.2, a.seed);
        let mut t = match resumed {
            Some(t) => t,
            None => Trainer::new(&cfg, &tcfg, &Device::Cpu)?,
        };
        t.describe(
            "lsw-sim field-moving-arm-static-object",
            format!(
                "train day 1 ({} seqs), validation {} day-1 seqs, test day 2 ({} seqs), seed {}",
                train.len(),
                val.len(),
                test.len(),
                a.seed
            ),
        );
        let t0 = Instant::now();
        let rep = t.fit(&train, &val, Some(&a.out.join("cnn")))?;
        for e in &rep.epochs {
            eprintln!(
                "epoch {:>3}: train loss {:.4} acc {:.3} | val loss {:.4} acc {:.3}",
                e.epoch,
                e.train_loss,
                e.train_accuracy,
                e.val_loss.unwrap_or(f64::NAN),
                e.val_accuracy.unwrap_or(f64::NAN)
            );
        }
        eprintln!(
            "CNN trained in {:.1} s, {} epochs, best {:?}",
            t0.elapsed().as_secs_f64(),
            rep.epochs.len(),
            rep.best_epoch
        );
        let cr = cnn_eval(t.model(), &test)?;
        println!(
            "field-moving-arm-static-object  CNN ({:?} preset, 0.01 s windows, day 1 -> day 2): accuracy {:.2} %  balanced {:.2} %  (TPR {:.2} %, TNR {:.2} %; {} pos / {} neg windows)",
            a.preset, 100.0 * cr.accuracy, 100.0 * cr.balanced, 100.0 * cr.tpr, 100.0 * cr.tnr, cr.positives, cr.negatives
        );
        println!(
            "field-moving-arm-static-object  SVM (0.3 s windows, day 1 -> day 2): accuracy {:.2} %  balanced {:.2} %  (TPR {:.2} %, TNR {:.2} %)",
            100.0 * sr.accuracy, 100.0 * sr.balanced, 100.0 * sr.tpr, 100.0 * sr.tnr
        );
        report.insert("moving_cnn".into(), serde_json::json!({"rates": cr, "epochs": rep.epochs.len(), "best_epoch": rep.best_epoch, "preset": format!("{:?}", a.preset), "config": cfg}));
        report.insert(
            "moving_svm".into(),
            serde_json::json!({"rates": sr, "model": info}),
        );
    }
    let path = a.out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)?;
    eprintln!("report written to {}", path.display());
    Ok(())
}
