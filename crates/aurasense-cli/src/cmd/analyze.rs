//! `aurasense analyze`: carrier level, SNR, CUSUM alarms and an optional plot of one
//! recording.
//!
//! ```text
//! aurasense analyze REC.wav [--carrier HZ] [--bandwidth HZ] [--skip S] [--plot OUT.png]
//!     [--json] [--no-progress] [--threads N]
//! ```
//!
//! # What is measured
//!
//! The first `--skip` seconds (default 0.05 s, the filters' start-up) are left out of
//! every measure. The recording goes through lsw-dsp's Butterworth band-pass around the
//! carrier (`--bandwidth`, default 2000 Hz, order 4: 18-20 kHz for 19 kHz), then the
//! analytic signal (`--analytic stream`, the FIR Hilbert transformer, by default;
//! `block` is the paper's per-block FFT of `--block` samples) gives the envelope.
//!
//! - **Carrier level**: `carrier_rms` is the RMS of the band-passed signal over the
//!   analysed part, in full-scale units; `carrier_amplitude = √2 · carrier_rms` (the
//!   amplitude of a sine of that RMS) and `carrier_dbfs = 20 log10(carrier_amplitude)`
//!   (a full-scale sine is 0 dBFS, AES17).
//! - **SNR**: from the Welch PSD of the analysed part (Hann, segment `N` = the largest
//!   power of two up to 16384 samples that fits, 50 % overlap; 5.86 Hz bins at
//!   96 kHz). Band `B = [fc − bw/2, fc + bw/2]`; the carrier region is
//!   `|f − fc| <= --snr-guard` (default 200 Hz, which holds the carrier, its window
//!   leakage and the slow modulation of motion and proximity). The noise density `N0`
//!   (`noise_psd`, FS²/Hz) is the median PSD over the bins of `B` outside the carrier
//!   region; the noise power is `N0 · bw` (`noise_rms = sqrt(N0 · bw)`: what the
//!   envelope detector sees besides the carrier); the carrier power is the PSD summed
//!   over the carrier region times the bin width, less `N0` times the region's width
//!   (`carrier_power`, FS²; about `carrier_rms²`). `snr_db = 10 log10(carrier_power /
//!   (N0 · bw))`; `null` when either power is not positive (a digitally pure tone, or no
//!   carrier above the noise).
//! - **CUSUM**: the envelope is averaged per `--block` samples (default 300, the
//!   paper's L: 320 Hz at 96 kHz), divided by its median over the `--baseline` seconds
//!   after `--skip` (the relative envelope, 1 = the baseline level), and watched by
//!   lsw-dsp's two-sided CUSUM (detecta's algorithm) with `--cusum-threshold` (default
//!   1e-3) and `--cusum-drift` (default 1e-5 per block): the setting the simulator's
//!   detection distances are calibrated with (docs/simulator.md; detecta's own defaults,
//!   threshold 1 and drift 0, are for raw units and never fire on a relative envelope).
//!   Alarm times are the input times the alarming block describes (block centre, the
//!   analytic latency and the band-pass group delay removed), in seconds from the start
//!   of the file.
//! - **Plot** (`--plot OUT.png`): the relative envelope with the alarms (red lines)
//!   above, and below the envelope's scalogram (decimated to about 2 kHz, mean removed,
//!   complex Morlet `cmor1.5-1.0` in lsw-dsp's `Amplitude` normalisation, 1-500 Hz on 96
//!   log-spaced rows, colour in dB below the maximum over 40 dB), as in
//!   `examples/scalogram.rs`.
//!
//! # Output
//!
//! Without `--json`, a short summary on stdout. With `--json`, exactly one JSON object
//! on stdout with these keys (units in the names or below):
//!
//! | key | meaning |
//! | --- | --- |
//! | `file` | the input path as given |
//! | `sample_rate` | Hz, from the WAV header |
//! | `samples` | samples in the file |
//! | `duration_s` | `samples / sample_rate` |
//! | `skip_s` | seconds left out at the start |
//! | `analysed_s` | seconds analysed (`duration_s − skip_s`) |
//! | `peak` | largest `|sample|` of the file, full scale |
//! | `signal_rms` | RMS of the analysed part before the band-pass, full scale |
//! | `carrier_hz` | the carrier (band-pass centre) |
//! | `bandwidth_hz` | the band-pass bandwidth, the SNR band `B` |
//! | `carrier_rms` | RMS of the band-passed signal, full scale |
//! | `carrier_amplitude` | `√2 · carrier_rms` |
//! | `carrier_dbfs` | `20 log10(carrier_amplitude)` |
//! | `snr_db` | see above, or `null` |
//! | `carrier_power` | FS², from the PSD |
//! | `noise_psd` | `N0`, FS²/Hz |
//! | `noise_rms` | `sqrt(N0 · bandwidth_hz)`, full scale |
//! | `snr_guard_hz` | carrier region half-width |
//! | `psd_segment` | Welch segment length, samples |
//! | `psd_resolution_hz` | bin width |
//! | `analytic` | `stream` or `block` |
//! | `block` | envelope block, samples |
//! | `envelope_rate_hz` | `sample_rate / block` |
//! | `envelope_mean`, `envelope_min`, `envelope_max` | of the block envelope, full scale |
//! | `baseline` | the envelope median the CUSUM divides by, full scale |
//! | `cusum_threshold`, `cusum_drift` | on the relative envelope |
//! | `cusum_alarms_s` | alarm times, s from the start of the file |
//! | `cusum_directions` | per alarm, `increase` or `decrease` |
//! | `plot` | the PNG written, or `null` |
//!
//! A missing, unreadable or non-WAV file, a multi-channel file, a sample rate too low
//! for the band, a zero-length, too short or all-silent recording, and out-of-range
//! options are one-line errors (exit 1).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use lsw_dsp::bandpass::{Bandpass, BandpassConfig, DEFAULT_ORDER};
use lsw_dsp::cusum::{ChangeDirection, CusumConfig, StreamingCusum};
use lsw_dsp::envelope::{AnalyticMode, EnvelopeConfig, EnvelopeExtractor};
use lsw_dsp::scalogram::{Normalisation, Scalogram, ScalogramConfig};
use lsw_dsp::spectra::{welch, Spectrum, WelchConfig};
use plotters::prelude::*;
use serde::Serialize;

