//! `aurasense calibrate`: chooses the carrier from a sweep recording and a noise
//! recording.
//!
//! ```text
//! aurasense calibrate --sweep SWEEP.wav --noise NOISE.wav [--band-min HZ] [--band-max HZ]
//!     [--segment N] [--plot OUT.png] [--healthy HEALTHY.wav ...] [--watchdog-out W.json]
//!     [--json] [--no-progress] [--threads N]
//! ```
//!
//! With `--healthy`, it also calibrates the pipeline's signal-health watchdog from
//! healthy recordings at the chosen carrier (lsw-runtime's `WatchdogCalibrator`: the
//! carrier band, disconnect level, DC band and clipping count, from 5 ms chunks) and
//! reports the statistics and thresholds; `--watchdog-out` writes them as a
//! `watchdog.json` for a model folder.
//!
//! # How the carrier is chosen
//!
//! Both recordings (mono WAV, the same sample rate) get lsw-dsp's Welch PSD (periodic
//! Hann, `--segment` samples, default 4096: 23.4 Hz bins at 96 kHz, 50 % overlap).
//! The response is the PSD of the recorded sweep: the paper's sweep is linear at equal
//! intensity, so its excitation spectrum is flat and the recorded PSD is the link's
//! `|H(f)|²` times a constant (plus the sweep recording's own noise). The noise is the
//! PSD of the recording with the exciter silent and the arm moving as in operation
//! (lsw-sim's `arm-noise`). lsw-dsp's `select_carrier` then picks, among the bins in
//! `[--band-min, --band-max]` (default 15-25 kHz: above the robot's mechanical noise,
//! below its 30 kHz line; the paper's 18-19 kHz sweet spot inside), the bin with the
//! highest `snr_db = 10 log10(sweep PSD / noise PSD)` (ties to the lower frequency).
//!
//! Besides the choice the report says why: the sweep and noise levels there, how far
//! it stands above the band's median (`margin_db`), the contiguous band around it
//! within 3 dB of it (`usable_band_hz`), the best other local maxima at least
//! `--separation` apart (`runner_ups`), and the paper's 19 kHz for comparison.
//!
//! # Output
//!
//! Without `--json`, a short summary on stdout. With `--json`, exactly one JSON object
//! on stdout:
//!
//! | key | meaning |
//! | --- | --- |
//! | `sweep_file`, `noise_file` | the input paths as given |
//! | `sample_rate` | Hz (both files) |
//! | `sweep_duration_s`, `noise_duration_s` | s |
//! | `segment`, `resolution_hz` | Welch segment (samples) and bin width (Hz) |
//! | `band_hz` | `[min, max]` searched, Hz |
//! | `bins_searched` | bins compared |
//! | `carrier_hz` | the chosen carrier (a bin centre), Hz |
//! | `snr_db` | `10 log10(sweep_psd / noise_psd)` there |
//! | `sweep_psd`, `noise_psd` | FS²/Hz there |
//! | `sweep_psd_db`, `noise_psd_db` | the same in dB (re 1 FS²/Hz) |
//! | `response_rel_db` | the sweep PSD there relative to its maximum in the band (the transfer function's shape), dB, `<= 0` |
//! | `band_median_snr_db` | median `snr_db` over the band |
//! | `margin_db` | `snr_db − band_median_snr_db` |
//! | `usable_band_hz` | `[lo, hi]`: contiguous bins around the choice within 3 dB of it |
//! | `runner_ups` | `[{frequency_hz, snr_db, below_best_db}]`, best first |
//! | `paper_carrier` | `{frequency_hz, snr_db, below_best_db}` at the bin nearest 19 kHz, or `null` outside the band |
//! | `plot` | the PNG written, or `null` |

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_dsp::spectra::{select_carrier, welch, Spectrum, WelchConfig, DEFAULT_CARRIER_BAND};
use plotters::prelude::*;
use serde::Serialize;

use super::analyze::ReportFlags;
use super::wav_common::{
    check_flag, check_png_path, draw_err, file_label, in_parallel, min_max, padded, print_report,
    read_recording, write_png, Png,
};
use crate::util;

/// Shortest and longest `--segment`.
const SEGMENT_RANGE: (usize, usize) = (64, 1 << 20);
/// Most `--runner-ups`.
const MAX_RUNNER_UPS: usize = 50;
/// Width of the usable band below the best SNR, dB.
const USABLE_DB: f64 = 3.0;

