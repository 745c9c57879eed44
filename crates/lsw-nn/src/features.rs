//! See [`FeatureSeries`]: its documentation is this module's.
use lsw_dsp::analytic::PhaseUnwrapper;
use lsw_dsp::Complex32;

use crate::config::{CnnConfig, Feature, Normalisation, RawSignal, OWN_DECAY_M};
use crate::error::{check_len, NnError, Result};

/// The carrier-removed phase unwrapper for `cfg` (reference `carrier_hz`).
pub(crate) fn unwrapper(cfg: &CnnConfig) -> Result<PhaseUnwrapper> {
    PhaseUnwrapper::new(cfg.carrier_hz, cfg.sample_rate_hz)
        .map_err(|e| NnError::invalid("carrier_hz", cfg.carrier_hz, e.to_string()))
}

/// `|z|` in f64.
#[inline]
pub(crate) fn magnitude(z: Complex32) -> f64 {
    let (re, im) = (f64::from(z.re), f64::from(z.im));
    (re * re + im * im).sqrt()
}

/// Checks that every part of `z` is finite.
pub(crate) fn check_finite_z(name: &'static str, z: &[Complex32]) -> Result<()> {
    match z
        .iter()
        .position(|c| !(c.re.is_finite() && c.im.is_finite()))
    {
        None => Ok(()),
        Some(index) => {
            let c = z[index];
            let value = if c.re.is_finite() { c.im } else { c.re };
            Err(NnError::NonFinite {
                name,
                index,
                value: f64::from(value),
            })
        }
    }
}

/// Normalise one channel of one window into `out` (length `window`).
///
/// The context is `older ++ newer` (two parts so a ring buffer can pass its halves); the
/// window is its last `out.len()` values.
pub(crate) fn normalise_channel(older: &[f64], newer: &[f64], eps: f64, out: &mut [f32]) {
    let n = (older.len() + newer.len()) as f64;
    let sum: f64 = older.iter().chain(newer).sum();
    let mean = sum / n;
    let var: f64 = older
        .iter()
        .chain(newer)
        .map(|x| (x - mean) * (x - mean))
        .sum::<f64>()
        / n;
    let scale = 1.0 / (var.sqrt() + eps);
    let w = out.len();
    let skip = older.len() + newer.len() - w;
    for (o, x) in out.iter_mut().zip(older.iter().chain(newer).skip(skip)) {
        *o = ((x - mean) * scale) as f32;
    }
}

/// Block-average the context `older ++ newer` into `out.len()` values (blocks of
/// `len / out.len()` samples, oldest first) and z-score them.
pub(crate) fn context_channel(older: &[f64], newer: &[f64], eps: f64, out: &mut [f32]) {
    let w = out.len();
    let block = (older.len() + newer.len()) / w;
    let mut it = older.iter().chain(newer);
    let mut sum = 0.0;
    let mut sumsq = 0.0;
    for _ in 0..w {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        sum += acc / block as f64;
    }
    let n = w as f64;
    let mean = sum / n;
    // Second pass for the variance (two-pass, like `normalise_channel`).
    let mut it = older.iter().chain(newer);
    for _ in 0..w {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        let d = acc / block as f64 - mean;
        sumsq += d * d;
    }
    let var = sumsq / n;
    let scale = 1.0 / (var.sqrt() + eps);
    let mut it = older.iter().chain(newer);
    for o in out.iter_mut() {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        *o = ((acc / block as f64 - mean) * scale) as f32;
    }
}

/// The raw sample of an own-link channel at clearance `d_m` (m); `k` is
/// [`CnnConfig::own_wavenumber`]. 0 for the sound's channels.
#[inline]
pub(crate) fn own_raw(raw: RawSignal, k: f64, d_m: f64) -> f64 {
    let r = OWN_DECAY_M / (OWN_DECAY_M + d_m);
    let w = r * r;
    match raw {
        RawSignal::OwnProximity => w,
        RawSignal::OwnCos => w * (2.0 * k * d_m).cos(),
        RawSignal::OwnSin => w * (2.0 * k * d_m).sin(),
        _ => 0.0,
    }
}

/// Checks an own-link clearance series: as long as the sound, finite, `>= 0`.
pub(crate) fn check_own(own: &[f64], len: usize) -> Result<()> {
    check_len("own-link clearance", len, own.len())?;
    match own.iter().position(|d| !(d.is_finite() && *d >= 0.0)) {
        None => Ok(()),
        Some(index) => Err(NnError::NonFinite {
            name: "own-link clearance (finite, >= 0 m)",
            index,
            value: own[index],
        }),
    }
}

/// The error of a network that needs the own-link clearance and was not given it.
pub(crate) fn needs_own_error() -> NnError {
    NnError::InvalidData {
        reason: "the network's inputs include own-link channels (own_proximity, \
                 own_fringe_cos, own_fringe_sin): it needs the arm's own-link clearance \
                 beside the sound"
            .into(),
    }
}