use super::wav_common::{
    check_flag, check_png_path, draw_err, file_label, in_parallel, min_max, padded, print_report,
    read_recording, write_png, Png,
};
use crate::util;

/// Samples per processing chunk (and progress step).
const CHUNK: usize = 1 << 16;
/// Longest `--block`, samples (1 s at 96 kHz).
const MAX_BLOCK: usize = 96_000;
/// Fewest samples analysed after `--skip`.
pub const MIN_ANALYSED_SAMPLES: usize = 4096;
/// Longest Welch segment of the SNR measure.
const MAX_PSD_SEGMENT: usize = 16_384;
/// Fewest noise bins the SNR needs.
const MIN_NOISE_BINS: usize = 4;
/// Envelope rate of the scalogram, about, Hz.
const SCALOGRAM_RATE_HZ: f64 = 2000.0;
/// Most scalogram columns (longer envelopes are averaged down first).
const MAX_SCALOGRAM_COLS: usize = 1 << 17;
/// Scalogram rows, frequency range and colour range.
const SCALOGRAM_ROWS: usize = 96;
const SCALOGRAM_F_MIN: f64 = 1.0;
const SCALOGRAM_F_MAX: f64 = 500.0;
const SCALOGRAM_RANGE_DB: f64 = 40.0;

/// How the analytic signal is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Analytic {
    /// Streaming FIR Hilbert transformer (no block edges; latency 32 samples).
    Stream,
    /// The paper's FFT Hilbert per block of `--block` samples (its block edges leave
    /// ripples of about 1e-3 of the carrier, the size of the CUSUM threshold).
    Block,
}