/// The method and JSON keys, for `--help`.
const AFTER_HELP: &str = "\
Method: the Welch PSD (Hann, --segment samples, 50 % overlap) of the sweep is the response (a
linear sweep at equal intensity has a flat spectrum, so this is the link's |H(f)|^2 times a
constant), that of the noise recording the noise; lsw-dsp's select_carrier picks the bin in
[--band-min, --band-max] with the highest snr_db = 10 log10(sweep PSD / noise PSD), ties to
the lower frequency.

--json prints one object with the keys: sweep_file, noise_file, sample_rate, sweep_duration_s,
noise_duration_s, segment, resolution_hz, band_hz [min, max], bins_searched, carrier_hz,
snr_db, sweep_psd, noise_psd (FS^2/Hz at the choice), sweep_psd_db, noise_psd_db,
response_rel_db (sweep PSD re its maximum in the band), band_median_snr_db, margin_db
(snr_db - band_median_snr_db), usable_band_hz [lo, hi] (contiguous bins within 3 dB of the
choice), runner_ups [{frequency_hz, snr_db, below_best_db}] (the best other local maxima, at
least --separation apart), paper_carrier {frequency_hz, snr_db, below_best_db} (the bin
nearest 19 kHz, null outside the band), plot (the PNG path or null), watchdog (with
--healthy: {files, duration_s, stats {chunks, carrier_rms_min, carrier_rms_max, raw_std_min,
dc_mean, dc_dev_max, clipped_max, peak}, config (the WatchdogConfig), written_to}, else null).

Watchdog calibration (--healthy): 5 ms chunks of the healthy recordings through the model's
front end at the chosen carrier; the carrier band runs from a quarter of the lowest chunk RMS
of |z| to four times the highest, disconnect at a thousandth of the lowest raw deviation, the
DC band three times the largest healthy deviation (at least 0.01 full scale).

Errors (exit 1, one line): a missing, unreadable or non-WAV file, different sample rates, a
band above half the sample rate, a recording shorter than --segment, empty or all-silent, a
noise PSD of 0 in the band, an option out of range.";

/// Options of `aurasense calibrate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// The sweep recording: mono WAV of the link's response to a linear sweep at equal
    /// intensity (the paper's 0-48 kHz; e.g. `aurasense simulate --scenario sweep`).
    #[arg(long, value_name = "SWEEP.wav")]
    pub sweep: PathBuf,

    /// The noise recording: mono WAV with the exciter silent and the arm moving as in
    /// operation (e.g. `--scenario arm-noise`); the sweep's sample rate.
    #[arg(long, value_name = "NOISE.wav")]
    pub noise: PathBuf,

    /// Lowest candidate carrier, Hz (default 15000: above the robot's mechanical
    /// noise). 0..=1e7, below --band-max.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, default_value_t = DEFAULT_CARRIER_BAND.0)]
    pub band_min: f64,

    /// Highest candidate carrier, Hz (default 25000: clear of the 30 kHz electrical
    /// line). 0..=1e7, above --band-min and at most half the sample rate.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true, default_value_t = DEFAULT_CARRIER_BAND.1)]
    pub band_max: f64,

    /// Welch segment length, samples (default 4096, lsw-dsp's: 23.4 Hz bins at
    /// 96 kHz). 64..=1048576 and at most the shorter recording.
    #[arg(long, value_name = "N", default_value_t = lsw_dsp::spectra::DEFAULT_SEGMENT_LEN, value_parser = util::parse_size)]
    pub segment: usize,

    /// How many runner-ups to report (the best other local maxima of the SNR).
    /// 0..=50, default 5.
    #[arg(long, value_name = "K", default_value_t = 5, value_parser = util::parse_size)]
    pub runner_ups: usize,

    /// Least distance between the choice and the runner-ups, and between runner-ups,
    /// Hz (default 500). 0..=1e6.
    #[arg(
        long,
        value_name = "HZ",
        allow_negative_numbers = true,
        default_value_t = 500.0
    )]
    pub separation: f64,

    /// Also write a PNG: both PSDs, and the SNR across the band with the choice.
    #[arg(long, value_name = "OUT.png")]
    pub plot: Option<PathBuf>,

    /// A healthy recording (repeatable): mono WAV at the sweep's rate, carrier on at
    /// the chosen frequency, arm moving as in operation, nothing near. Calibrates the
    /// pipeline's signal-health watchdog (carrier band, disconnect, DC, clipping) from
    /// it; the report gains a `watchdog` object.
    #[arg(long, value_name = "HEALTHY.wav")]
    pub healthy: Vec<PathBuf>,

    /// Write the calibrated watchdog (lsw-runtime's WatchdogConfig, JSON) here, e.g.
    /// as MODEL_DIR/watchdog.json. Needs --healthy.
    #[arg(long, value_name = "OUT.json")]
    pub watchdog_out: Option<PathBuf>,

    /// The report's form and the progress bar.
    #[command(flatten)]
    pub report: ReportFlags,

    /// Threads (default, or 0: all cores; at most 256): the two PSDs run in parallel
    /// when more than one.
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
}