/// Block-average the context `older ++ newer` into `out.len()` values, unscaled (the
/// own-link channels: their level is the information).
fn block_means(older: &[f64], newer: &[f64], out: &mut [f32]) {
    let w = out.len();
    let block = ((older.len() + newer.len()) / w.max(1)).max(1);
    let mut it = older.iter().chain(newer);
    for o in out.iter_mut() {
        let mut acc = 0.0;
        for _ in 0..block {
            acc += it.next().copied().unwrap_or(0.0);
        }
        *o = (acc / block as f64) as f32;
    }
}

/// The own link's fringe pair over a window's context (each `older ++ newer`, as
/// the channel's own context): the raw [`Feature::OwnFringeCos`] and
/// [`Feature::OwnFringeSin`] values, the regressors of [`CnnConfig::own_cancel`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct OwnFringe<'a> {
    pub cos: (&'a [f64], &'a [f64]),
    pub sin: (&'a [f64], &'a [f64]),
}

/// The positions of [`Feature::OwnFringeCos`] and [`Feature::OwnFringeSin`] among
/// the features when [`CnnConfig::own_cancel`] needs them as regressors.
pub(crate) fn own_fringe_index(cfg: &CnnConfig) -> Option<(usize, usize)> {
    if !cfg.own_cancel {
        return None;
    }
    let at = |f: Feature| cfg.features.iter().position(|&g| g == f);
    Some((at(Feature::OwnFringeCos)?, at(Feature::OwnFringeSin)?))
}

/// Normalise one channel (`feature`) of the window whose context is `older ++ newer`
/// into `out` (`window` values), as `cfg.normalisation` says; `own` is the own
/// link's fringe pair over the same context when `cfg.own_cancel` asks for it.
pub(crate) fn normalise(
    cfg: &CnnConfig,
    feature: Feature,
    older: &[f64],
    newer: &[f64],
    own: Option<OwnFringe<'_>>,
    out: &mut [f32],
) {
    if feature.is_own() {
        block_means(older, newer, out);
        return;
    }
    if feature.is_analytic_part() {
        // the parts of z: always z-scored (their context std is the carrier's RMS)
        normalise_channel(older, newer, cfg.norm_eps, out);
        return;
    }
    match (cfg.normalisation, feature.is_context()) {
        (Normalisation::ZScore, false) => normalise_channel(older, newer, cfg.norm_eps, out),
        (Normalisation::ZScore, true) => context_channel(older, newer, cfg.norm_eps, out),
        (Normalisation::CarrierRelative, ctx) => match own.filter(|_| cfg.own_cancel) {
            Some(own) => {
                carrier_relative_own(cfg, feature.is_envelope(), ctx, older, newer, own, out)
            }
            None => carrier_relative(cfg, feature.is_envelope(), ctx, older, newer, out),
        },
    }
}

/// Least squares of the context `x` on `[1, u, u^2]` (to degree `order`) and the own
/// link's fringe pair `(c, s)`, with `u_i = 2 i / (n - 1) - 1`: the coefficients of
/// `[1, u, u^2, c, s]` (unused terms 0) and the context's mean. A tiny ridge keeps the
/// normal equations solvable when a regressor is constant or zero over the context
/// (an arm at rest, an own link far away); the residual is unaffected then.
#[allow(clippy::needless_range_loop)] // a 5 x 5 matrix reads best by index
fn fit_trend_own(x: (&[f64], &[f64]), own: OwnFringe<'_>, order: usize) -> ([f64; 5], f64) {
    let n = x.0.len() + x.1.len();
    let du = if n > 1 { 2.0 / (n - 1) as f64 } else { 0.0 };
    // the polynomial terms in use, then c and s (no allocation: this runs per window)
    let p = order.min(2) + 1;
    let mut terms = [0, 1, 2, 3, 4];
    terms[p] = 3;
    terms[p + 1] = 4;
    let k = p + 2;
    let active = &terms[..k];
    let mut a = [[0.0f64; 6]; 5];
    let mut sum = 0.0;
    let xs = x.0.iter().chain(x.1);
    let cs = own.cos.0.iter().chain(own.cos.1);
    let ss = own.sin.0.iter().chain(own.sin.1);
    for (i, ((&xv, &c), &sv)) in xs.zip(cs).zip(ss).enumerate() {
        let u = if n > 1 { i as f64 * du - 1.0 } else { 0.0 };
        let phi = [1.0, u, u * u, c, sv];
        for (r, &ir) in active.iter().enumerate() {
            for (q, &iq) in active.iter().enumerate().skip(r) {
                a[r][q] += phi[ir] * phi[iq];
            }
            a[r][5] += phi[ir] * xv;
        }
        sum += xv;
    }
    let mean = if n > 0 { sum / n as f64 } else { 0.0 };
    let trace: f64 = (0..k).map(|r| a[r][r]).sum();
    let ridge = 1e-12 * trace.max(1e-300);
    for r in 0..k {
        for q in 0..r {
            a[r][q] = a[q][r];
        }
        a[r][r] += ridge;
    }
    let sol = solve_normal(&mut a, k);
    let mut coef = [0.0f64; 5];
    for (r, &ir) in active.iter().enumerate() {
        coef[ir] = sol[r];
    }
    (coef, mean)
}

