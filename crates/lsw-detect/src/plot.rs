//! Headless plots (feature `plots`, on by default): the ROC curve, and a score trace
//! with its Stop / Clear events over the envelope. PNG or SVG, chosen by the file
//! extension.
//!
//! Text in PNGs is rendered with ab_glyph from the bundled DejaVu Sans
//! (`assets/DejaVuSans.ttf`, Bitstream Vera licence, `assets/LICENSE-DejaVu.txt`),
//! registered once as plotters' `"sans-serif"` family; no system fonts or fontconfig
//! are needed. SVGs carry the text as `<text>` elements.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::detector::{Decision, Event, EventKind};
use crate::error::{DetectError, Result};
use crate::roc::Roc;
use crate::threshold::{ThresholdChoice, ThresholdMethod};

/// The bundled font (DejaVu Sans 2.37, unmodified).
pub static FONT_DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font as plotters' `"sans-serif"` (once per process).
///
/// # Errors
/// [`DetectError::Plot`] if the font cannot be parsed (never for the bundled file).
pub fn register_bundled_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(DetectError::Plot {
            path: "assets/DejaVuSans.ttf".into(),
            reason: "the bundled font could not be parsed".into(),
        })
    }
}

/// The image format of a plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageFormat {
    /// PNG (bitmap).
    Png,
    /// SVG (vector).
    Svg,
}

impl ImageFormat {
    /// The format named by a path's extension (`.png` or `.svg`, any case).
    ///
    /// # Errors
    /// [`DetectError::Plot`] for any other extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("png") => Ok(ImageFormat::Png),
            Some("svg") => Ok(ImageFormat::Svg),
            _ => Err(DetectError::Plot {
                path: path.display().to_string(),
                reason: "unknown image format: use a .png or .svg extension".into(),
            }),
        }
    }
}

/// Size of a plot in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlotSize {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Default for PlotSize {
    fn default() -> Self {
        Self {
            width: 900,
            height: 700,
        }
    }
}

fn render(
    path: &Path,
    size: PlotSize,
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> std::result::Result<(), String>,
) -> Result<()> {
    if size.width < 200 || size.height < 150 {
        return Err(DetectError::Plot {
            path: path.display().to_string(),
            reason: format!(
                "plot size {}x{} is too small (at least 200x150)",
                size.width, size.height
            ),
        });
    }
    register_bundled_font()?;
    let err = |reason: String| DetectError::Plot {
        path: path.display().to_string(),
        reason,
    };
    let format = ImageFormat::from_path(path)?;
    // atomically: drawn to a temporary sibling (same extension), synced, renamed over
    // `path`; on failure the temporary file goes and an existing `path` stays
    let tmp = temp_sibling(path);
    let res = (|| {
        match format {
            ImageFormat::Png => {
                let root = BitMapBackend::new(&tmp, (size.width, size.height)).into_drawing_area();
                draw_png(&root).map_err(err)?;
                root.present().map_err(|e| err(e.to_string()))?;
            }
            ImageFormat::Svg => {
                let root = SVGBackend::new(&tmp, (size.width, size.height)).into_drawing_area();
                draw_svg(&root).map_err(err)?;
                root.present().map_err(|e| err(e.to_string()))?;
            }
        }
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|e| err(e.to_string()))
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

/// `DIR/.NAME.tmp-PID.EXT` beside `path`: the same folder (an atomic rename) and the
/// same extension (the backend's format).
fn temp_sibling(path: &Path) -> std::path::PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plot".into());
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let name = format!(".{stem}.tmp-{}{ext}", std::process::id());
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(name),
        _ => std::path::PathBuf::from(name),
    }
}

fn method_label(m: &ThresholdMethod) -> String {
    match m {
        ThresholdMethod::Knee => "knee".into(),
        ThresholdMethod::Youden => "Youden J".into(),
        ThresholdMethod::TnrTarget { target } => format!("TNR >= {target}"),
    }
}

fn radius(i: usize) -> i32 {
    10 - 2 * (i.min(3) as i32)
}

fn mark_color(i: usize) -> RGBColor {
    [RED, MAGENTA, RGBColor(0, 150, 0), CYAN][i % 4]
}

/// A chart with `f64` axes.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The frame of one chart: caption, margin, label areas and axis descriptions.
struct Frame<'a> {
    caption: Option<String>,
    margin: u32,
    x_label_area: u32,
    y_label_area: u32,
    x_desc: Option<&'a str>,
    y_desc: &'a str,
    /// Font size of the axis descriptions.
    desc_size: u32,
}