/// A candidate frequency.
#[derive(Debug, Clone, Serialize)]
struct Candidate {
    frequency_hz: f64,
    snr_db: f64,
    below_best_db: f64,
}

/// The JSON report of `aurasense calibrate --json` (see the module docs).
#[derive(Debug, Serialize)]
struct Report {
    sweep_file: String,
    noise_file: String,
    sample_rate: u32,
    sweep_duration_s: f64,
    noise_duration_s: f64,
    segment: usize,
    resolution_hz: f64,
    band_hz: [f64; 2],
    bins_searched: usize,
    carrier_hz: f64,
    snr_db: f64,
    sweep_psd: f64,
    noise_psd: f64,
    sweep_psd_db: f64,
    noise_psd_db: f64,
    response_rel_db: f64,
    band_median_snr_db: f64,
    margin_db: f64,
    usable_band_hz: [f64; 2],
    runner_ups: Vec<Candidate>,
    paper_carrier: Option<Candidate>,
    plot: Option<String>,
    watchdog: Option<WatchdogReport>,
}

/// The `watchdog` object: what the healthy recordings looked like in 5 ms chunks, and
/// the thresholds they give.
#[derive(Debug, Serialize)]
struct WatchdogReport {
    files: Vec<String>,
    duration_s: f64,
    stats: lsw_runtime::HealthStats,
    config: lsw_runtime::WatchdogConfig,
    written_to: Option<String>,
}

fn db(v: f64) -> f64 {
    10.0 * v.max(1e-300).log10()
}