/// [`carrier_relative`] with the own link's standing wave fitted and removed too
/// (see [`CnnConfig::own_cancel`]).
fn carrier_relative_own(
    cfg: &CnnConfig,
    envelope: bool,
    context: bool,
    older: &[f64],
    newer: &[f64],
    own: OwnFringe<'_>,
    out: &mut [f32],
) {
    let n = older.len() + newer.len();
    let (c, mean) = fit_trend_own((older, newer), own, cfg.detrend_order);
    let level = if envelope { mean.abs() } else { 1.0 };
    let scale = 1.0 / (cfg.relative_unit * level + cfg.norm_eps);
    let du = if n > 1 { 2.0 / (n - 1) as f64 } else { 0.0 };
    let cs = own.cos.0.iter().chain(own.cos.1);
    let ss = own.sin.0.iter().chain(own.sin.1);
    let mut resid =
        older
            .iter()
            .chain(newer)
            .zip(cs.zip(ss))
            .enumerate()
            .map(|(i, (&x, (&co, &si)))| {
                let u = if n > 1 { i as f64 * du - 1.0 } else { 0.0 };
                x - (c[0] + u * (c[1] + u * c[2]) + c[3] * co + c[4] * si)
            });
    let w = out.len();
    if context {
        let block = n / w.max(1);
        for o in out.iter_mut() {
            let mut acc = 0.0;
            for _ in 0..block {
                acc += resid.next().unwrap_or(0.0);
            }
            *o = (acc / block.max(1) as f64 * scale) as f32;
        }
    } else {
        let mut r = resid.skip(n - w);
        for o in out.iter_mut() {
            *o = (r.next().unwrap_or(0.0) * scale) as f32;
        }
    }
}

/// Solves the `k x k` system in `a[..k][..k]` (right-hand side `a[r][5]`, `k <= 5`) by
/// Gaussian elimination with partial pivoting; an unknown whose pivot vanishes is 0.
#[allow(clippy::needless_range_loop)] // a 5 x 5 matrix reads best by index
fn solve_normal(a: &mut [[f64; 6]; 5], k: usize) -> [f64; 5] {
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, piv);
        let d = a[col][col];
        if d.abs() < 1e-300 {
            continue;
        }
        let pivot_row = a[col];
        for (r, row) in a.iter_mut().enumerate().take(k) {
            if r != col {
                let f = row[col] / d;
                for q in col..k {
                    row[q] -= f * pivot_row[q];
                }
                row[5] -= f * pivot_row[5];
            }
        }
    }
    let mut x = [0.0f64; 5];
    for r in 0..k {
        let d = a[r][r];
        x[r] = if d.abs() < 1e-300 { 0.0 } else { a[r][5] / d };
    }
    x
}

/// Least-squares polynomial trend of degree `order` (<= 2) of `x` over
/// `u_i = 2 i / (n - 1) - 1`; returns `[c_0, c_1, c_2]` (unused terms 0) and the mean.
fn fit_trend(older: &[f64], newer: &[f64], order: usize) -> ([f64; 3], f64) {
    let n = older.len() + newer.len();
    let du = if n > 1 { 2.0 / (n - 1) as f64 } else { 0.0 };
    let u_of = |i: usize| if n > 1 { i as f64 * du - 1.0 } else { 0.0 };
    // Moments S_k = sum u^k (k = 0..4) and T_k = sum u^k x (k = 0..2).
    let mut s = [0.0f64; 5];
    let mut t = [0.0f64; 3];
    for (i, &x) in older.iter().chain(newer).enumerate() {
        let u = u_of(i);
        let u2 = u * u;
        s[0] += 1.0;
        s[1] += u;
        s[2] += u2;
        s[3] += u2 * u;
        s[4] += u2 * u2;
        t[0] += x;
        t[1] += u * x;
        t[2] += u2 * x;
    }
    let mean = if n > 0 { t[0] / n as f64 } else { 0.0 };
    let k = order.min(2) + 1;
    // Normal equations A c = t with A[r][c] = S_{r + c} (at most 3 x 3).
    let mut a = [[0.0f64; 6]; 5];
    for r in 0..k {
        a[r][..k].copy_from_slice(&s[r..r + k]);
        a[r][5] = t[r];
    }
    let sol = solve_normal(&mut a, k);
    let coef = [sol[0], sol[1], sol[2]];
    (coef, mean)
}

/// `CarrierRelative` normalisation of one channel (see the module docs).
fn carrier_relative(
    cfg: &CnnConfig,
    envelope: bool,
    context: bool,
    older: &[f64],
    newer: &[f64],
    out: &mut [f32],
) {
    let n = older.len() + newer.len();
    let (c, mean) = fit_trend(older, newer, cfg.detrend_order);
    let level = if envelope { mean.abs() } else { 1.0 };
    let scale = 1.0 / (cfg.relative_unit * level + cfg.norm_eps);
    let du = if n > 1 { 2.0 / (n - 1) as f64 } else { 0.0 };
    let resid = |i: usize, x: f64| {
        let u = if n > 1 { i as f64 * du - 1.0 } else { 0.0 };
        x - (c[0] + u * (c[1] + u * c[2]))
    };
    let w = out.len();
    if context {
        let block = n / w.max(1);
        let mut it = older.iter().chain(newer).enumerate();
        for o in out.iter_mut() {
            let mut acc = 0.0;
            for _ in 0..block {
                if let Some((i, &x)) = it.next() {
                    acc += resid(i, x);
                }
            }
            *o = (acc / block.max(1) as f64 * scale) as f32;
        }
    } else {
        let skip = n - w;
        for (o, (i, &x)) in out
            .iter_mut()
            .zip(older.iter().chain(newer).enumerate().skip(skip))
        {
            *o = (resid(i, x) * scale) as f32;
        }
    }
}