/// A chart of `x` against `y` on `area`, framed by `frame`, its mesh drawn.
fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    frame: Frame<'_>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> std::result::Result<Chart<'a, DB>, String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let mut builder = ChartBuilder::on(area);
    if let Some(caption) = frame.caption {
        builder.caption(caption, ("sans-serif", 24));
    }
    let mut chart = builder
        .margin(frame.margin)
        .x_label_area_size(frame.x_label_area)
        .y_label_area_size(frame.y_label_area)
        .build_cartesian_2d(x, y)
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(238, 238, 238));
    if let Some(d) = frame.x_desc {
        mesh.x_desc(d);
    }
    mesh.y_desc(frame.y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", frame.desc_size))
        .draw()
        .map_err(e)?;
    Ok(chart)
}

/// A legend mark for a line series: a 20-pixel stroke in `style`.
fn line_legend(style: impl Into<ShapeStyle>) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    let style = style.into();
    move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style)
}

/// Draws a line through `points` in `style`, labelled `label` in the legend with a
/// mark in the same style.
fn draw_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: impl IntoIterator<Item = (f64, f64)>,
    style: impl Into<ShapeStyle>,
    label: impl Into<String>,
) -> std::result::Result<(), String> {
    let style = style.into();
    chart
        .draw_series(LineSeries::new(points, style))
        .map_err(|x| x.to_string())?
        .label(label)
        .legend(line_legend(style));
    Ok(())
}

/// Draws the legend of `chart`'s labelled series at `position`.
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> std::result::Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(|x| x.to_string())
}

fn draw_roc<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    roc: &Roc,
    marks: &[ThresholdChoice],
) -> std::result::Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let frame = Frame {
        caption: Some(format!(
            "ROC: AUC = {:.4} ({} positives, {} negatives)",
            roc.auc(),
            roc.positives(),
            roc.negatives()
        )),
        margin: 16,
        x_label_area: 50,
        y_label_area: 60,
        x_desc: Some("false positive rate"),
        y_desc: "true positive rate",
        desc_size: 18,
    };
    let mut chart = chart(root, frame, 0f64..1f64, 0f64..1.0001f64)?;
    let chance = [(0.0, 0.0), (1.0, 1.0)];
    draw_line(&mut chart, chance, RGBColor(170, 170, 170), "chance")?;
    let curve = roc.fpr().iter().copied().zip(roc.tpr().iter().copied());
    draw_line(&mut chart, curve, BLUE.stroke_width(2), "detector")?;
    for (i, m) in marks.iter().enumerate() {
        let c = mark_color(i);
        chart
            // Earlier marks are drawn larger, so coinciding choices stay visible.
            .draw_series([Circle::new((m.fpr, m.tpr), radius(i), c.filled())])
            .map_err(e)?
            .label(format!(
                "{}: threshold {:.3} (TPR {:.1} %, TNR {:.1} %)",
                method_label(&m.method),
                m.threshold,
                100.0 * m.tpr,
                100.0 * m.tnr
            ))
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight)
}

/// Draws a ROC curve with optional marked operating points (knee, Youden, TNR target)
/// to `path` (`.png` or `.svg`).
///
/// # Errors
/// [`DetectError::Plot`] for an unknown extension, a too-small size, or a failed
/// write.
pub fn plot_roc(roc: &Roc, marks: &[ThresholdChoice], path: &Path, size: PlotSize) -> Result<()> {
    render(
        path,
        size,
        |r| draw_roc(r, roc, marks),
        |r| draw_roc(r, roc, marks),
    )
}

/// The data of a score-trace plot. Times are seconds of stream time.
#[derive(Debug, Clone, Copy)]
pub struct Trace<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Per-window scores; window `k` covers `start_s + [k, k + 1) * window_s`.
    pub scores: &'a [f32],
    /// Stream time in seconds where window 0 starts (0 for a detector fed from the
    /// stream's start; the pipeline's first window starts after its context).
    pub start_s: f64,
    /// Duration of one score window in seconds.
    pub window_s: f64,
    /// The detector's decisions (their means are drawn at their times).
    pub decisions: &'a [Decision],
    /// The detector's events (vertical lines: Stop red, Clear green).
    pub events: &'a [Event],
    /// The detector threshold (a horizontal line).
    pub threshold: f64,
    /// The envelope and its sample rate in hertz, drawn in a panel above, if given.
    pub envelope: Option<(&'a [f32], f64)>,
    /// Impact time in seconds, drawn as a black line, if known.
    pub impact_s: Option<f64>,
}

/// Min/max decimation of a long signal to about `2 * buckets` points.
fn decimate(x: &[f32], rate: f64, buckets: usize) -> Vec<(f64, f64)> {
    let per = x.len().div_ceil(buckets.max(1)).max(1);
    let mut out = Vec::with_capacity(2 * x.len().div_ceil(per));
    for (b, chunk) in x.chunks(per).enumerate() {
        let t = (b * per) as f64 / rate;
        let (lo, hi) = chunk
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        out.push((t, f64::from(lo)));
        out.push((t, f64::from(hi)));
    }
    out
}