/// The measures and JSON keys, for `--help`.
const AFTER_HELP: &str = "\
Measures (the first --skip seconds are left out of each):
  carrier_rms        RMS of the recording band-passed around --carrier (Butterworth, order 4,
                     --bandwidth wide); carrier_amplitude = sqrt(2) * carrier_rms;
                     carrier_dbfs = 20 log10(carrier_amplitude) (a full-scale sine is 0 dBFS).
  snr_db             From the Welch PSD (Hann, segment the largest power of two up to 16384
                     samples that fits, 50 % overlap). In the band fc +- bandwidth/2, the noise
                     density N0 (noise_psd, FS^2/Hz) is the median PSD of the bins further than
                     --snr-guard from fc; the carrier power (carrier_power, FS^2) is the PSD summed
                     over the bins within --snr-guard times the bin width, less N0 times that
                     width. snr_db = 10 log10(carrier_power / (N0 * bandwidth)), null when either
                     power is not positive. noise_rms = sqrt(N0 * bandwidth).
  cusum_alarms_s     The envelope (analytic signal of the band-passed recording) averaged per
                     --block samples, divided by its median over --baseline s (baseline), run
                     through the two-sided CUSUM (detecta's algorithm) with --cusum-threshold and
                     --cusum-drift; the input time each alarming block describes (latency and
                     band-pass group delay removed), s from the start of the file.

--json prints one object with the keys: file, sample_rate, samples, duration_s, skip_s,
analysed_s, peak, signal_rms, carrier_hz, bandwidth_hz, carrier_rms, carrier_amplitude,
carrier_dbfs, snr_db, carrier_power, noise_psd, noise_rms, snr_guard_hz, psd_segment,
psd_resolution_hz, analytic, block, envelope_rate_hz, envelope_mean, envelope_min,
envelope_max, baseline, cusum_threshold, cusum_drift, cusum_alarms_s, cusum_directions
(increase / decrease per alarm), plot (the PNG path or null).

Errors (exit 1, one line): a missing, unreadable or non-WAV file, a multi-channel file, a sample
rate too low for the band, an empty, too short or all-silent recording, an option out of range.";

/// Options of `aurasense analyze`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// The recording: a mono WAV file (8/16/24/32-bit integer or 32-bit float, any
    /// sample rate above twice the band's upper edge).
    #[arg(value_name = "REC.wav")]
    pub input: PathBuf,

    /// Carrier frequency, Hz (the paper's 19000 on the arm; 20000 on the aluminium
    /// pipe). (0, 1e7]; with the band it must lie strictly inside (0, fs/2).
    #[arg(
        long,
        value_name = "HZ",
        allow_negative_numbers = true,
        default_value_t = 19_000.0
    )]
    pub carrier: f64,

    /// Band-pass bandwidth around the carrier, Hz (lsw-dsp's default 2000; also the SNR
    /// band). 10..=20000.
    #[arg(
        long,
        value_name = "HZ",
        allow_negative_numbers = true,
        default_value_t = 2_000.0
    )]
    pub bandwidth: f64,

    /// Seconds left out at the start of every measure (the filters' start-up), s.
    /// 0..=3600.
    #[arg(
        long,
        value_name = "S",
        allow_negative_numbers = true,
        default_value_t = 0.05
    )]
    pub skip: f64,

    /// CUSUM baseline: the envelope is divided by its median over this many seconds
    /// after --skip, s. 0.001..=3600.
    #[arg(
        long,
        value_name = "S",
        allow_negative_numbers = true,
        default_value_t = 0.2
    )]
    pub baseline: f64,

    /// CUSUM threshold on the relative envelope (1e-3: a 0.1 % change; the simulator's
    /// calibrated detection setting). 0..=1000.
    #[arg(
        long,
        value_name = "T",
        allow_negative_numbers = true,
        default_value_t = 1.0e-3
    )]
    pub cusum_threshold: f64,

    /// CUSUM drift on the relative envelope, per envelope block (1e-5). 0..=1000.
    #[arg(
        long,
        value_name = "D",
        allow_negative_numbers = true,
        default_value_t = 1.0e-5
    )]
    pub cusum_drift: f64,

    /// Envelope block, samples: the envelope is averaged per block before the CUSUM
    /// (and it is the FFT length with --analytic block); the paper's L = 300 (3.125 ms
    /// at 96 kHz). 1..=96000.
    #[arg(long, value_name = "L", default_value_t = 300, value_parser = util::parse_size)]
    pub block: usize,

    /// Analytic signal: stream (FIR Hilbert, no block edges) or block (the paper's FFT
    /// Hilbert per --block samples).
    #[arg(long, value_enum, default_value_t = Analytic::Stream)]
    pub analytic: Analytic,

    /// Half-width of the carrier region of the SNR measure, Hz: (0, bandwidth/2).
    /// Default 200.
    #[arg(
        long,
        value_name = "HZ",
        allow_negative_numbers = true,
        default_value_t = 200.0
    )]
    pub snr_guard: f64,

    /// Also write a PNG: the relative envelope with the CUSUM alarms, and its scalogram.
    #[arg(long, value_name = "OUT.png")]
    pub plot: Option<PathBuf>,

    /// The report's form and the progress bar.
    #[command(flatten)]
    pub report: ReportFlags,

    /// Threads (default, or 0: all cores; at most 256): the PSD runs beside the
    /// envelope when more than one.
    #[arg(long, value_name = "N", value_parser = util::parse_size)]
    pub threads: Option<usize>,
}

/// How `analyze` and `calibrate` report: one JSON object or a summary, and whether
/// a progress bar shows.
#[derive(Debug, clap::Args)]
pub struct ReportFlags {
    /// Print exactly one JSON object on stdout (keys listed under --help) instead of the
    /// summary.
    #[arg(long)]
    pub json: bool,