/// Runs `aurasense calibrate`.
pub fn run(args: Args) -> Result<()> {
    let threads = util::threads(args.threads)?;
    check_flag("--band-min", args.band_min, 0.0, 1.0e7)?;
    check_flag("--band-max", args.band_max, 0.0, 1.0e7)?;
    if args.band_max <= args.band_min {
        bail!(
            "--band-max {}: must exceed --band-min {}",
            args.band_max,
            args.band_min
        );
    }
    let (smin, smax) = SEGMENT_RANGE;
    util::check_count("--segment", args.segment, smin, smax, " samples")?;
    util::check_count("--runner-ups", args.runner_ups, 0, MAX_RUNNER_UPS, "")?;
    check_flag("--separation", args.separation, 0.0, 1.0e6)?;
    if args.watchdog_out.is_some() && args.healthy.is_empty() {
        bail!("--watchdog-out needs at least one --healthy recording");
    }
    if let Some(p) = &args.watchdog_out {
        let mut inputs: Vec<(&str, &std::path::Path)> =
            vec![("--sweep", &args.sweep), ("--noise", &args.noise)];
        inputs.extend(args.healthy.iter().map(|h| ("--healthy", h.as_path())));
        util::check_not_input("--watchdog-out", p, &inputs)?;
        util::check_out_parent("--watchdog-out", p)?;
    }
    if let Some(p) = &args.plot {
        check_png_path("--plot", p)?;
        util::check_not_input(
            "--plot",
            p,
            &[("--sweep", &args.sweep), ("--noise", &args.noise)],
        )?;
        util::check_out_parent("--plot", p)?;
    }

    let (sweep, fs) = read_recording(&args.sweep)?;
    let (noise, fs_noise) = read_recording(&args.noise)?;
    let (sweep_shown, noise_shown) = (
        args.sweep.display().to_string(),
        args.noise.display().to_string(),
    );
    if fs != fs_noise {
        bail!("sample rates differ: {sweep_shown} is {fs} Hz, {noise_shown} is {fs_noise} Hz");
    }
    let fs_f = f64::from(fs);
    if args.band_max > fs_f / 2.0 {
        bail!(
            "--band-max {} Hz is above half the recordings' sample rate {fs} Hz",
            args.band_max
        );
    }
    for (name, len) in [(&sweep_shown, sweep.len()), (&noise_shown, noise.len())] {
        if len < args.segment {
            bail!(
                "{name}: too short: {len} samples, --segment needs at least {}",
                args.segment
            );
        }
    }

    let cfg = WelchConfig {
        sample_rate: fs_f,
        segment_len: args.segment,
        overlap: args.segment / 2,
    };
    let pb = util::progress(2, "calibrate", args.report.no_progress);
    let psd = |x: &[f32], what: &str| {
        let r = welch(x, &cfg).with_context(|| format!("{what}: Welch PSD"));
        pb.inc(1);
        r
    };
    let (s_psd, n_psd) = in_parallel(
        threads > 1,
        "PSD",
        || psd(&sweep, &sweep_shown),
        || psd(&noise, &noise_shown),
    );
    pb.finish_and_clear();
    let (s_psd, n_psd) = (s_psd?, n_psd?);

    let band = (args.band_min, args.band_max);
    let in_band: Vec<usize> = (0..s_psd.len())
        .filter(|&k| (band.0..=band.1).contains(&s_psd.frequencies_hz[k]))
        .collect();
    if in_band.is_empty() {
        bail!(
            "no PSD bin in {}-{} Hz ({:.1} Hz bins): widen the band or raise --segment",
            band.0,
            band.1,
            cfg.resolution_hz()
        );
    }
    if in_band.iter().all(|&k| s_psd.values[k] <= 0.0) {
        bail!(
            "{sweep_shown}: the sweep has no power in {}-{} Hz",
            band.0,
            band.1
        );
    }
    if let Some(&k) = in_band.iter().find(|&&k| n_psd.values[k] <= 0.0) {
        bail!(
            "{noise_shown}: the noise PSD is 0 at {:.1} Hz (digital silence?); the SNR is undefined there",
            n_psd.frequencies_hz[k]
        );
    }
    let choice = select_carrier(&s_psd, &n_psd, band).context("carrier selection")?;

    // Why: the SNR across the band.
    let snr: Vec<(usize, f64)> = in_band
        .iter()
        .map(|&k| (k, db(s_psd.values[k]) - db(n_psd.values[k])))
        .collect();
    let best = choice.response_to_noise_db;
    let band_median = util::median(&snr.iter().map(|p| p.1).collect::<Vec<_>>()).unwrap_or(best);
    let pos = snr.iter().position(|p| p.0 == choice.bin).unwrap_or(0);
    let (mut a, mut b) = (pos, pos);
    while a > 0 && snr[a - 1].1 >= best - USABLE_DB {
        a -= 1;
    }
    while b + 1 < snr.len() && snr[b + 1].1 >= best - USABLE_DB {
        b += 1;
    }
    let f = &s_psd.frequencies_hz;
    let cand = |k: usize, v: f64| Candidate {
        frequency_hz: f[k],
        snr_db: v,
        below_best_db: best - v,
    };
    let runner_ups = runner_ups(&snr, f, choice.bin, args.runner_ups, args.separation)
        .into_iter()
        .map(|(k, v)| cand(k, v))
        .collect::<Vec<_>>();
    let paper = s_psd
        .nearest_bin(lsw_core::PAPER_CARRIER_HZ)
        .and_then(|k| snr.iter().find(|p| p.0 == k))
        .map(|&(k, v)| cand(k, v));
    let band_max_response = in_band
        .iter()
        .map(|&k| s_psd.values[k])
        .fold(0.0_f64, f64::max);

    if let Some(path) = &args.plot {
        let title = format!(
            "carrier {:.0} Hz: SNR {:.1} dB ({} / {})",
            choice.frequency_hz,
            best,
            file_label(&args.sweep),
            file_label(&args.noise)
        );
        let view = PlotData {
            sweep: &s_psd,
            noise: &n_psd,
            snr: &snr,
            band,
            chosen: (choice.frequency_hz, best),
            runner_ups: &runner_ups,
        };
        write_png(path, &title, |p| draw_calibration(p, &view))?;
    }

    let watchdog = if args.healthy.is_empty() {
        None
    } else {
        Some(calibrate_watchdog(&args, fs, choice.frequency_hz)?)
    };

    let report = Report {
        watchdog,
        sweep_file: sweep_shown,
        noise_file: noise_shown,
        sample_rate: fs,
        sweep_duration_s: sweep.len() as f64 / fs_f,
        noise_duration_s: noise.len() as f64 / fs_f,
        segment: args.segment,
        resolution_hz: cfg.resolution_hz(),
        band_hz: [band.0, band.1],
        bins_searched: choice.bins_searched,
        carrier_hz: choice.frequency_hz,
        snr_db: best,
        sweep_psd: choice.response,
        noise_psd: choice.noise,
        sweep_psd_db: db(choice.response),
        noise_psd_db: db(choice.noise),
        response_rel_db: db(choice.response) - db(band_max_response),
        band_median_snr_db: band_median,
        margin_db: best - band_median,
        usable_band_hz: [f[snr[a].0], f[snr[b].0]],
        runner_ups,
        paper_carrier: paper,
        plot: args.plot.as_ref().map(|p| p.display().to_string()),
    };
    print_report(args.report.json, &report, summary)
}