fn event_color(kind: EventKind) -> RGBColor {
    match kind {
        EventKind::Stop => RED,
        EventKind::Clear => RGBColor(0, 150, 0),
    }
}

fn draw_events<DB: DrawingBackend, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    trace: &Trace<'_>,
    y0: f64,
    y1: f64,
) -> std::result::Result<(), String>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    for ev in trace.events {
        chart
            .draw_series([PathElement::new(
                [(ev.time_s, y0), (ev.time_s, y1)],
                event_color(ev.kind).stroke_width(2),
            )])
            .map_err(e)?;
    }
    if let Some(t) = trace.impact_s {
        chart
            .draw_series([PathElement::new([(t, y0), (t, y1)], BLACK.stroke_width(2))])
            .map_err(e)?;
    }
    Ok(())
}

fn draw_trace<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    trace: &Trace<'_>,
) -> std::result::Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let root = root.titled(trace.title, ("sans-serif", 24)).map_err(e)?;
    let t_end = (trace.start_s + trace.scores.len() as f64 * trace.window_s)
        .max(trace.envelope.map_or(0.0, |(x, r)| x.len() as f64 / r))
        .max(trace.impact_s.unwrap_or(0.0))
        .max(trace.window_s);
    let (top, bottom) = match trace.envelope {
        Some(_) => {
            let (a, b) = root.split_vertically(root.dim_in_pixel().1 * 2 / 5);
            (Some(a), b)
        }
        None => (None, root.clone()),
    };

    if let (Some(top), Some((env, rate))) = (top, trace.envelope) {
        let pts = decimate(env, rate, 1500);
        let (lo, hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        } else {
            (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0)
        };
        let frame = Frame {
            caption: None,
            margin: 12,
            x_label_area: 30,
            y_label_area: 70,
            x_desc: None,
            y_desc: "envelope",
            desc_size: 16,
        };
        let mut chart = chart(&top, frame, 0f64..t_end, lo..hi)?;
        chart
            .draw_series(LineSeries::new(pts, RGBColor(60, 60, 140).stroke_width(1)))
            .map_err(e)?;
        draw_events(&mut chart, trace, lo, hi)?;
    }

    let frame = Frame {
        caption: None,
        margin: 12,
        x_label_area: 45,
        y_label_area: 70,
        x_desc: Some("time (s)"),
        y_desc: "score",
        desc_size: 16,
    };
    let mut chart = chart(&bottom, frame, 0f64..t_end, 0f64..1.02f64)?;
    let w = trace.window_s;
    let scores = (trace.scores.iter().enumerate())
        .map(|(k, &s)| (trace.start_s + (k as f64 + 0.5) * w, f64::from(s)));
    let score_style = RGBColor(120, 160, 230);
    draw_line(&mut chart, scores, score_style, "window score (0.01 s)")?;
    let means = trace.decisions.iter().map(|d| (d.time_s, d.mean));
    let mean_style = RGBColor(230, 120, 0).stroke_width(3);
    draw_line(&mut chart, means, mean_style, "detector mean")?;
    let threshold = [(0.0, trace.threshold), (t_end, trace.threshold)];
    let label = format!("threshold {:.3}", trace.threshold);
    draw_line(&mut chart, threshold, BLACK.mix(0.6), label)?;
    draw_events(&mut chart, trace, 0.0, 1.02)?;
    // Legend entries for the event lines (series without points).
    let mut entries = vec![
        ("Stop", RED.stroke_width(2)),
        ("Clear", RGBColor(0, 150, 0).stroke_width(2)),
    ];
    if trace.impact_s.is_some() {
        entries.push(("impact", BLACK.stroke_width(2)));
    }
    for (label, style) in entries {
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(e)?
            .label(label)
            .legend(line_legend(style));
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)
}

/// Draws a score trace with the detector's mean, threshold, Stop / Clear events and,
/// if given, the envelope above, to `path` (`.png` or `.svg`).
///
/// # Errors
/// [`DetectError::Plot`] for an unknown extension, a too-small size, or a failed
/// write; [`DetectError::InvalidParameter`] for a non-positive `window_s` or envelope
/// rate.
pub fn plot_trace(trace: &Trace<'_>, path: &Path, size: PlotSize) -> Result<()> {
    if !trace.start_s.is_finite() {
        return Err(DetectError::invalid(
            "start_s",
            trace.start_s,
            "must be finite",
        ));
    }
    if !(trace.window_s.is_finite() && trace.window_s > 0.0) {
        return Err(DetectError::invalid(
            "window_s",
            trace.window_s,
            "must be finite and > 0",
        ));
    }
    if let Some((_, rate)) = trace.envelope {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(DetectError::invalid(
                "envelope rate",
                rate,
                "must be finite and > 0",
            ));
        }
    }
    render(
        path,
        size,
        |r| draw_trace(r, trace),
        |r| draw_trace(r, trace),
    )
}