    /// No progress bar (it is also hidden when stderr is not a terminal).
    #[arg(long)]
    pub no_progress: bool,
}

/// The JSON report of `aurasense analyze --json` (see the module docs).
#[derive(Debug, Serialize)]
struct Report {
    file: String,
    sample_rate: u32,
    samples: usize,
    duration_s: f64,
    skip_s: f64,
    analysed_s: f64,
    peak: f64,
    signal_rms: f64,
    carrier_hz: f64,
    bandwidth_hz: f64,
    carrier_rms: f64,
    carrier_amplitude: f64,
    carrier_dbfs: f64,
    snr_db: Option<f64>,
    carrier_power: f64,
    noise_psd: f64,
    noise_rms: f64,
    snr_guard_hz: f64,
    psd_segment: usize,
    psd_resolution_hz: f64,
    analytic: Analytic,
    block: usize,
    envelope_rate_hz: f64,
    envelope_mean: f64,
    envelope_min: f64,
    envelope_max: f64,
    baseline: f64,
    cusum_threshold: f64,
    cusum_drift: f64,
    cusum_alarms_s: Vec<f64>,
    cusum_directions: Vec<ChangeDirection>,
    plot: Option<String>,
}

/// Runs `aurasense analyze`.
pub fn run(args: Args) -> Result<()> {
    let threads = util::threads(args.threads)?;
    if !(args.carrier.is_finite() && args.carrier > 0.0 && args.carrier <= 1.0e7) {
        bail!(
            "--carrier {}: must be above 0 and at most 10000000 Hz",
            args.carrier
        );
    }
    check_flag("--bandwidth", args.bandwidth, 10.0, 20_000.0)?;
    check_flag("--skip", args.skip, 0.0, 3600.0)?;
    check_flag("--baseline", args.baseline, 0.001, 3600.0)?;
    check_flag("--cusum-threshold", args.cusum_threshold, 0.0, 1000.0)?;
    check_flag("--cusum-drift", args.cusum_drift, 0.0, 1000.0)?;
    util::check_count("--block", args.block, 1, MAX_BLOCK, " samples")?;
    if !(args.snr_guard.is_finite()
        && args.snr_guard > 0.0
        && args.snr_guard < args.bandwidth / 2.0)
    {
        bail!(
            "--snr-guard {}: must be positive and below half the bandwidth ({} Hz)",
            args.snr_guard,
            args.bandwidth / 2.0
        );
    }
    if let Some(p) = &args.plot {
        check_png_path("--plot", p)?;
        util::check_not_input("--plot", p, &[("the recording", &args.input)])?;
        util::check_out_parent("--plot", p)?;
    }

    let (x, fs) = read_recording(&args.input)?;
    let shown = args.input.display().to_string();
    let fs_f = f64::from(fs);
    let nyq = fs_f / 2.0;
    let (lo, hi) = (
        args.carrier - args.bandwidth / 2.0,
        args.carrier + args.bandwidth / 2.0,
    );
    if !(args.carrier < nyq && lo > 0.0 && hi < nyq) {
        bail!(
            "{shown}: sample rate {fs} Hz is too low for the band {lo}-{hi} Hz around --carrier {} Hz (needs a sample rate above {} Hz)",
            args.carrier,
            2.0 * hi
        );
    }
    let skip_n = (args.skip * fs_f).round() as usize;
    if x.len() < skip_n + MIN_ANALYSED_SAMPLES {
        bail!(
            "{shown}: too short: {} samples, at least {} needed ({MIN_ANALYSED_SAMPLES} after --skip {} s)",
            x.len(),
            skip_n + MIN_ANALYSED_SAMPLES,
            args.skip
        );
    }
    let analysed = &x[skip_n..];

    let psd_job = || psd_for_snr(analysed, fs_f);
    let env_job = || envelope_pass(&x, fs, &args, skip_n);
    let (psd, env) = in_parallel(threads > 1, "PSD", psd_job, env_job);
    let (psd, env) = (psd?, env?);
    let snr = measure_snr(&psd, args.carrier, args.bandwidth, args.snr_guard)
        .with_context(|| format!("{shown}: SNR"))?;

    let peak = x.iter().fold(0.0_f64, |m, v| m.max(f64::from(v.abs())));
    let signal_rms = rms(analysed);
    let carrier_rms = (env.bp_sum_sq / analysed.len() as f64).sqrt();
    let carrier_amplitude = std::f64::consts::SQRT_2 * carrier_rms;

    // The block envelope after --skip, its baseline, and the CUSUM.
    let first = first_at_or_after(&env.time_s, args.skip);
    let times = &env.time_s[first..];
    let values = &env.value[first..];
    if values.len() < 2 {
        bail!("{shown}: too short for the envelope: fewer than 2 blocks after --skip");
    }
    let base: Vec<f64> = values
        .iter()
        .zip(times)
        .filter(|(_, t)| **t <= args.skip + args.baseline)
        .map(|(v, _)| *v)
        .collect();
    let baseline = util::median(&base).unwrap_or(values[0]);
    if !(baseline.is_finite() && baseline > 0.0) {
        bail!(
            "{shown}: no carrier at {} Hz: the envelope's baseline is {baseline}",
            args.carrier
        );
    }
    let relative: Vec<f64> = values.iter().map(|v| v / baseline).collect();
    let mut cusum = StreamingCusum::new(&CusumConfig {
        threshold: args.cusum_threshold,
        drift: args.cusum_drift,
        ending: false,
    })
    .context("CUSUM configuration")?;
    let mut alarms_s = Vec::new();
    let mut directions = Vec::new();
    for (i, v) in relative.iter().enumerate() {
        if let Some(a) = cusum.push(*v).context("CUSUM")? {
            alarms_s.push(times[i]);
            directions.push(a.direction);
        }
    }
    let (e_min, e_max) = min_max(values);
    let e_mean = values.iter().sum::<f64>() / values.len() as f64;

    if let Some(path) = &args.plot {
        let title = format!(
            "{}: carrier {} Hz, {:.2} dBFS, SNR {}, {} CUSUM alarms",
            file_label(&args.input),
            args.carrier,
            20.0 * carrier_amplitude.log10(),
            snr_text(snr.snr_db),
            alarms_s.len()
        );
        let dec_first = first_at_or_after(&env.dec_time_s, args.skip);
        let view = PlotData {
            times,
            relative: &relative,
            alarms_s: &alarms_s,
            dec: &env.dec[dec_first..],
            dec_t0: env.dec_time_s.get(dec_first).copied().unwrap_or(args.skip),
            dec_rate: env.dec_rate,
            t_end: x.len() as f64 / fs_f,
        };
        write_png(path, &title, |p| draw_analysis(p, &view))?;
    }

    let report = Report {
        file: shown,
        sample_rate: fs,
        samples: x.len(),
        duration_s: x.len() as f64 / fs_f,
        skip_s: skip_n as f64 / fs_f,
        analysed_s: analysed.len() as f64 / fs_f,
        peak,
        signal_rms,
        carrier_hz: args.carrier,
        bandwidth_hz: args.bandwidth,
        carrier_rms,
        carrier_amplitude,
        carrier_dbfs: 20.0 * carrier_amplitude.log10(),
        snr_db: snr.snr_db,
        carrier_power: snr.carrier_power,
        noise_psd: snr.noise_psd,
        noise_rms: (snr.noise_psd * args.bandwidth).sqrt(),
        snr_guard_hz: args.snr_guard,
        psd_segment: psd.segment,
        psd_resolution_hz: psd.resolution_hz,
        analytic: args.analytic,
        block: args.block,
        envelope_rate_hz: fs_f / args.block as f64,
        envelope_mean: e_mean,
        envelope_min: e_min,
        envelope_max: e_max,
        baseline,
        cusum_threshold: args.cusum_threshold,
        cusum_drift: args.cusum_drift,
        cusum_alarms_s: alarms_s,
        cusum_directions: directions,
        plot: args.plot.as_ref().map(|p| p.display().to_string()),
    };
    print_report(args.report.json, &report, summary)
}