/// The watchdog from the `--healthy` recordings at `carrier_hz`.
fn calibrate_watchdog(args: &Args, fs: u32, carrier_hz: f64) -> Result<WatchdogReport> {
    let fe = lsw_runtime::FrontEndConfig::for_signal(f64::from(fs), carrier_hz);
    let mut cal = lsw_runtime::WatchdogCalibrator::new(&fe, 0.005)?;
    let mut samples = 0usize;
    for h in &args.healthy {
        let (x, rate) = read_recording(h)?;
        if rate != fs {
            bail!("{}: {rate} Hz, but the sweep is {fs} Hz", h.display());
        }
        cal.add(&x)
            .with_context(|| format!("{}: watchdog calibration", h.display()))?;
        samples += x.len();
    }
    let (stats, config) = cal.finish().context("watchdog calibration")?;
    if let Some(p) = &args.watchdog_out {
        let text = serde_json::to_string_pretty(&config).context("watchdog JSON")?;
        util::write_string_atomic(p, &text)?;
    }
    Ok(WatchdogReport {
        files: args
            .healthy
            .iter()
            .map(|h| h.display().to_string())
            .collect(),
        duration_s: samples as f64 / f64::from(fs),
        stats,
        config,
        written_to: args.watchdog_out.as_ref().map(|p| p.display().to_string()),
    })
}

/// Local maxima of the SNR (`(bin, dB)` over the band, in frequency order), best
/// first, each at least `separation` Hz from the chosen bin and from each other.
fn runner_ups(
    snr: &[(usize, f64)],
    f: &[f64],
    chosen: usize,
    n: usize,
    separation: f64,
) -> Vec<(usize, f64)> {
    let mut peaks: Vec<(usize, f64)> = (0..snr.len())
        .filter(|&i| {
            let v = snr[i].1;
            (i == 0 || snr[i - 1].1 <= v) && (i + 1 == snr.len() || snr[i + 1].1 < v)
        })
        .map(|i| snr[i])
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut picked: Vec<(usize, f64)> = Vec::with_capacity(n);
    for p in peaks {
        if picked.len() >= n {
            break;
        }
        let far = |k: usize| (f[p.0] - f[k]).abs() >= separation;
        if far(chosen) && picked.iter().all(|q| far(q.0)) {
            picked.push(p);
        }
    }
    picked
}

/// The human-readable summary.
fn summary(r: &Report) -> String {
    let mut s = format!(
        "carrier {:.1} Hz: SNR {:.1} dB (sweep {:.1} dB, noise {:.1} dB re 1 FS²/Hz; {:.1} dB re the sweep's best response in the band)\n",
        r.carrier_hz, r.snr_db, r.sweep_psd_db, r.noise_psd_db, r.response_rel_db
    );
    s += &format!(
        "why: best of {} bins ({:.1} Hz each) in {}-{} Hz, {:.1} dB above the band's median SNR {:.1} dB; within {USABLE_DB} dB over {:.0}-{:.0} Hz\n",
        r.bins_searched,
        r.resolution_hz,
        r.band_hz[0],
        r.band_hz[1],
        r.margin_db,
        r.band_median_snr_db,
        r.usable_band_hz[0],
        r.usable_band_hz[1]
    );
    if !r.runner_ups.is_empty() {
        let list: Vec<String> = r
            .runner_ups
            .iter()
            .map(|c| format!("{:.0} Hz ({:.1} dB)", c.frequency_hz, c.snr_db))
            .collect();
        s += &format!("runner-ups: {}\n", list.join(", "));
    }
    if let Some(w) = &r.watchdog {
        let c = &w.config;
        s += &format!(
            "watchdog from {:.1} s of healthy audio: carrier |z| {:.2e}..{:.2e} (band {:.2e}..{:.2e}), \
             disconnect below {:.2e}, DC {:+.2e} +/- {:.2e}, clipping at {} samples of 5 ms{}\n",
            w.duration_s,
            w.stats.carrier_rms_min,
            w.stats.carrier_rms_max,
            c.carrier_min_rms,
            c.carrier_max_rms,
            c.disconnect_rms,
            c.dc_center,
            c.dc_max,
            c.clip_samples,
            w.written_to
                .as_ref()
                .map(|p| format!("; written to {p}"))
                .unwrap_or_default()
        );
    }
    if let Some(p) = &r.paper_carrier {
        s += &format!(
            "paper's 19 kHz: {:.1} Hz bin, SNR {:.1} dB ({:.1} dB below the choice)\n",
            p.frequency_hz, p.snr_db, p.below_best_db
        );
    }
    s += &format!(
        "from {} ({:.2} s) and {} ({:.2} s) at {} Hz\n",
        r.sweep_file, r.sweep_duration_s, r.noise_file, r.noise_duration_s, r.sample_rate
    );
    if let Some(p) = &r.plot {
        s += &format!("plot: {p}\n");
    }
    s
}