/// Network input features from the analytic signal, and their normalisation.
///
/// The input is the analytic signal `z[n] = a[n] e^{j phi[n]}` itself, carrier included,
/// as lsw-dsp's front end (`lsw_dsp::frontend::FrontEnd`) produces it: the only phase
/// convention of the workspace. The raw channels are formed in the order the config lists
/// them (default: envelope, then phase deviation):
///
/// * `Feature::Envelope`: `a[n] = |z[n]|`.
/// * `Feature::PhaseDeviation`: the carrier-removed, unwrapped phase
///   `psi[n] = unwrap(arg z[n] - 2 pi f_c n / f_s)`, computed by lsw-dsp's
///   [`PhaseUnwrapper`] (the workspace's single unwrapper), in f64 so long streams lose
///   no precision. Only its differences matter: every normalisation removes the
///   context's mean or trend.
///
/// [`PhaseUnwrapper`]: lsw_dsp::analytic::PhaseUnwrapper
///
/// **Normalisation.** A window is the `W` samples ending at sample `e - 1` (exclusive end
/// `e`). Its context is the trailing `C` samples `[e - C, e)` (C = 28 800 = 0.3 s): causal,
/// the window is the last `W` samples of its context, so the batch and streaming paths
/// see exactly the same numbers. Each channel of the window is z-scored with the context's
/// mean and population standard deviation (two-pass, f64):
/// `x'[n] = (x[n] - mean) / (std + norm_eps)`.
/// A window needs `e >= C`: the first window of a recording ends at sample `C - 1`.
///
/// **Carrier-relative normalisation** (`Normalisation::CarrierRelative`, not in the
/// paper). With `u_i = 2 i / (C - 1) - 1` (`i = 0..C` over the context, so `u` runs from
/// -1 to 1), fit the least-squares polynomial `p(u) = c_0 + c_1 u + c_2 u^2` of degree
/// `detrend_order` to the context (f64 normal equations), and form the residual
/// `r_i = x_i - p(u_i)`. The divisor is `D = relative_unit * |mean(context)| + norm_eps`
/// for the envelope and `D = relative_unit + norm_eps` for the phase deviation; the window
/// is `x'[j] = r_{C - W + j} / D`. This removes the slow pose-driven swing but keeps the
/// ripple's depth relative to the carrier: a ripple `a = A (1 + m sin(...))` maps to
/// `(m / relative_unit) sin(...)` whatever `A`.
///
/// **Context channels** (`ContextEnvelope`, `ContextPhase`): the context is cut into `W`
/// consecutive blocks of `C / W` samples, oldest first, and each block is averaged; with
/// `ZScore` the `W` block means are z-scored with their own mean and population std; with
/// `CarrierRelative` the block means of the residual `r_i` are divided by `D`.
///
/// Windows are laid out channel-major: `[c * W + i]` for channel `c`, sample `i`, and a
/// batch of `N` windows is `N * channels * W` values, i.e. the `[N, channels, W]` tensor.
///
/// The raw feature channels of one recording, ready for window extraction.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureSeries {
    channels: Vec<Vec<f64>>,
    len: usize,
}

impl FeatureSeries {
    /// Compute the raw channels of `cfg.features` from the analytic signal `z`
    /// (carrier included, as the front end gives it).
    ///
    /// # Errors
    /// Non-finite input, an invalid config, or a config with own-link channels (use
    /// [`FeatureSeries::from_analytic_and_own`]).
    pub fn from_analytic(cfg: &CnnConfig, z: &[Complex32]) -> Result<Self> {
        if cfg.needs_own() {
            return Err(needs_own_error());
        }
        Self::build(cfg, z, &[])
    }

    /// As [`FeatureSeries::from_analytic`], with the arm's own-link clearance beside
    /// the sound: `own[n]` is the clearance (m, `>= 0`) between the sensorised link
    /// and the arm's own nearest other link at the time of `z[n]`, from the robot's
    /// joint state and geometry (`lsw_hw::SelfModel`). The own-link channels
    /// ([`Feature::OwnProximity`], [`Feature::OwnFringeCos`],
    /// [`Feature::OwnFringeSin`]) are made from it; a config without them ignores it.
    ///
    /// # Errors
    /// As [`FeatureSeries::from_analytic`]; a length error unless `own.len() ==
    /// z.len()`; [`NnError::NonFinite`] for a clearance that is negative or not
    /// finite.
    pub fn from_analytic_and_own(cfg: &CnnConfig, z: &[Complex32], own: &[f64]) -> Result<Self> {
        check_own(own, z.len())?;
        Self::build(cfg, z, own)
    }