/// The index of the first of the increasing `times` at or after `t0` (`times.len()`
/// when none).
fn first_at_or_after(times: &[f64], t0: f64) -> usize {
    times.iter().position(|t| *t >= t0).unwrap_or(times.len())
}

/// The SNR as the summary and the plot title show it.
fn snr_text(snr_db: Option<f64>) -> String {
    snr_db.map_or_else(|| "n/a".to_string(), |v| format!("{v:.1} dB"))
}

/// The human-readable summary.
fn summary(r: &Report) -> String {
    let mut s = format!(
        "{}: {} Hz, {:.3} s ({} samples), peak {:.4}, RMS {:.4}\n",
        r.file, r.sample_rate, r.duration_s, r.samples, r.peak, r.signal_rms
    );
    s += &format!(
        "carrier {} Hz (band {}-{} Hz): RMS {:.5}, amplitude {:.5} ({:.2} dBFS)\n",
        r.carrier_hz,
        r.carrier_hz - r.bandwidth_hz / 2.0,
        r.carrier_hz + r.bandwidth_hz / 2.0,
        r.carrier_rms,
        r.carrier_amplitude,
        r.carrier_dbfs
    );
    s += &format!(
        "SNR {} (carrier power within ±{} Hz vs the band's median noise density {:.3e} FS²/Hz; noise RMS {:.3e})\n",
        snr_text(r.snr_db),
        r.snr_guard_hz,
        r.noise_psd,
        r.noise_rms
    );
    s += &format!(
        "envelope ({:.0} Hz blocks): mean {:.5}, range {:.5}..{:.5}, baseline {:.5}\n",
        r.envelope_rate_hz, r.envelope_mean, r.envelope_min, r.envelope_max, r.baseline
    );
    let shown: Vec<String> = r
        .cusum_alarms_s
        .iter()
        .take(10)
        .map(|t| format!("{t:.3}"))
        .collect();
    let more = if r.cusum_alarms_s.len() > 10 {
        format!(", ... ({} more)", r.cusum_alarms_s.len() - 10)
    } else {
        String::new()
    };
    s += &format!(
        "CUSUM (threshold {}, drift {} on the relative envelope): {} alarm(s){}{}{}\n",
        r.cusum_threshold,
        r.cusum_drift,
        r.cusum_alarms_s.len(),
        if shown.is_empty() { "" } else { " at " },
        shown.join(", "),
        if shown.is_empty() {
            String::new()
        } else {
            format!(" s{more}")
        }
    );
    if let Some(p) = &r.plot {
        s += &format!("plot: {p}\n");
    }
    s
}