/// The data of the calibration plot.
struct PlotData<'a> {
    sweep: &'a Spectrum,
    noise: &'a Spectrum,
    snr: &'a [(usize, f64)],
    band: (f64, f64),
    chosen: (f64, f64),
    runner_ups: &'a [Candidate],
}

fn draw_calibration(root: &Png<'_>, d: &PlotData<'_>) -> Result<()> {
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
    let khz = |f: f64| f / 1000.0;
    let f_end = khz(d.sweep.frequencies_hz.last().copied().unwrap_or(1.0)).max(1e-3);

    // Top: both PSDs over the whole spectrum.
    let sdb: Vec<f64> = d.sweep.values.iter().map(|v| db(*v)).collect();
    let ndb: Vec<f64> = d.noise.values.iter().map(|v| db(*v)).collect();
    let hi = sdb
        .iter()
        .chain(&ndb)
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = if hi.is_finite() { hi + 5.0 } else { 0.0 };
    let lo = (hi - 160.0).max(
        sdb.iter()
            .chain(&ndb)
            .copied()
            .fold(f64::INFINITY, f64::min)
            - 5.0,
    );
    let mut chart = ChartBuilder::on(&top)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..f_end, lo..hi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .x_desc("frequency (kHz)")
        .y_desc("PSD (dB re 1 FS²/Hz)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(draw_err)?;
    chart
        .draw_series([Rectangle::new(
            [(khz(d.band.0), lo), (khz(d.band.1), hi)],
            RGBColor(230, 240, 255).filled(),
        )])
        .map_err(draw_err)?;
    let f = &d.sweep.frequencies_hz;
    chart
        .draw_series(LineSeries::new(
            f.iter().map(|x| khz(*x)).zip(ndb.iter().map(|v| v.max(lo))),
            RGBColor(200, 110, 0).stroke_width(1),
        ))
        .map_err(draw_err)?
        .label("noise")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(200, 110, 0)));
    chart
        .draw_series(LineSeries::new(
            f.iter().map(|x| khz(*x)).zip(sdb.iter().map(|v| v.max(lo))),
            RGBColor(30, 60, 170).stroke_width(1),
        ))
        .map_err(draw_err)?
        .label("sweep")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(30, 60, 170)));
    chart
        .draw_series([PathElement::new(
            [(khz(d.chosen.0), lo), (khz(d.chosen.0), hi)],
            RED.stroke_width(2),
        )])
        .map_err(draw_err)?
        .label("chosen carrier")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;

    // Bottom: the SNR across the band.
    let pts: Vec<(f64, f64)> = d.snr.iter().map(|(k, v)| (khz(f[*k]), *v)).collect();
    let (slo, shi) = min_max(pts.iter().map(|p| &p.1));
    let (slo, shi) = padded(slo, shi);
    let mut chart = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(khz(d.band.0)..khz(d.band.1), slo..shi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .x_desc("candidate carrier (kHz)")
        .y_desc("sweep / noise (dB)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(draw_err)?;
    chart
        .draw_series(LineSeries::new(pts, RGBColor(30, 60, 170).stroke_width(1)))
        .map_err(draw_err)?;
    chart
        .draw_series(d.runner_ups.iter().map(|c| {
            Circle::new(
                (khz(c.frequency_hz), c.snr_db),
                4,
                RGBColor(0, 150, 0).filled(),
            )
        }))
        .map_err(draw_err)?;
    chart
        .draw_series([Circle::new((khz(d.chosen.0), d.chosen.1), 6, RED.filled())])
        .map_err(draw_err)?;
    Ok(())
}