    fn build(cfg: &CnnConfig, z: &[Complex32], own: &[f64]) -> Result<Self> {
        cfg.validate()?;
        check_finite_z("z", z)?;
        let k = cfg.own_wavenumber();
        let wants = |r: RawSignal| cfg.features.iter().any(|f| f.raw() == r);
        let mut psi = Vec::new();
        if wants(RawSignal::Phase) {
            psi = vec![0.0; z.len()];
            unwrapper(cfg)?
                .process(z, &mut psi)
                .map_err(|e| NnError::InvalidData {
                    reason: e.to_string(),
                })?;
        }
        let env: Vec<f64> = if wants(RawSignal::Envelope) {
            z.iter().map(|&c| magnitude(c)).collect()
        } else {
            Vec::new()
        };
        let channels = cfg
            .features
            .iter()
            .map(|f| match f.raw() {
                RawSignal::Envelope => env.clone(),
                RawSignal::Phase => psi.clone(),
                RawSignal::Real => z.iter().map(|c| f64::from(c.re)).collect(),
                RawSignal::Imag => z.iter().map(|c| f64::from(c.im)).collect(),
                r => own.iter().map(|&d| own_raw(r, k, d)).collect(),
            })
            .collect();
        Ok(Self {
            channels,
            len: z.len(),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.channels.len()
    }

    /// Raw channel `c` (envelope or `psi`, in input units).
    pub fn channel(&self, c: usize) -> Option<&[f64]> {
        self.channels.get(c).map(Vec::as_slice)
    }

    /// Write the normalised window with exclusive end `end` into `out`
    /// (`channels * window` values, channel-major).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] when `end < context` or `end > len`; a length error for `out`.
    pub fn write_window(&self, cfg: &CnnConfig, end: usize, out: &mut [f32]) -> Result<()> {
        check_len("window buffer", self.channels.len() * cfg.window, out.len())?;
        if end < cfg.context || end > self.len {
            return Err(NnError::InvalidData {
                reason: format!(
                    "window end {end} needs {} <= end <= {} (full trailing context)",
                    cfg.context, self.len
                ),
            });
        }
        let ctx = |c: usize| &self.channels[c][end - cfg.context..end];
        let own = own_fringe_index(cfg).map(|(c, s)| OwnFringe {
            cos: (ctx(c), &[][..]),
            sin: (ctx(s), &[][..]),
        });
        for ((ch, f), o) in self
            .channels
            .iter()
            .zip(&cfg.features)
            .zip(out.chunks_exact_mut(cfg.window))
        {
            normalise(cfg, *f, &ch[end - cfg.context..end], &[], own, o);
        }
        Ok(())
    }

    /// Exclusive window ends `context, context + hop, ...` up to `len`.
    pub fn window_ends(&self, cfg: &CnnConfig, hop: usize) -> Vec<usize> {
        if hop == 0 || self.len < cfg.context {
            return Vec::new();
        }
        (cfg.context..=self.len).step_by(hop).collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// `a e^{j phi}` per sample.
    fn polar(env: &[f32], ph: &[f32]) -> Vec<Complex32> {
        env.iter()
            .zip(ph)
            .map(|(&a, &p)| Complex32::from_polar(a, p))
            .collect()
    }

    fn tiny() -> CnnConfig {
        CnnConfig {
            window: 8,
            context: 32,
            layers: 2,
            channels: 4,
            ..CnnConfig::paper()
        }
    }

    #[test]
    fn phase_deviation_is_the_carrier_removed_unwrapped_phase() {
        // z = exp(j (w n + 0.3 sin(2 pi n / 50))): psi must be 0.3 sin(...) (its value at
        // n = 0 is 0), through the unwrapper, to f32 atan2 precision.
        let fs = 96_000.0;
        let fc = 19_000.0;
        let cfg = CnnConfig {
            features: vec![Feature::PhaseDeviation, Feature::Envelope],
            ..tiny()
        };
        let dev = |n: usize| 0.3 * (std::f64::consts::TAU * n as f64 / 50.0).sin();
        let z: Vec<Complex32> = (0..2000)
            .map(|n| {
                let phi = std::f64::consts::TAU * fc / fs * n as f64 + dev(n);
                Complex32::new(phi.cos() as f32, phi.sin() as f32)
            })
            .collect();
        let s = FeatureSeries::from_analytic(&cfg, &z).unwrap();
        let psi = s.channel(0).unwrap();
        let env = s.channel(1).unwrap();
        for n in 0..2000 {
            assert!(
                (psi[n] - dev(n)).abs() < 1e-5,
                "n {n}: {} vs {}",
                psi[n],
                dev(n)
            );
            assert!((env[n] - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn window_is_zscored_over_trailing_context() {
        let cfg = tiny();
        let env: Vec<f32> = (0..100).map(|i| (i as f32 * 0.37).sin() + 2.0).collect();
        let ph = vec![0.0f32; 100];
        let s = FeatureSeries::from_analytic(
            &CnnConfig {
                carrier_hz: 0.0,
                ..cfg.clone()
            },
            &polar(&env, &ph),
        )
        .unwrap();
        let mut out = vec![0.0; 2 * 8];
        s.write_window(&cfg, 50, &mut out).unwrap();
        let ctx: Vec<f64> = env[18..50].iter().map(|&v| f64::from(v)).collect();
        let m = ctx.iter().sum::<f64>() / 32.0;
        let sd = (ctx.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 32.0).sqrt();
        for i in 0..8 {
            let want = (f64::from(env[42 + i]) - m) / (sd + cfg.norm_eps);
            assert!((f64::from(out[i]) - want).abs() < 1e-5);
        }
        // constant phase: zero after normalisation, not NaN
        assert!(out[8..].iter().all(|&v| v == 0.0));
        assert!(s.write_window(&cfg, 31, &mut out).is_err());
        assert!(s.write_window(&cfg, 101, &mut out).is_err());
        assert_eq!(
            s.window_ends(&cfg, 8),
            vec![32, 40, 48, 56, 64, 72, 80, 88, 96]
        );
    }

    #[test]
    fn context_channel_is_zscored_block_means() {
        let cfg = CnnConfig {
            features: vec![Feature::ContextEnvelope],
            ..tiny()
        };
        let env: Vec<f32> = (0..80).map(|i| ((i * i) % 17) as f32).collect();
        let s = FeatureSeries::from_analytic(&cfg, &polar(&env, &vec![0.0; 80])).unwrap();
        let mut out = vec![0.0; 8];
        s.write_window(&cfg, 70, &mut out).unwrap();
        // context [38, 70): 8 blocks of 4
        let means: Vec<f64> = (0..8)
            .map(|b| (0..4).map(|j| f64::from(env[38 + 4 * b + j])).sum::<f64>() / 4.0)
            .collect();
        let m = means.iter().sum::<f64>() / 8.0;
        let sd = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 8.0).sqrt();
        for (o, x) in out.iter().zip(&means) {
            assert!((f64::from(*o) - (x - m) / (sd + cfg.norm_eps)).abs() < 1e-5);
        }
        assert!(CnnConfig { context: 33, ..cfg }.validate().is_err());
    }

    fn carrier(order: usize, features: Vec<Feature>) -> CnnConfig {
        CnnConfig {
            window: 16,
            context: 64,
            layers: 2,
            channels: 4,
            carrier_hz: 0.0,
            features,
            normalisation: Normalisation::CarrierRelative,
            detrend_order: order,
            relative_unit: 1e-3,
            ..CnnConfig::paper()
        }
    }

    #[test]
    fn carrier_relative_removes_polynomial_trends() {
        // A pure quadratic envelope and phase: the degree-2 fit leaves nothing.
        let n = 200;
        let env: Vec<f32> = (0..n)
            .map(|i| {
                let t = i as f32 / n as f32;
                2.0 + 0.5 * t - 0.3 * t * t
            })
            .collect();
        let ph: Vec<f32> = (0..n).map(|i| 0.01 * i as f32).collect();
        for feats in [
            vec![Feature::Envelope, Feature::PhaseDeviation],
            vec![Feature::ContextEnvelope, Feature::ContextPhase],
        ] {
            let cfg = carrier(2, feats);
            let s = FeatureSeries::from_analytic(&cfg, &polar(&env, &ph)).unwrap();
            let mut out = vec![0.0; 32];
            s.write_window(&cfg, 150, &mut out).unwrap();
            // f32 input rounding (~1e-7 of 2.0) over a 2e-3 divisor: < 1e-3 units.
            assert!(out.iter().all(|v| v.abs() < 2e-3), "{out:?}");
        }
        // Degree 1 removes a line but not the curvature; degree 0 only the mean.
        let cfg1 = carrier(1, vec![Feature::Envelope, Feature::PhaseDeviation]);
        let s = FeatureSeries::from_analytic(&cfg1, &polar(&env, &ph)).unwrap();
        let mut out = vec![0.0; 32];
        s.write_window(&cfg1, 150, &mut out).unwrap();
        assert!(out[..16].iter().any(|v| v.abs() > 1.0));
        assert!(
            out[16..].iter().all(|v| v.abs() < 0.1),
            "a line in psi is removed"
        );
    }

    #[test]
    fn carrier_relative_keeps_ripple_depth() {
        // a = A (1 + m sin(2 pi n / P)) on a quadratic trend-free carrier: after removing
        // the mean (order 0) the window is (m / unit) sin(...) * A / mean = m / unit * sin,
        // whatever the gain A.
        let (m, period) = (3e-3f64, 16.0f64);
        for gain in [0.2f64, 5.0] {
            let env: Vec<f32> = (0..256)
                .map(|i| {
                    (gain * (1.0 + m * (std::f64::consts::TAU * i as f64 / period).sin())) as f32
                })
                .collect();
            let cfg = carrier(0, vec![Feature::Envelope]);
            let s = FeatureSeries::from_analytic(&cfg, &polar(&env, &vec![0.0; 256])).unwrap();
            let mut out = vec![0.0; 16];
            // context [64, 128) holds whole periods: its mean is exactly `gain`.
            s.write_window(&cfg, 128, &mut out).unwrap();
            for (j, o) in out.iter().enumerate() {
                let n = 112 + j;
                let want = m / 1e-3 * (std::f64::consts::TAU * n as f64 / period).sin();
                assert!(
                    (f64::from(*o) - want).abs() < 2e-3 * (1.0 + 1.0 / gain),
                    "{j}: {o} vs {want}"
                );
            }
        }
    }

    #[test]
    fn carrier_relative_context_blocks_and_streaming_agree() {
        let cfg = carrier(
            2,
            vec![
                Feature::Envelope,
                Feature::PhaseDeviation,
                Feature::ContextEnvelope,
                Feature::ContextPhase,
            ],
        );
        let env: Vec<f32> = (0..300)
            .map(|i| 1.0 + 0.01 * ((i * 7) % 13) as f32 + 0.001 * i as f32)
            .collect();
        let ph: Vec<f32> = (0..300).map(|i| ((i * 3) % 11) as f32 * 0.01).collect();
        let s = FeatureSeries::from_analytic(&cfg, &polar(&env, &ph)).unwrap();
        let mut out = vec![0.0; 64];
        s.write_window(&cfg, 200, &mut out).unwrap();
        // The context channel is the block mean of the residual of the window channel's
        // fit: block 15 (the last 4 samples) equals the mean of the window's last 4.
        let last4: f64 = out[12..16].iter().map(|&v| f64::from(v)).sum::<f64>() / 4.0;
        assert!((f64::from(out[32 + 15]) - last4).abs() < 1e-3);
        let last4p: f64 = out[28..32].iter().map(|&v| f64::from(v)).sum::<f64>() / 4.0;
        assert!((f64::from(out[48 + 15]) - last4p).abs() < 1e-3);
        // Degree-2 least squares: the residual over the whole context sums to zero, so
        // the block means of the context channels do too.
        for c in [2, 3] {
            let sum: f32 = out[c * 16..(c + 1) * 16].iter().sum();
            assert!(sum.abs() < 1e-2 * 16.0, "channel {c}: {sum}");
        }
    }

    #[test]
    fn analytic_parts_are_zscored_over_the_context_whatever_the_normalisation() {
        let z: Vec<Complex32> = (0..100)
            .map(|i| {
                let t = i as f32 * 0.9;
                Complex32::new(0.3 * t.cos() + 0.01 * (i % 7) as f32, 0.3 * t.sin())
            })
            .collect();
        for norm in [Normalisation::ZScore, Normalisation::CarrierRelative] {
            let cfg = CnnConfig {
                features: vec![Feature::AnalyticReal, Feature::AnalyticImag],
                normalisation: norm,
                ..tiny()
            };
            let s = FeatureSeries::from_analytic(&cfg, &z).unwrap();
            let mut out = vec![0.0; 16];
            s.write_window(&cfg, 60, &mut out).unwrap();
            for (c, part) in [|c: &Complex32| c.re, |c: &Complex32| c.im]
                .iter()
                .enumerate()
            {
                let ctx: Vec<f64> = z[28..60].iter().map(|v| f64::from(part(v))).collect();
                let m = ctx.iter().sum::<f64>() / 32.0;
                let sd = (ctx.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 32.0).sqrt();
                for i in 0..8 {
                    let want = (ctx[24 + i] - m) / (sd + cfg.norm_eps);
                    assert!(
                        (f64::from(out[c * 8 + i]) - want).abs() < 1e-5,
                        "{norm:?} {c} {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn bad_input_is_rejected() {
        let cfg = tiny();
        let z = [Complex32::new(1.0, 0.0), Complex32::new(f32::NAN, 0.0)];
        assert!(matches!(
            FeatureSeries::from_analytic(&cfg, &z),
            Err(NnError::NonFinite { index: 1, .. })
        ));
        let z = [Complex32::new(1.0, 0.0), Complex32::new(0.0, f32::INFINITY)];
        assert!(matches!(
            FeatureSeries::from_analytic(&cfg, &z),
            Err(NnError::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn own_link_channels_are_block_means_of_the_closed_form() {
        // clearance ramping from 2 to 8 cm over 64 samples; context 32, window 8:
        // block j of the window ending at e averages samples e - 32 + 4 j .. + 4
        let cfg = CnnConfig {
            features: vec![
                Feature::Envelope,
                Feature::OwnProximity,
                Feature::OwnFringeCos,
                Feature::OwnFringeSin,
            ],
            ..tiny()
        };
        let n = 64;
        let z = vec![Complex32::new(1.0, 0.0); n];
        let d: Vec<f64> = (0..n).map(|i| 0.02 + 0.06 * i as f64 / 63.0).collect();
        assert!(matches!(
            FeatureSeries::from_analytic(&cfg, &z),
            Err(NnError::InvalidData { .. })
        ));
        let s = FeatureSeries::from_analytic_and_own(&cfg, &z, &d).unwrap();
        let k = std::f64::consts::TAU * cfg.carrier_hz / 343.0;
        let closed = [
            |d: f64, _k: f64| (0.02 / (0.02 + d)).powi(2),
            |d: f64, k: f64| (0.02 / (0.02 + d)).powi(2) * (2.0 * k * d).cos(),
            |d: f64, k: f64| (0.02 / (0.02 + d)).powi(2) * (2.0 * k * d).sin(),
        ];
        let mut out = vec![0.0f32; 4 * 8];
        for e in [32, 48, 64] {
            s.write_window(&cfg, e, &mut out).unwrap();
            for (c, f) in closed.iter().enumerate() {
                for j in 0..8 {
                    let lo = e - 32 + 4 * j;
                    let want = (lo..lo + 4).map(|i| f(d[i], k)).sum::<f64>() / 4.0;
                    let got = f64::from(out[(c + 1) * 8 + j]);
                    assert!((got - want).abs() < 1e-6, "e {e} channel {c} block {j}");
                }
            }
        }
        // a clearance of another length, negative or not finite is refused
        assert!(FeatureSeries::from_analytic_and_own(&cfg, &z, &d[..63]).is_err());
        for bad in [-0.001, f64::NAN, f64::INFINITY] {
            let mut b = d.clone();
            b[5] = bad;
            assert!(matches!(
                FeatureSeries::from_analytic_and_own(&cfg, &z, &b),
                Err(NnError::NonFinite { index: 5, .. })
            ));
        }
        // own-link channels need context % window == 0
        let odd = CnnConfig {
            context: 30,
            ..cfg.clone()
        };
        assert!(odd.validate().is_err());
        assert!(cfg.needs_own() && !tiny().needs_own());
    }

    #[test]
    fn own_cancel_removes_the_own_links_standing_wave_and_keeps_the_rest() {
        // the phase deviation = a slow trend + the own link's standing wave at the
        // clearance d (ramping 3 -> 5 cm: several fringes), with a complex amplitude
        // the network cannot know; plus, second, an independent 2-sample-period ripple
        let (fs, fc) = (96_000.0, 19_000.0);
        let base = CnnConfig {
            features: vec![
                Feature::PhaseDeviation,
                Feature::OwnFringeCos,
                Feature::OwnFringeSin,
            ],
            normalisation: Normalisation::CarrierRelative,
            context: 256,
            ..tiny()
        };
        let cancel = CnnConfig {
            own_cancel: true,
            ..base.clone()
        };
        let n = 256;
        let k = base.own_wavenumber();
        let d: Vec<f64> = (0..n).map(|i| 0.03 + 0.02 * i as f64 / 255.0).collect();
        let w = |d: f64| (0.02 / (0.02 + d)).powi(2);
        let selfwave = |i: usize| {
            let t = 2.0 * k * d[i];
            w(d[i]) * (0.02 * t.cos() - 0.013 * t.sin())
        };
        let ripple = |i: usize| 0.004 * if i.is_multiple_of(2) { 1.0 } else { -1.0 };
        let z_of = |dev: &dyn Fn(usize) -> f64| -> Vec<Complex32> {
            (0..n)
                .map(|i| {
                    let phi = std::f64::consts::TAU * fc / fs * i as f64 + dev(i);
                    Complex32::new(phi.cos() as f32, phi.sin() as f32)
                })
                .collect()
        };
        let trend = |i: usize| 0.01 + 0.0005 * i as f64 - 1e-6 * (i * i) as f64;
        let mut out = vec![0.0f32; 3 * 8];
        // the own link alone: cancelled to the f32 phase's precision; not without it
        let z = z_of(&|i| trend(i) + selfwave(i));
        for (cfg, small) in [(&cancel, true), (&base, false)] {
            let s = FeatureSeries::from_analytic_and_own(cfg, &z, &d).unwrap();
            s.write_window(cfg, 256, &mut out).unwrap();
            let peak = out[..8].iter().fold(0.0f32, |m, x| m.max(x.abs()));
            // relative_unit 1e-3 rad: 0.1 is 1e-4 rad, the f32 phase's own resolution
            assert_eq!(
                peak < 0.1,
                small,
                "own_cancel {}: peak {peak}",
                cfg.own_cancel
            );
        }
        // with the ripple on top, what is left is the ripple (it is not the own link's),
        // to within what of it the 5 regressors absorb over a 256-sample context
        let z = z_of(&|i| trend(i) + selfwave(i) + ripple(i));
        let s = FeatureSeries::from_analytic_and_own(&cancel, &z, &d).unwrap();
        s.write_window(&cancel, 256, &mut out).unwrap();
        for (j, &got) in out[..8].iter().enumerate() {
            let want = ripple(248 + j) / 1e-3;
            assert!(
                (f64::from(got) - want).abs() < 0.1 * want.abs(),
                "sample {j}: {got} vs {want}"
            );
        }
        // cancelling needs carrier-relative normalisation and the fringe pair
        for bad in [
            CnnConfig {
                normalisation: Normalisation::ZScore,
                ..cancel.clone()
            },
            CnnConfig {
                features: vec![Feature::PhaseDeviation, Feature::OwnFringeCos],
                ..cancel.clone()
            },
        ] {
            assert!(bad.validate().is_err());
        }
    }
}