/// RMS of `x` (sums in `f64`).
fn rms(x: &[f32]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

/// The Welch PSD used for the SNR and its parameters.
struct Psd {
    spectrum: Spectrum,
    segment: usize,
    resolution_hz: f64,
}

fn psd_for_snr(x: &[f32], fs: f64) -> Result<Psd> {
    let mut segment = MAX_PSD_SEGMENT;
    while segment > x.len() {
        segment /= 2;
    }
    let cfg = WelchConfig {
        sample_rate: fs,
        segment_len: segment,
        overlap: segment / 2,
    };
    let spectrum = welch(x, &cfg).context("Welch PSD")?;
    Ok(Psd {
        spectrum,
        segment,
        resolution_hz: cfg.resolution_hz(),
    })
}

/// The SNR measure (see the module docs).
struct Snr {
    snr_db: Option<f64>,
    carrier_power: f64,
    noise_psd: f64,
}

fn measure_snr(psd: &Psd, fc: f64, bw: f64, guard: f64) -> Result<Snr> {
    let df = psd.resolution_hz;
    let (lo, hi) = (fc - bw / 2.0, fc + bw / 2.0);
    let mut carrier = Vec::new();
    let mut noise = Vec::new();
    for (f, v) in psd.spectrum.frequencies_hz.iter().zip(&psd.spectrum.values) {
        if *f < lo || *f > hi {
            continue;
        }
        if (f - fc).abs() <= guard {
            carrier.push(*v);
        } else {
            noise.push(*v);
        }
    }
    if noise.len() < MIN_NOISE_BINS || carrier.is_empty() {
        bail!(
            "the PSD's {df:.1} Hz bins leave {} noise bins in the band outside ±{guard} Hz (at least {MIN_NOISE_BINS} needed): widen --bandwidth, narrow --snr-guard or give a longer recording",
            noise.len()
        );
    }
    let n0 = util::median(&noise).unwrap_or(0.0);
    let carrier_power = carrier.iter().sum::<f64>() * df - n0 * carrier.len() as f64 * df;
    let noise_power = n0 * bw;
    let snr_db = (carrier_power > 0.0 && noise_power > 0.0)
        .then(|| 10.0 * (carrier_power / noise_power).log10())
        .filter(|v| v.is_finite());
    Ok(Snr {
        snr_db,
        carrier_power,
        noise_psd: n0,
    })
}

/// What the streaming pass over the recording collects.
struct EnvelopePass {
    /// Sum of squares of the band-passed signal after the skip.
    bp_sum_sq: f64,
    /// Block means of the envelope.
    value: Vec<f64>,
    /// Input time each block describes, s.
    time_s: Vec<f64>,
    /// The envelope decimated to about 2 kHz (only with `--plot`).
    dec: Vec<f32>,
    /// Input time of each decimated sample, s.
    dec_time_s: Vec<f64>,
    /// Rate of `dec`, Hz.
    dec_rate: f64,
}

/// Band-pass → squares (carrier RMS) → analytic signal → envelope block means (and the
/// 2 kHz envelope for the scalogram), in chunks.
fn envelope_pass(x: &[f32], fs: u32, args: &Args, skip_n: usize) -> Result<EnvelopePass> {
    let fs_f = f64::from(fs);
    let mut bp = Bandpass::new(&BandpassConfig {
        sample_rate: fs_f,
        center_hz: args.carrier,
        bandwidth_hz: args.bandwidth,
        order: DEFAULT_ORDER,
    })
    .context("band-pass design")?;
    let mode = match args.analytic {
        Analytic::Stream => AnalyticMode::Stream,
        Analytic::Block => AnalyticMode::Block { len: args.block },
    };
    let mut ex = EnvelopeExtractor::new(&EnvelopeConfig {
        sample_rate: fs_f,
        carrier_hz: args.carrier,
        bandwidth_hz: args.bandwidth,
        order: DEFAULT_ORDER,
        mode,
        bandpass: false,
    })
    .context("envelope extractor")?;
    let delay = ex.latency_samples() as f64 + bp.carrier_group_delay_samples();
    let block = args.block;
    let want_dec = args.plot.is_some();
    let dec_factor = ((fs_f / SCALOGRAM_RATE_HZ).round() as usize).max(1);

    let n_chunks = x.len().div_ceil(CHUNK) as u64;
    let pb = util::progress(n_chunks, "analyze", args.report.no_progress);
    let mut bpbuf = vec![0.0_f32; CHUNK];
    let mut env = vec![0.0_f32; CHUNK];
    let mut phase = vec![0.0_f32; CHUNK];
    let mut out = EnvelopePass {
        bp_sum_sq: 0.0,
        value: Vec::with_capacity(x.len() / block + 1),
        time_s: Vec::with_capacity(x.len() / block + 1),
        dec: Vec::new(),
        dec_time_s: Vec::new(),
        dec_rate: fs_f / dec_factor as f64,
    };
    let (mut bsum, mut bcount) = (0.0_f64, 0usize);
    let (mut dsum, mut dcount) = (0.0_f64, 0usize);
    let mut n = 0usize; // samples processed so far
    for chunk in x.chunks(CHUNK) {
        let len = chunk.len();
        bp.process(chunk, &mut bpbuf[..len]).context("band-pass")?;
        for (i, v) in bpbuf[..len].iter().enumerate() {
            if n + i >= skip_n {
                out.bp_sum_sq += f64::from(*v).powi(2);
            }
        }
        ex.process(&bpbuf[..len], &mut env[..len], &mut phase[..len])
            .context("envelope")?;
        for e in &env[..len] {
            let e = f64::from(*e);
            bsum += e;
            bcount += 1;
            if bcount == block {
                let b = out.value.len();
                out.value.push(bsum / block as f64);
                out.time_s
                    .push(((b * block) as f64 + block as f64 / 2.0 - delay) / fs_f);
                bsum = 0.0;
                bcount = 0;
            }
            if want_dec {
                dsum += e;
                dcount += 1;
                if dcount == dec_factor {
                    let j = out.dec.len();
                    out.dec.push((dsum / dec_factor as f64) as f32);
                    out.dec_time_s
                        .push(((j * dec_factor) as f64 + dec_factor as f64 / 2.0 - delay) / fs_f);
                    dsum = 0.0;
                    dcount = 0;
                }
            }
        }
        n += len;
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(out)
}

/// The data of the analysis plot.
struct PlotData<'a> {
    times: &'a [f64],
    relative: &'a [f64],
    alarms_s: &'a [f64],
    dec: &'a [f32],
    dec_t0: f64,
    dec_rate: f64,
    t_end: f64,
}

/// A perceptual dark-blue → green → yellow map (viridis control points), `t` in [0, 1].
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn draw_analysis(root: &Png<'_>, d: &PlotData<'_>) -> Result<()> {
    let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 * 2 / 5);
    let t0 = d.times.first().copied().unwrap_or(0.0).min(d.dec_t0);
    let t1 = d.t_end.max(t0 + 1e-3);

    // Top: the relative envelope with the CUSUM alarms.
    let (lo, hi) = min_max(d.relative);
    let (lo, hi) = padded(lo, hi);
    let mut chart = ChartBuilder::on(&top)
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .y_desc("relative envelope")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(draw_err)?;
    for t in d.alarms_s {
        chart
            .draw_series([PathElement::new(
                [(*t, lo), (*t, hi)],
                RED.mix(0.6).stroke_width(1),
            )])
            .map_err(draw_err)?;
    }
    chart
        .draw_series(LineSeries::new(
            envelope_points(d.times, d.relative, 2000),
            RGBColor(40, 40, 140).stroke_width(1),
        ))
        .map_err(draw_err)?;

    // Bottom: the scalogram of the envelope.
    let Some(s) = envelope_scalogram(d.dec, d.dec_rate)? else {
        return Ok(());
    };
    let freqs = s.matrix.frequencies_hz().to_vec();
    let edges = row_edges(&freqs);
    let (f_lo, f_hi) = (edges[0], edges[edges.len() - 1]);
    let mut chart = ChartBuilder::on(&bottom)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, (f_lo..f_hi).log_scale())
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("time (s)")
        .y_desc("envelope frequency (Hz)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(draw_err)?;
    let (rows, cols) = s.matrix.shape();
    let width = cols.clamp(1, 1000);
    let peak = s.matrix.as_slice().iter().fold(0.0_f32, |m, v| m.max(*v));
    if peak <= 0.0 {
        return Ok(());
    }
    let dt = s.factor as f64 / d.dec_rate;
    let mut cells = Vec::with_capacity(width * rows);
    for px in 0..width {
        let c0 = px * cols / width;
        let c1 = ((px + 1) * cols / width).max(c0 + 1).min(cols);
        let (x0, x1) = (d.dec_t0 + c0 as f64 * dt, d.dec_t0 + c1 as f64 * dt);
        for r in 0..rows {
            let v = s.matrix.row(r)[c0..c1]
                .iter()
                .fold(0.0_f32, |m, v| m.max(*v));
            let db = 20.0 * (f64::from(v) / f64::from(peak)).max(1e-12).log10();
            let c = viridis(1.0 + db / SCALOGRAM_RANGE_DB);
            cells.push(Rectangle::new(
                [(x0, edges[r]), (x1, edges[r + 1])],
                c.filled(),
            ));
        }
    }
    chart.draw_series(cells).map_err(draw_err)?;
    Ok(())
}

/// Min/max decimation of `(t, v)` to about `2 · buckets` points.
fn envelope_points(t: &[f64], v: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let per = v.len().div_ceil(buckets.max(1)).max(1);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for (tc, vc) in t.chunks(per).zip(v.chunks(per)) {
        let (lo, hi) = min_max(vc);
        out.push((tc[0], lo));
        out.push((tc[0], hi));
    }
    out
}

/// Edges between log-spaced rows (geometric midpoints; the outer edges mirror them).
fn row_edges(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    if n == 1 {
        return vec![f[0] / 1.05, f[0] * 1.05];
    }
    let mut e = Vec::with_capacity(n + 1);
    e.push(f[0] / (f[1] / f[0]).sqrt());
    for w in f.windows(2) {
        e.push((w[0] * w[1]).sqrt());
    }
    e.push(f[n - 1] * (f[n - 1] / f[n - 2]).sqrt());
    e
}

/// A scalogram and the extra averaging applied before it.
struct EnvScalogram {
    matrix: lsw_dsp::scalogram::ScalogramMatrix,
    factor: usize,
}

/// The envelope's scalogram (mean removed; averaged down to at most
/// [`MAX_SCALOGRAM_COLS`] columns); `None` when too short.
fn envelope_scalogram(dec: &[f32], rate: f64) -> Result<Option<EnvScalogram>> {
    let factor = dec.len().div_ceil(MAX_SCALOGRAM_COLS).max(1);
    let mut x: Vec<f32> = dec
        .chunks_exact(factor)
        .map(|c| (c.iter().map(|v| f64::from(*v)).sum::<f64>() / factor as f64) as f32)
        .collect();
    if x.len() < 2 {
        return Ok(None);
    }
    let mean = x.iter().map(|v| f64::from(*v)).sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v -= mean as f32);
    let fs = rate / factor as f64;
    let f_max = SCALOGRAM_F_MAX.min(fs / 2.0);
    let cfg = ScalogramConfig {
        sample_rate: fs,
        f_min: SCALOGRAM_F_MIN.min(f_max),
        f_max,
        n_freqs: SCALOGRAM_ROWS,
        normalisation: Normalisation::Amplitude,
        ..ScalogramConfig::default()
    };
    let mut cwt = Scalogram::new(&cfg, x.len()).context("scalogram configuration")?;
    let mut m = cwt.make_output();
    cwt.process(&x, &mut m).context("scalogram")?;
    Ok(Some(EnvScalogram { matrix: m, factor }))
}
