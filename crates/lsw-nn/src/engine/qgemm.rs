//! The int8 GEMM of [`crate::engine::int8`]: `u8` activations times `s8` weights, exact
//! `i32` results, with the kernel chosen at run time by CPUID; the AVX-512 f32 kernel of
//! [`crate::engine::Engine`]; and the whole forward passes of both engines on a thread
//! team (`run_layers`, `run_layers_f32`), whose threads write disjoint rows or column
//! panels of shared buffers between barriers.
//!
//! This is the one module of the workspace that may use `unsafe` (the workspace denies
//! `unsafe_code`): the x86-64 kernels are SIMD intrinsics (`#[target_feature]`
//! functions, AVX2, AVX-512F and AVX-512 VNNI) and inline assembly (AMX tiles, and the
//! Linux `arch_prctl` system call that lets the process use them), which Rust only
//! exposes as `unsafe`; and the team's threads write one buffer at once, each in its
//! own columns, which safe Rust cannot express for a row-major buffer (the passes check
//! every bound first, and a barrier separates one layer's writes from the next layer's
//! reads). Every such call sits behind a run-time feature check
//! ([`Kernel::is_available`]) made before any kernel runs, every pointer it reads or
//! writes is bounds-checked by the safe driver first, and each `unsafe` block states
//! why it is sound in a `// SAFETY:` comment. [`Kernel::Portable`] is plain safe Rust,
//! the reference every other kernel must equal exactly (integer arithmetic, no
//! saturation anywhere).
//!
//! Operands:
//! - `A` is `[m, kdim]` `u8`, row `r` starting at `r * lda` of a slice (rows may
//!   overlap: `lda < kdim` is the im2col view of a strided convolution).
//! - `B` is `[kdim, n]` `s8`, packed once by [`PackedB::new`] into the VNNI layout: for
//!   each panel of [`NR`] = 64 columns, `[kdim / 4][64][4]` (four consecutive `k` of
//!   one column side by side), `kdim` zero-padded to a multiple of 64 and `n` to a
//!   multiple of 64, 64-byte aligned. The same bytes feed every SIMD kernel: a 64-byte
//!   row of one `k` quad is one zmm register of `vpdpbusd`, 16-byte pieces of it are
//!   widened for AVX2, and 16 quads x 16 columns (stride 256 bytes) are one AMX `B` tile.
//!   The portable kernel reads a row-major copy kept beside it.
//! - `C` is `[m, n]` `i32`, row-major, overwritten.
//!
//! The SIMD kernels read each `A` row a little past `kdim` (up to `kdim` rounded up to
//! 4 for AVX2 and VNNI, to 64 for AMX); those bytes meet the zero padding of `B`, so
//! they do not change the result, but they must be inside the slice. Rows whose read
//! would leave the slice (only ever the last few) are computed by the portable kernel
//! instead, so any slice that holds the `m` rows is accepted; give `A` 64 bytes of
//! slack to keep every row on the fast path.
//!
//! The int8 engine's epilogues (`i32` accumulators to the next layer's `u8` input, or to
//! f32 after the last layer) live here too, with an AVX-512F version chosen by CPUID
//! that performs the scalar formula's IEEE operations in the same order, so every
//! kernel and machine path gives bit-identical probabilities.

#![allow(unsafe_code)]

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use super::{aligned, aligned_mut};
use crate::error::{NnError, Result};

/// Columns per packed panel of `B` (and per microkernel tile of the VNNI kernel).
pub const NR: usize = 64;
/// The portable kernel's [`Kernel::split_min_macs`].
const PAR_MIN_MACS: usize = 1 << 22;
/// `k` values per AMX tile row (the padding unit of `kdim`).
const KPAD: usize = 64;
/// `k` quads per cache block of the VNNI and AVX2 kernels: a 64-column panel block of
/// `KC * 256` bytes (16 KiB) stays in the L1 cache while every row block of `A` passes.
const KC: usize = 64;

/// An int8 GEMM kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain safe Rust, any architecture: the reference.
    Portable,
    /// x86-64 AVX2: `u8` and `s8` widened to `i16`, `vpmaddwd` (exact).
    Avx2,
    /// x86-64 AVX-512 VNNI: `vpdpbusd` on zmm registers (exact, no saturation).
    Avx512Vnni,
    /// x86-64 AMX-INT8: `tdpbusd` on tiles (exact); needs the OS to grant the process
    /// the tile data state (Linux `arch_prctl(ARCH_REQ_XCOMP_PERM)`).
    Amx,
}

impl Kernel {
    /// Every kernel, fastest first.
    pub const ALL: [Kernel; 4] = [
        Kernel::Amx,
        Kernel::Avx512Vnni,
        Kernel::Avx2,
        Kernel::Portable,
    ];

    /// The kernel's name: `"portable"`, `"avx2"`, `"avx512-vnni"` or `"amx"`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512Vnni => "avx512-vnni",
            Kernel::Amx => "amx",
        }
    }

    /// The kernel called `name` (as [`Kernel::name`] spells it).
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Whether this CPU (and, for AMX, the OS) runs the kernel. The first call for
    /// [`Kernel::Amx`] asks Linux for the tile data permission, once per process.
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Portable => true,
            Kernel::Avx2 => x86::has_avx2(),
            Kernel::Avx512Vnni => x86::has_vnni(),
            Kernel::Amx => x86::has_amx(),
        }
    }

    /// The best available kernel: AMX, then AVX-512 VNNI, then AVX2, then portable
    /// (always portable off x86-64).
    pub fn detect() -> Kernel {
        Kernel::ALL
            .into_iter()
            .find(|k| k.is_available())
            .unwrap_or(Kernel::Portable)
    }

    /// The available kernels, fastest first (always ends with [`Kernel::Portable`]).
    pub fn available() -> Vec<Kernel> {
        Kernel::ALL
            .into_iter()
            .filter(|k| k.is_available())
            .collect()
    }

    /// `self` if this machine runs it.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] naming the kernel when the CPU or OS lacks it.
    pub fn require(self) -> Result<Kernel> {
        if self.is_available() {
            Ok(self)
        } else {
            Err(NnError::invalid(
                "kernel",
                f64::NAN,
                format!(
                    "{} is not available on this machine (available: {})",
                    self.name(),
                    Kernel::available()
                        .iter()
                        .map(|k| k.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ))
        }
    }

    /// The fewest multiply-adds for which [`qgemm`] splits a GEMM over a pool's threads
    /// (smaller ones run on the calling thread): about 200 us of this kernel's
    /// single-thread work, at the measured single-thread rates of the paper network's
    /// layers (`benches/int8.rs`, group `qgemm_paper_layers`: AMX about 0.9 T, VNNI
    /// 0.22 T multiply-adds per second, AVX2 about half of VNNI, portable a few G): one
    /// fork and join of a rayon pool per GEMM costs tens of microseconds on a virtual
    /// machine. (The int8 engine does not split GEMM by GEMM: its team shares a whole
    /// pass, see [`crate::engine::Int8Engine`].)
    pub fn split_min_macs(self) -> usize {
        match self {
            Kernel::Amx => 1 << 28,
            Kernel::Avx512Vnni => 1 << 26,
            Kernel::Avx2 => 1 << 25,
            Kernel::Portable => PAR_MIN_MACS,
        }
    }

    /// Bytes of each `A` row (from its start) that the kernel reads for `kdim`.
    fn row_span(self, kdim: usize) -> usize {
        match self {
            Kernel::Portable => kdim,
            Kernel::Avx2 | Kernel::Avx512Vnni => kdim.div_ceil(4) * 4,
            Kernel::Amx => kdim.div_ceil(KPAD) * KPAD,
        }
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One 64-byte, 64-byte-aligned line of packed weights.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([i8; 64]);

/// `s8` weights `[kdim, n]` packed for every [`Kernel`] (see the module docs for the
/// layout), with their column sums.
#[derive(Debug, Clone)]
pub struct PackedB {
    kdim: usize,
    n: usize,
    /// `kdim / 4` rounded up to a multiple of 16.
    kq_pad: usize,
    panels: usize,
    /// `panels * kq_pad * 4` lines: panel `p`, quad `q`, column `j`, byte `b` at byte
    /// `(p * kq_pad + q) * 256 + j * 4 + b`.
    data: Vec<Line>,
    /// The weights as given, `[kdim, n]` row-major (the portable kernel's operand).
    row_major: Vec<i8>,
    col_sums: Vec<i32>,
}

impl PackedB {
    /// Pack row-major `w[k * n + j]` (`kdim * n` values).
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] for `kdim == 0` or `n == 0`;
    /// [`NnError::LengthMismatch`] when `w.len() != kdim * n`.
    pub fn new(w: &[i8], kdim: usize, n: usize) -> Result<Self> {
        if kdim == 0 {
            return Err(NnError::invalid("kdim", 0.0, "must be >= 1"));
        }
        if n == 0 {
            return Err(NnError::invalid("n", 0.0, "must be >= 1"));
        }
        crate::error::check_len("w", kdim.saturating_mul(n), w.len())?;
        let kq_pad = kdim.div_ceil(KPAD) * (KPAD / 4);
        let panels = n.div_ceil(NR);
        let mut data = vec![Line([0; 64]); panels * kq_pad * 4];
        let mut col_sums = vec![0i32; n];
        for k in 0..kdim {
            let (q, b) = (k / 4, k % 4);
            for (j, sum) in col_sums.iter_mut().enumerate() {
                let v = w[k * n + j];
                *sum += i32::from(v);
                let (p, jj) = (j / NR, j % NR);
                let byte = (p * kq_pad + q) * 256 + jj * 4 + b;
                data[byte / 64].0[byte % 64] = v;
            }
        }
        Ok(Self {
            kdim,
            n,
            kq_pad,
            panels,
            data,
            row_major: w.to_vec(),
            col_sums,
        })
    }

    /// Rows of `B` (the GEMM's inner dimension).
    pub fn kdim(&self) -> usize {
        self.kdim
    }

    /// Columns of `B`.
    pub fn n(&self) -> usize {
        self.n
    }

    /// `sum_k B[k, j]` for every column `j` (for zero-point compensation).
    pub fn col_sums(&self) -> &[i32] {
        &self.col_sums
    }

    /// Weight `B[k, j]` (for checks; `k < kdim`, `j < n`).
    pub fn get(&self, k: usize, j: usize) -> i8 {
        let byte = ((j / NR) * self.kq_pad + k / 4) * 256 + (j % NR) * 4 + k % 4;
        self.data[byte / 64].0[byte % 64]
    }

    /// The packed bytes of panel `p`, quad by quad.
    fn panel(&self, p: usize) -> &[Line] {
        let lines = self.kq_pad * 4;
        &self.data[p * lines..(p + 1) * lines]
    }
}

/// `C[m, n] = A[m, kdim] * B[kdim, n]` in exact `i32` arithmetic on `kernel`, `A` row `r`
/// being `a[r * lda..r * lda + kdim]`; on `pool`'s threads when given (the column
/// panels, or the rows when there are fewer panels than threads, split between them;
/// GEMMs under [`Kernel::split_min_macs`] stay on the calling thread).
///
/// # Errors
/// [`NnError::InvalidConfig`] for a kernel this machine lacks;
/// [`NnError::LengthMismatch`] when `a` is too short for `m` rows or `c.len() != m * n`.
pub fn qgemm(
    kernel: Kernel,
    a: &[u8],
    m: usize,
    lda: usize,
    b: &PackedB,
    c: &mut [i32],
    pool: Option<&rayon::ThreadPool>,
) -> Result<()> {
    let kernel = kernel.require()?;
    crate::error::check_len("c", m.saturating_mul(b.n), c.len())?;
    if m == 0 {
        return Ok(());
    }
    let need = (m - 1).saturating_mul(lda).saturating_add(b.kdim);
    if a.len() < need {
        return Err(NnError::LengthMismatch {
            name: "a",
            expected: need,
            got: a.len(),
        });
    }
    // Rows whose kernel read stays inside `a`; the rest go through the portable kernel.
    let fast = fast_rows(kernel, a.len(), lda, b.kdim, m);
    // Small GEMMs stay on the calling thread: waking the pool costs more than it saves.
    let macs = m.saturating_mul(b.kdim).saturating_mul(b.n);
    let threads = if macs < kernel.split_min_macs() {
        1
    } else {
        pool.map_or(1, |p| p.current_num_threads()).max(1)
    };
    if kernel == Kernel::Portable || fast == 0 {
        portable_threads(a, lda, b, 0, c, pool, threads);
        return Ok(());
    }
    let (c_fast, c_rest) = c.split_at_mut(fast * b.n);
    let cptr = CPtr(c_fast.as_mut_ptr());
    let job = |panels: Range<usize>, rows: Range<usize>| {
        // SAFETY: `kernel` is available (checked by `require` above); rows `< fast` read
        // at most `span` bytes from `r * lda`, inside `a` by the definition of `fast`;
        // `panels` and `rows` are inside `B` and `C` (`C` holds `fast * n` values); and
        // the jobs below write disjoint (panel, row) ranges of `C`, which nothing else
        // touches until they have all joined.
        unsafe { x86::run(kernel, a, lda, rows, b, panels, cptr, b.n, None) }
    };
    match pool {
        Some(pool) if threads > 1 => {
            let job = &job;
            pool.scope(|s| {
                if b.panels >= threads {
                    for panels in split(0..b.panels, threads) {
                        s.spawn(move |_| job(panels, 0..fast));
                    }
                } else {
                    for rows in split(0..fast, threads) {
                        s.spawn(move |_| job(0..b.panels, rows));
                    }
                }
            });
        }
        _ => job(0..b.panels, 0..fast),
    }
    portable_threads(a, lda, b, fast, c_rest, None, 1);
    Ok(())
}

/// `range` cut into `parts` consecutive non-empty pieces of nearly equal length.
fn split(range: Range<usize>, parts: usize) -> impl Iterator<Item = Range<usize>> {
    let len = range.end - range.start;
    let parts = parts.clamp(1, len.max(1));
    (0..parts).filter_map(move |i| {
        let lo = range.start + i * len / parts;
        let hi = range.start + (i + 1) * len / parts;
        (hi > lo).then_some(lo..hi)
    })
}

/// Rows per thread below which a team pass shares a layer by its column panels instead
/// of its rows. Rows keep each thread on the activations it wrote itself; but a layer
/// with few rows (the paper network's last four at batch 1: 60, 30, 15 and 8) is bound
/// by streaming its weights, which a panel share halves. Chosen from the per-layer
/// minimum times of 2-thread f32 passes on the paper network (thresholds 0, 8, 16, 32
/// and 64; `docs/benchmarks.md`).
const PANEL_SHARE_ROWS: usize = 32;

/// Share `p` of `parts` of a layer of `m` rows and `panels` column panels, as
/// `(panels, rows)`: by panels (every row) when `by_panels` or when the rows are too
/// few to share, else by rows (every panel). `None` when share `p` is empty.
fn layer_share(
    m: usize,
    panels: usize,
    parts: usize,
    p: usize,
    by_panels: bool,
) -> Option<(Range<usize>, Range<usize>)> {
    if m == 0 {
        None
    } else if by_panels || m < parts * PANEL_SHARE_ROWS {
        split(0..panels, parts).nth(p).map(|c| (c, 0..m))
    } else {
        split(0..m, parts).nth(p).map(|r| (0..panels, r))
    }
}

/// The portable kernel on rows `row0..` of `A` into `c` (`c.len() / n` rows), on `pool`
/// when given, split by rows.
fn portable_threads(
    a: &[u8],
    lda: usize,
    b: &PackedB,
    row0: usize,
    c: &mut [i32],
    pool: Option<&rayon::ThreadPool>,
    threads: usize,
) {
    let n = b.n;
    let rows = c.len() / n;
    match pool {
        Some(pool) if threads > 1 && rows > 1 => {
            let per = rows.div_ceil(threads);
            pool.scope(|s| {
                for (i, chunk) in c.chunks_mut(per * n).enumerate() {
                    s.spawn(move |_| portable(a, lda, b, row0 + i * per, chunk));
                }
            });
        }
        _ => portable(a, lda, b, row0, c),
    }
}

/// Rows per block of the portable kernel (each row of `B` is used this often).
const MR_PORTABLE: usize = 4;

/// The reference kernel: `c` holds rows `row0..row0 + c.len() / n` of `C`. Plain safe
/// Rust on the row-major copy of `B`: per block of rows, `C[r][..] += A[r][k] * B[k][..]`
/// for every `k`, the products in `i16` (`|u8 * s8| <= 255 * 128`, exact), so that the
/// compiler vectorises the column loop on any target.
fn portable(a: &[u8], lda: usize, b: &PackedB, row0: usize, c: &mut [i32]) {
    let n = b.n;
    for (blk, cblock) in c.chunks_mut(MR_PORTABLE * n).enumerate() {
        cblock.fill(0);
        let first = row0 + blk * MR_PORTABLE;
        for (k, wrow) in b.row_major.chunks_exact(n).enumerate() {
            for (r, crow) in cblock.chunks_exact_mut(n).enumerate() {
                let av = i16::from(a[(first + r) * lda + k]);
                for (s, &w) in crow.iter_mut().zip(wrow) {
                    *s += i32::from(av * i16::from(w));
                }
            }
        }
    }
}

/// The int8 engine's epilogue into the next layer's `u8` input, element by element:
/// `dst[j] = trunc(clamp((acc[j] - comp[j]) as f32 * mult[j] + add[j], 0, 255) + 0.5)`
/// (ReLU and round-half-up quantisation in one clamp). The SIMD version (AVX-512F,
/// chosen by CPUID, independent of the GEMM kernel) performs the same IEEE operations in
/// the same order (no FMA), so every machine path gives the same bytes.
pub(crate) fn requantise_u8(acc: &[i32], comp: &[i32], mult: &[f32], add: &[f32], dst: &mut [u8]) {
    let n = dst
        .len()
        .min(acc.len())
        .min(comp.len())
        .min(mult.len())
        .min(add.len());
    let done = if x86::has_avx512f() {
        // SAFETY: AVX-512F is present (checked); the kernel touches the first `n`
        // elements of each slice only, `n` being the shortest length.
        unsafe { x86::requantise_avx512(acc, comp, mult, add, dst, n) }
    } else {
        0
    };
    for j in done..n {
        let y = (acc[j] - comp[j]) as f32 * mult[j] + add[j];
        dst[j] = (y.clamp(0.0, 255.0) + 0.5) as u8;
    }
}

/// The last layer's epilogue in f32: `dst[j] = max((acc[j] - comp[j]) as f32 * mult[j]
/// + add[j], 0)`, with the same SIMD dispatch and guarantees as [`requantise_u8`].
pub(crate) fn dequantise_relu(
    acc: &[i32],
    comp: &[i32],
    mult: &[f32],
    add: &[f32],
    dst: &mut [f32],
) {
    let n = dst
        .len()
        .min(acc.len())
        .min(comp.len())
        .min(mult.len())
        .min(add.len());
    let done = if x86::has_avx512f() {
        // SAFETY: as in `requantise_u8`.
        unsafe { x86::dequantise_avx512(acc, comp, mult, add, dst, n) }
    } else {
        0
    };
    for j in done..n {
        dst[j] = ((acc[j] - comp[j]) as f32 * mult[j] + add[j]).max(0.0);
    }
}

/// `C`'s base pointer, shared by the thread jobs (which write disjoint parts of it).
#[derive(Clone, Copy)]
struct CPtr(*mut i32);
// SAFETY: the pointer is only dereferenced by `qgemm`'s jobs, on disjoint (panel, row)
// ranges of one `&mut [i32]` that outlives the jobs (they join inside `pool.scope`).
unsafe impl Send for CPtr {}
// SAFETY: as above; no two jobs write the same element and none reads another's.
unsafe impl Sync for CPtr {}

// ---------------------------------------------------------------- whole forward passes

/// The most layers [`run_layers`] takes (the network's own bound, [`crate::MAX_LAYERS`]).
const MAX_STEPS: usize = crate::MAX_LAYERS;

/// An engine's threads for [`run_layers`]: the calling thread and a rayon pool of the
/// others, with the lock that lets one forward pass at a time use them (two passes
/// sharing the pool could each hold one worker while waiting at a barrier for the
/// other; a pass that finds the lock taken runs on its calling thread alone).
#[derive(Debug)]
pub(crate) struct Team {
    threads: usize,
    pool: rayon::ThreadPool,
    lock: std::sync::Mutex<()>,
}

impl Team {
    /// A team of `threads` (>= 2): the caller and `threads - 1` workers.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] when the pool cannot start.
    pub(crate) fn new(threads: usize) -> Result<Self> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.saturating_sub(1).max(1))
            .build()
            .map_err(|e| NnError::invalid("threads", threads as f64, e.to_string()))?;
        Ok(Self {
            threads: threads.max(1),
            pool,
            lock: std::sync::Mutex::new(()),
        })
    }

    /// The threads of a pass, the caller's included.
    pub(crate) fn threads(&self) -> usize {
        self.threads
    }
}

/// A barrier of `n` threads that spins (the wait between two layers is a few
/// microseconds; parking a thread costs more), yielding the core after a while so that
/// a preempted partner can run. A participant that panics poisons it, and the others
/// stop waiting.
struct SpinBarrier {
    n: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    poisoned: AtomicBool,
}

impl SpinBarrier {
    fn new(n: usize) -> Self {
        Self {
            n,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Wait for all `n`; what each wrote before its call is visible to all after it.
    /// `false` when poisoned.
    fn wait(&self) -> bool {
        let gen = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return true;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == gen {
            if self.poisoned.load(Ordering::Relaxed) {
                return false;
            }
            if spins < 1 << 14 {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        true
    }
}

/// Poisons its barrier when dropped during a panic.
struct PoisonOnPanic<'a>(&'a SpinBarrier);

impl Drop for PoisonOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poisoned.store(true, Ordering::Relaxed);
        }
    }
}

/// Where a layer's GEMM rows go: of `windows` windows of `mpw` rows of `C` each, window
/// `w`'s row `r < l_out` (row `w * mpw + r` of `C`) is row `w * out_rows + out_pad + r`
/// of the output buffer; the other rows are computed and dropped.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowMap {
    /// Windows in the batch.
    pub(crate) windows: usize,
    /// `C` rows per window.
    pub(crate) mpw: usize,
    /// Rows kept per window.
    pub(crate) l_out: usize,
    /// Rows per window of the output buffer.
    pub(crate) out_rows: usize,
    /// The output buffer's leading padding rows per window.
    pub(crate) out_pad: usize,
}

impl RowMap {
    /// The output row of `C` row `g`, if it is kept.
    fn out_row(&self, g: usize) -> Option<usize> {
        let w = g / self.mpw;
        let r = g - w * self.mpw;
        (w < self.windows && r < self.l_out).then(|| w * self.out_rows + self.out_pad + r)
    }

    /// Values of an output buffer of `n` columns that the kept rows reach.
    fn out_len(&self, n: usize) -> usize {
        ((self.windows - 1) * self.out_rows + self.out_pad + self.l_out) * n
    }

    /// The map is consistent with a GEMM of `m` rows: every window's kept rows lie
    /// inside `C`, and each window's padding and kept rows inside its output rows.
    fn check(&self, m: usize) -> Result<()> {
        if self.windows == 0
            || self.mpw == 0
            || self.l_out > self.mpw
            || (self.windows - 1) * self.mpw + self.l_out > m
        {
            return Err(NnError::invalid(
                "windows",
                self.windows as f64,
                "the windows' rows must lie inside the GEMM's",
            ));
        }
        if self.out_pad + self.l_out > self.out_rows {
            return Err(NnError::invalid(
                "out_rows",
                self.out_rows as f64,
                "must hold the padding and the kept rows",
            ));
        }
        Ok(())
    }
}

/// `A` (a slice of `a_len`) holds the `m` rows of `kdim` at stride `lda`.
fn check_a(m: usize, lda: usize, kdim: usize, a_len: usize) -> Result<()> {
    if m > 0 {
        let need = (m - 1).saturating_mul(lda).saturating_add(kdim);
        check_len_at_least("a", need, a_len)?;
    }
    Ok(())
}

/// One layer of [`run_layers`]: `C[m, n] = A * B` on the layer's input buffer, then the
/// epilogue of the kept rows of `C` into the next buffer (`rows`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LayerStep<'a> {
    /// The weights (`n = b.n()` output channels).
    pub(crate) b: &'a PackedB,
    /// `A`'s row stride in its buffer.
    pub(crate) lda: usize,
    /// GEMM rows.
    pub(crate) m: usize,
    /// The epilogue's per-column constants (`n` each, see [`requantise_u8`]).
    pub(crate) comp: &'a [i32],
    /// See [`requantise_u8`].
    pub(crate) mult: &'a [f32],
    /// See [`requantise_u8`].
    pub(crate) add: &'a [f32],
    /// Where the rows of `C` go.
    pub(crate) rows: RowMap,
}

/// A buffer's base and length, shared by [`run_layers`]'s participants.
#[derive(Clone, Copy)]
struct Buf<T>(*mut T, usize);
// SAFETY: see `run_layers`: in each phase the participants write disjoint columns of a
// buffer nobody reads in that phase, and read only buffers nobody writes in it.
unsafe impl<T> Send for Buf<T> {}
// SAFETY: as above.
unsafe impl<T> Sync for Buf<T> {}

/// The u8 layers of a network in one call: layer `i` reads `acts[i]`, writes its `i32`
/// results into `dst` and its epilogue into `acts[i + 1]` ([`requantise_u8`]) or, for
/// the last layer, into `head` ([`dequantise_relu`]).
///
/// With a `team`, its threads share every layer: each computes its share, then that
/// share's epilogue, then waits for the others at a barrier before the next layer. So
/// a pass wakes the pool once (instead of once per layer), and the result is bit for
/// bit the one-thread result. On AMX the share is a part of the column panels for all
/// rows (each thread streams only its part of the weights); on the other kernels a part
/// of the rows for all columns (each thread then reads mostly the activations it wrote:
/// on VNNI this measured 0.48-0.52 ms per paper-network window on 2 threads against
/// 0.60-0.83 ms with the panels shared, four interleaved runs each, one outlier of
/// 0.69 aside), except in a layer with fewer than [`PANEL_SHARE_ROWS`] rows per thread,
/// which shares its panels too (see [`layer_share`]). On AMX and VNNI the epilogue is
/// applied to the finished sums in the kernel (AMX: each 32 x 32 block in L1; VNNI: the
/// registers of the last `K` block), so their `i32` results are never stored.
///
/// # Errors
/// [`NnError::InvalidConfig`] for a kernel this machine lacks or more layers than
/// [`crate::MAX_LAYERS`]; [`NnError::LengthMismatch`] when `acts` does not hold one
/// buffer per layer and one more for the last epilogue's input is not needed (`acts.len()
/// != n_steps`), or any buffer is too short for its layer.
pub(crate) fn run_layers<'a>(
    kernel: Kernel,
    n_steps: usize,
    step: &(dyn Fn(usize) -> LayerStep<'a> + Sync),
    acts: &mut [Vec<u8>],
    dst: &mut [i32],
    head: &mut [f32],
    team: Option<&Team>,
) -> Result<()> {
    let kernel = kernel.require()?;
    if n_steps > MAX_STEPS {
        return Err(NnError::invalid(
            "layers",
            n_steps as f64,
            format!("must be <= {MAX_STEPS}"),
        ));
    }
    crate::error::check_len("acts", n_steps, acts.len())?;
    // Every bound the participants rely on, checked once.
    let mut fast = [0usize; MAX_STEPS];
    for i in 0..n_steps {
        let s = step(i);
        let n = s.b.n;
        for (name, len) in [
            ("comp", s.comp.len()),
            ("mult", s.mult.len()),
            ("add", s.add.len()),
        ] {
            crate::error::check_len(name, n, len)?;
        }
        s.rows.check(s.m)?;
        check_len_at_least("dst", s.m.saturating_mul(n), dst.len())?;
        let a = aligned(&acts[i]);
        check_a(s.m, s.lda, s.b.kdim, a.len())?;
        fast[i] = fast_rows(kernel, a.len(), s.lda, s.b.kdim, s.m);
        let out_len = if i + 1 < n_steps {
            aligned(&acts[i + 1]).len()
        } else {
            head.len()
        };
        check_len_at_least("out", s.rows.out_len(n), out_len)?;
    }
    let mut bufs = [Buf(std::ptr::null_mut::<u8>(), 0); MAX_STEPS];
    for (b, v) in bufs.iter_mut().zip(acts.iter_mut()) {
        let v = aligned_mut(v);
        *b = Buf(v.as_mut_ptr(), v.len());
    }
    let dst = Buf(dst.as_mut_ptr(), dst.len());
    let head = Buf(head.as_mut_ptr(), head.len());
    let pass = Pass {
        kernel,
        n_steps,
        step,
        fast: &fast,
        acts: &bufs,
        dst,
        head,
    };
    on_team(team, &|p, parts, barrier| {
        pass.participant(p, parts, barrier)
    });
    Ok(())
}

/// Run `participant(p, parts, barrier)` for every share `p` of a pass: on the team's
/// threads when it has more than one and is free, else once on the calling thread
/// (`participant(0, 1, None)`).
///
/// One pass at a time on a team. A pass that finds the team busy (another thread's
/// pass, or this thread's own when it waits inside a rayon pool that runs a second pass
/// of the same engine) runs on its calling thread alone: the same result, never a
/// deadlock. Each participant must call `barrier.wait()` the same number of times.
fn on_team(team: Option<&Team>, participant: &(dyn Fn(usize, usize, Option<&SpinBarrier>) + Sync)) {
    let one_pass = team
        .filter(|t| t.threads() > 1)
        .and_then(|t| match t.lock.try_lock() {
            Ok(guard) => Some((t, guard)),
            Err(std::sync::TryLockError::Poisoned(e)) => Some((t, e.into_inner())),
            Err(std::sync::TryLockError::WouldBlock) => None,
        });
    match one_pass {
        Some((team, _guard)) => {
            let parts = team.threads();
            let barrier = SpinBarrier::new(parts);
            let barrier = &barrier;
            // The caller takes share 0 and waits for the others at the last barrier,
            // spinning: sleeping on the scope's latch and being woken costs tens of
            // microseconds on a virtual machine, a tenth of the whole pass.
            team.pool.in_place_scope(|s| {
                for p in 1..parts {
                    s.spawn(move |_| {
                        let _guard = PoisonOnPanic(barrier);
                        participant(p, parts, Some(barrier));
                    });
                }
                let _guard = PoisonOnPanic(barrier);
                participant(0, parts, Some(barrier));
            });
        }
        None => participant(0, 1, None),
    }
}

/// `got >= expected`, as a [`NnError::LengthMismatch`].
fn check_len_at_least(name: &'static str, expected: usize, got: usize) -> Result<()> {
    if got < expected {
        return Err(NnError::LengthMismatch {
            name,
            expected,
            got,
        });
    }
    Ok(())
}

/// Rows of an `m`-row GEMM on `kernel` whose SIMD read of `A` (a slice of `a_len`)
/// stays inside it; the rest go through the portable kernel.
fn fast_rows(kernel: Kernel, a_len: usize, lda: usize, kdim: usize, m: usize) -> usize {
    let span = kernel.row_span(kdim);
    if kernel == Kernel::Portable {
        m
    } else if a_len < span {
        0
    } else {
        // lda == 0: every row is the same, readable.
        (a_len - span).checked_div(lda).map_or(m, |r| m.min(r + 1))
    }
}

/// The checked arguments of one [`run_layers`] call.
struct Pass<'p, 'a> {
    kernel: Kernel,
    n_steps: usize,
    step: &'p (dyn Fn(usize) -> LayerStep<'a> + Sync),
    fast: &'p [usize; MAX_STEPS],
    acts: &'p [Buf<u8>; MAX_STEPS],
    dst: Buf<i32>,
    head: Buf<f32>,
}

impl Pass<'_, '_> {
    /// Participant `p` of `parts`: every layer's share `p` ([`layer_share`]). On AMX that
    /// is a share of the column panels (each thread then streams only its part of the
    /// weights, which fits its L2 cache); on the other kernels a share of the rows (each
    /// thread's rows of the next layer then read mostly the rows it wrote itself, in its
    /// own cache), or of the panels in a layer with too few rows.
    fn participant(&self, p: usize, parts: usize, barrier: Option<&SpinBarrier>) {
        for i in 0..self.n_steps {
            let s = (self.step)(i);
            let n = s.b.n;
            let share = layer_share(s.m, s.b.panels, parts, p, self.kernel == Kernel::Amx);
            if let Some((panels, rows)) = share {
                let cols = panels.start * NR..(panels.end * NR).min(n);
                let fast = self.fast[i];
                let a = self.acts[i];
                // SAFETY (all blocks below): `run_layers` checked that `acts[i]` holds
                // the `m` rows of `A` and `fast` rows of SIMD reads, `dst` the `m * n` of
                // `C`, and the output buffer every row the epilogue writes. In this phase
                // (between two barriers) every participant writes only its own share
                // (`rows` x `cols`) of `dst` and the output rows of those `rows`, in those
                // `cols`; and reads `acts[i]`, which nobody writes in this phase (it was
                // written before the last barrier), and its own share of `dst`. The
                // slices made here cover exactly those regions and end before the next
                // barrier.
                let a = unsafe { std::slice::from_raw_parts(a.0 as *const u8, a.1) };
                let last = i + 1 == self.n_steps;
                let fused = Fused {
                    out: if last {
                        FusedOut::F32(self.head.0)
                    } else {
                        FusedOut::U8(self.acts[i + 1].0)
                    },
                    n,
                    comp: s.comp.as_ptr(),
                    mult: s.mult.as_ptr(),
                    add: s.add.as_ptr(),
                    rows: s.rows,
                };
                // Rows `..simd` on the SIMD kernel, which applies the epilogue itself.
                let simd = if self.kernel == Kernel::Portable {
                    0
                } else {
                    fast
                };
                let simd_rows = rows.start..simd.min(rows.end);
                if !simd_rows.is_empty() {
                    // SAFETY: as above; `kernel` is available (`require`), rows
                    // `< fast` read inside `a`, and the epilogue writes our share only
                    // (`rows` x the columns of `panels`; masked stores in a partial
                    // panel).
                    unsafe {
                        x86::run(
                            self.kernel,
                            a,
                            s.lda,
                            simd_rows,
                            s.b,
                            panels,
                            CPtr(self.dst.0),
                            n,
                            Some(&fused),
                        )
                    };
                }
                let rest = simd.max(rows.start)..rows.end;
                if cols.len() == n && !rest.is_empty() {
                    // Whole rows: the blocked portable kernel on the contiguous rest.
                    // SAFETY: as above: rows `rest` of `C`, all ours.
                    let c = unsafe {
                        std::slice::from_raw_parts_mut(
                            self.dst.0.add(rest.start * n),
                            rest.len() * n,
                        )
                    };
                    portable(a, s.lda, s.b, rest.start, c);
                } else {
                    for r in rest.clone() {
                        // SAFETY: as above: row `r`'s columns `cols` of `C`.
                        let crow = unsafe {
                            std::slice::from_raw_parts_mut(
                                self.dst.0.add(r * n + cols.start),
                                cols.len(),
                            )
                        };
                        portable_row(a, s.lda, s.b, r, cols.clone(), crow);
                    }
                }
                // The portable kernel's rows still need their epilogue.
                for g in rest {
                    // SAFETY: as above: our share of `C` row `g`, and of its row of
                    // the output.
                    unsafe {
                        let acc = std::slice::from_raw_parts(
                            self.dst.0.add(g * n + cols.start),
                            cols.len(),
                        );
                        fused.apply(g, cols.start, acc);
                    }
                }
            }
            // After the last layer too: the caller then knows every share is done.
            if let Some(barrier) = barrier {
                if !barrier.wait() {
                    return;
                }
            }
        }
    }
}

/// Columns `cols` of row `r` of `C` on the portable kernel.
fn portable_row(a: &[u8], lda: usize, b: &PackedB, r: usize, cols: Range<usize>, c: &mut [i32]) {
    c.fill(0);
    let n = b.n;
    for (k, wrow) in b.row_major.chunks_exact(n).enumerate() {
        let av = i16::from(a[r * lda + k]);
        for (s, &w) in c.iter_mut().zip(&wrow[cols.clone()]) {
            *s += i32::from(av * i16::from(w));
        }
    }
}

/// A [`LayerStep`]'s epilogue as raw parts, which each kernel applies to its finished
/// sums (`x86::run`; AMX to each block of `C` while it is in the L1 cache, instead of
/// storing `C`) and the pass to the rows of the portable kernel.
#[derive(Clone, Copy)]
struct Fused {
    /// The next layer's `u8` input, or (last layer) the head's f32 input.
    out: FusedOut,
    /// Columns of `C` and of a row of `out`.
    n: usize,
    comp: *const i32,
    mult: *const f32,
    add: *const f32,
    rows: RowMap,
}

/// A [`Fused`] epilogue placed on a tile of `C`: the tile's first row is GEMM row `row`
/// and its first column is column `col`.
#[derive(Clone, Copy)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct FusedAt<'f> {
    fused: &'f Fused,
    row: usize,
    col: usize,
}

/// [`Fused::out`].
#[derive(Clone, Copy)]
enum FusedOut {
    U8(*mut u8),
    F32(*mut f32),
}

impl Fused {
    /// Where row `g` of `C` goes in `out` (its first value), if it is kept.
    fn out_row(&self, g: usize) -> Option<usize> {
        self.rows.out_row(g).map(|r| r * self.n)
    }

    /// The epilogue of `acc` (`C` row `g`, columns `col0..col0 + acc.len()`).
    ///
    /// # Safety
    /// `comp`, `mult` and `add` hold `n` values; `out` holds every kept row; no other
    /// thread touches these columns of that row of `out` during the call.
    unsafe fn apply(&self, g: usize, col0: usize, acc: &[i32]) {
        let Some(at) = self.out_row(g) else {
            return;
        };
        let len = acc.len();
        let comp = std::slice::from_raw_parts(self.comp.add(col0), len);
        let mult = std::slice::from_raw_parts(self.mult.add(col0), len);
        let add = std::slice::from_raw_parts(self.add.add(col0), len);
        match self.out {
            FusedOut::U8(p) => requantise_u8(
                acc,
                comp,
                mult,
                add,
                std::slice::from_raw_parts_mut(p.add(at + col0), len),
            ),
            FusedOut::F32(p) => dequantise_relu(
                acc,
                comp,
                mult,
                add,
                std::slice::from_raw_parts_mut(p.add(at + col0), len),
            ),
        }
    }
}

// ---------------------------------------------------------------- the f32 kernel

/// Rows per tile of the f32 kernel: 6 rows x 4 zmm = 24 accumulators, 4 `B` registers
/// and one broadcast of the 32.
const MR_F32: usize = 6;

/// `k` per block of the f32 kernel: one panel's block of weights (`KC_F32 * 64` f32,
/// 32 KiB) stays in the L1 cache while every row tile of `A` passes over it.
const KC_F32: usize = 128;

/// One call of the f32 kernel: up to [`MR_F32`] rows x one 64-column panel over one
/// block of `kc` values of `k`.
struct F32Tile {
    /// `A` at the tile's first row and the block's first `k` (rows at stride `lda`,
    /// `kc` values each).
    a: *const f32,
    lda: usize,
    kc: usize,
    /// The panel's packed weights at the block's first `k` (`kc * 64`, aligned).
    b: *const f32,
    /// The partial sums of the tile's rows and the panel's columns (stride `ldc`): read
    /// unless `first`, written unless `last`.
    c: *mut f32,
    ldc: usize,
    first: bool,
    last: bool,
    /// The panel's 64 bias values (aligned), read when `last`.
    bias: *const f32,
    /// Valid columns of the panel (1..=64).
    ncols: usize,
    /// Where each row's `max(acc + bias, 0)` goes when `last`; null for a row that is
    /// computed but not kept.
    dst: [*mut f32; MR_F32],
}

/// Sixteen f32 (one zmm register), 64-byte aligned.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct F32Line([f32; 16]);

/// f32 weights `[kdim, n]` and a bias `[n]` packed for the AVX-512 f32 kernel: per panel
/// of [`NR`] = 64 columns, `[kdim][64]` (each `k`'s 64 weights one cache line apart from
/// the next `k`'s), columns zero-padded to a multiple of 64, 64-byte aligned.
#[derive(Debug, Clone)]
pub(crate) struct PackedF32 {
    kdim: usize,
    n: usize,
    panels: usize,
    /// Panel `p`, row `k`, column `j` at value `(p * kdim + k) * 64 + j`.
    data: Vec<F32Line>,
    /// The bias, zero-padded to `panels * 64`.
    bias: Vec<F32Line>,
}

impl PackedF32 {
    /// Pack row-major `w[k * n + j]` and `bias[j]`.
    ///
    /// # Errors
    /// [`NnError::InvalidConfig`] for `kdim == 0` or `n == 0`;
    /// [`NnError::LengthMismatch`] when `w.len() != kdim * n` or `bias.len() != n`.
    pub(crate) fn new(w: &[f32], bias: &[f32], kdim: usize, n: usize) -> Result<Self> {
        if kdim == 0 {
            return Err(NnError::invalid("kdim", 0.0, "must be >= 1"));
        }
        if n == 0 {
            return Err(NnError::invalid("n", 0.0, "must be >= 1"));
        }
        crate::error::check_len("w", kdim.saturating_mul(n), w.len())?;
        crate::error::check_len("bias", n, bias.len())?;
        let panels = n.div_ceil(NR);
        let lines = NR / 16;
        let mut data = vec![F32Line([0.0; 16]); panels * kdim * lines];
        for (k, row) in w.chunks_exact(n).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let at = ((j / NR) * kdim + k) * NR + j % NR;
                data[at / 16].0[at % 16] = v;
            }
        }
        let mut b = vec![F32Line([0.0; 16]); panels * lines];
        for (j, &v) in bias.iter().enumerate() {
            b[j / 16].0[j % 16] = v;
        }
        Ok(Self {
            kdim,
            n,
            panels,
            data,
            bias: b,
        })
    }

    /// Whether this machine runs the f32 kernel (AVX-512F); elsewhere the engine uses
    /// faer's GEMM.
    pub(crate) fn is_available() -> bool {
        x86::has_avx512f()
    }
}

/// One layer of [`run_layers_f32`]: `C[m, n] = A * B`, then `max(C + bias, 0)` of the
/// kept rows into the next buffer (`rows`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct F32Step<'a> {
    /// Weights and bias.
    pub(crate) b: &'a PackedF32,
    /// `A`'s row stride in its buffer.
    pub(crate) lda: usize,
    /// GEMM rows.
    pub(crate) m: usize,
    /// Where the rows of `C` go.
    pub(crate) rows: RowMap,
}

/// The f32 convolutions of a network in one call, on the AVX-512 f32 kernel: layer `i`
/// reads `acts[i]` and writes `max(A * B + bias, 0)` straight into `acts[i + 1]` (the
/// last into the head's input `acts[n_steps]`), from the accumulator registers. `k`
/// runs in blocks of [`KC_F32`] (each panel's block of weights stays in the L1 cache);
/// between blocks the partial sums wait in `dst` (`[m][n]`, needed only when `kdim`
/// takes more than one block). With a `team`, its threads share every layer by rows
/// (by panels in a layer with too few rows), as [`run_layers`] does off AMX.
///
/// # Errors
/// [`NnError::InvalidConfig`] without AVX-512F or for more layers than
/// [`crate::MAX_LAYERS`]; [`NnError::LengthMismatch`] when `acts.len() != n_steps + 1`
/// or a buffer is too short for its layer.
pub(crate) fn run_layers_f32<'a>(
    n_steps: usize,
    step: &(dyn Fn(usize) -> F32Step<'a> + Sync),
    acts: &mut [Vec<f32>],
    dst: &mut [f32],
    team: Option<&Team>,
) -> Result<()> {
    if !PackedF32::is_available() {
        return Err(NnError::invalid(
            "kernel",
            0.0,
            "the f32 kernel needs AVX-512F, which this CPU lacks",
        ));
    }
    if n_steps > MAX_STEPS {
        return Err(NnError::invalid(
            "layers",
            n_steps as f64,
            format!("must be <= {MAX_STEPS}"),
        ));
    }
    crate::error::check_len("acts", n_steps + 1, acts.len())?;
    for i in 0..n_steps {
        let s = step(i);
        s.rows.check(s.m)?;
        check_a(s.m, s.lda, s.b.kdim, aligned(&acts[i]).len())?;
        check_len_at_least("out", s.rows.out_len(s.b.n), aligned(&acts[i + 1]).len())?;
        if s.b.kdim > KC_F32 {
            check_len_at_least("dst", s.m.saturating_mul(s.b.n), dst.len())?;
        }
    }
    let mut bufs = [Buf(std::ptr::null_mut::<f32>(), 0); MAX_STEPS + 1];
    for (b, v) in bufs.iter_mut().zip(acts.iter_mut()) {
        let v = aligned_mut(v);
        *b = Buf(v.as_mut_ptr(), v.len());
    }
    let pass = PassF32 {
        n_steps,
        step,
        acts: &bufs,
        dst_c: Buf(dst.as_mut_ptr(), dst.len()),
    };
    on_team(team, &|p, parts, barrier| {
        pass.participant(p, parts, barrier)
    });
    Ok(())
}

/// The checked arguments of one [`run_layers_f32`] call.
struct PassF32<'p, 'a> {
    n_steps: usize,
    step: &'p (dyn Fn(usize) -> F32Step<'a> + Sync),
    acts: &'p [Buf<f32>; MAX_STEPS + 1],
    /// Partial sums `[m][n]` of the layers whose `kdim` takes more than one block.
    dst_c: Buf<f32>,
}

impl PassF32<'_, '_> {
    /// Participant `p` of `parts`: every layer's share `p` ([`layer_share`]): of the
    /// rows, all columns (so each thread's rows of the next layer read mostly the rows
    /// it wrote itself; the f32 weights outgrow the L2 cache even when shared by
    /// columns, and measured 2.24-2.88 ms per paper-network window on 2 threads against
    /// 2.58-3.10 ms with the columns shared in every layer, four interleaved runs each);
    /// of the panels, all rows, in a layer with fewer than [`PANEL_SHARE_ROWS`] rows per
    /// thread, which is bound by streaming its weights.
    fn participant(&self, p: usize, parts: usize, barrier: Option<&SpinBarrier>) {
        for i in 0..self.n_steps {
            let s = (self.step)(i);
            if let Some((panels, rows)) = layer_share(s.m, s.b.panels, parts, p, false) {
                let (a, out) = (self.acts[i], self.acts[i + 1]);
                let kdim = s.b.kdim;
                let blocks = kdim.div_ceil(KC_F32);
                for panel in panels {
                    let col0 = panel * NR;
                    let ncols = (s.b.n - col0).min(NR);
                    for kb in 0..blocks {
                        let k0 = kb * KC_F32;
                        let last = kb + 1 == blocks;
                        let mut r0 = rows.start;
                        while r0 < rows.end {
                            let mr = (rows.end - r0).min(MR_F32);
                            let mut dst = [std::ptr::null_mut::<f32>(); MR_F32];
                            if last {
                                for (r, d) in dst.iter_mut().take(mr).enumerate() {
                                    if let Some(at) = s.rows.out_row(r0 + r).map(|o| o * s.b.n) {
                                        // SAFETY: `run_layers_f32` checked that the
                                        // output buffer holds every kept row, so
                                        // `at + col0 + ncols` is inside it. Only the
                                        // pointer is formed here.
                                        *d = unsafe { out.0.add(at + col0) };
                                    }
                                }
                            }
                            // SAFETY: AVX-512F is present (checked by `run_layers_f32`);
                            // rows `r0..r0 + mr` of `A` (`kdim` values each at stride
                            // `lda`) lie inside `acts[i]` (checked), which nobody writes
                            // in this phase; the panel holds `kdim * 64` values and the
                            // bias 64; `dst` (checked above) and, when `kdim` takes more
                            // than one block, `dst_c` (checked to hold `m * n`) are
                            // touched only in our share (`rows` x the columns of
                            // `panels`) and in its output rows' same columns, which no
                            // other participant writes and nobody reads in this phase.
                            unsafe {
                                let tile = F32Tile {
                                    a: a.0.add(r0 * s.lda + k0),
                                    lda: s.lda,
                                    kc: (kdim - k0).min(KC_F32),
                                    b: (s.b.data.as_ptr().add(panel * kdim * (NR / 16))
                                        as *const f32)
                                        .add(k0 * NR),
                                    c: self.dst_c.0.add(r0 * s.b.n + col0),
                                    ldc: s.b.n,
                                    first: kb == 0,
                                    last,
                                    bias: s.b.bias.as_ptr().add(panel * (NR / 16)) as *const f32,
                                    ncols,
                                    dst,
                                };
                                x86::sgemm_tile(mr, &tile);
                            }
                            r0 += mr;
                        }
                    }
                }
            }
            if let Some(barrier) = barrier {
                if !barrier.wait() {
                    return;
                }
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod x86 {
    //! Off x86-64 only the portable kernel exists.
    use super::{CPtr, Kernel, PackedB};
    use std::ops::Range;

    pub(super) fn has_avx2() -> bool {
        false
    }
    pub(super) fn has_vnni() -> bool {
        false
    }
    pub(super) fn has_amx() -> bool {
        false
    }
    pub(super) fn has_avx512f() -> bool {
        false
    }
    /// Never called: no SIMD epilogue here.
    pub(super) unsafe fn requantise_avx512(
        _: &[i32],
        _: &[i32],
        _: &[f32],
        _: &[f32],
        _: &mut [u8],
        _: usize,
    ) -> usize {
        0
    }
    /// Never called: no SIMD epilogue here.
    pub(super) unsafe fn dequantise_avx512(
        _: &[i32],
        _: &[i32],
        _: &[f32],
        _: &[f32],
        _: &mut [f32],
        _: usize,
    ) -> usize {
        0
    }
    /// Never called: no AVX-512 here.
    pub(super) unsafe fn sgemm_tile(_: usize, _: &super::F32Tile) {}
    /// Never called: no SIMD kernel is available here.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn run(
        _: Kernel,
        _: &[u8],
        _: usize,
        _: Range<usize>,
        _: &PackedB,
        _: Range<usize>,
        _: CPtr,
        _: usize,
        _: Option<&super::Fused>,
    ) {
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    //! The x86-64 kernels.
    use std::arch::asm;
    use std::arch::x86_64::*;
    use std::ops::Range;
    use std::sync::OnceLock;

    use super::{CPtr, F32Tile, Fused, FusedAt, FusedOut, Kernel, PackedB, KC, NR};

    pub(super) fn has_avx2() -> bool {
        is_x86_feature_detected!("avx2")
    }

    pub(super) fn has_vnni() -> bool {
        is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512vnni")
    }

    /// AMX-TILE and AMX-INT8 in CPUID, the tile state enabled in XCR0 by the OS, and
    /// (Linux) the permission to use it granted to this process; checked once.
    pub(super) fn has_amx() -> bool {
        static AMX: OnceLock<bool> = OnceLock::new();
        *AMX.get_or_init(|| amx_cpu() && amx_os() && amx_permission())
    }

    fn amx_cpu() -> bool {
        #[allow(unused_unsafe)]
        // SAFETY: CPUID exists on every x86-64 CPU (unsafe only on older toolchains).
        let max = unsafe { __get_cpuid_max(0).0 };
        if max < 7 {
            return false;
        }
        #[allow(unused_unsafe)]
        // SAFETY: leaf 7 exists (checked above).
        let edx = unsafe { __cpuid_count(7, 0).edx };
        // AMX-TILE is EDX bit 24, AMX-INT8 bit 25.
        edx & (1 << 24) != 0 && edx & (1 << 25) != 0
    }

    fn amx_os() -> bool {
        if !is_x86_feature_detected!("xsave") {
            return false;
        }
        #[allow(unused_unsafe)]
        // SAFETY: leaf 1 exists on every x86-64 CPU.
        let ecx = unsafe { __cpuid(1).ecx };
        // OSXSAVE (bit 27): the OS set CR4.OSXSAVE, so XGETBV is allowed.
        if ecx & (1 << 27) == 0 {
            return false;
        }
        // SAFETY: XSAVE and OSXSAVE are present (checked above).
        let xcr0 = unsafe { xgetbv0() };
        // XTILECFG (bit 17) and XTILEDATA (bit 18).
        xcr0 & (3 << 17) == 3 << 17
    }

    #[target_feature(enable = "xsave")]
    unsafe fn xgetbv0() -> u64 {
        _xgetbv(0)
    }

    #[cfg(target_os = "linux")]
    fn amx_permission() -> bool {
        const SYS_ARCH_PRCTL: i64 = 158;
        const ARCH_REQ_XCOMP_PERM: u64 = 0x1023;
        const XFEATURE_XTILEDATA: u64 = 18;
        let ret: i64;
        // SAFETY: arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) only asks the
        // kernel to enlarge this process's signal frames for the tile data; it reads and
        // writes no user memory. `syscall` clobbers rcx and r11, declared below.
        unsafe {
            asm!(
                "syscall",
                inlateout("rax") SYS_ARCH_PRCTL => ret,
                in("rdi") ARCH_REQ_XCOMP_PERM,
                in("rsi") XFEATURE_XTILEDATA,
                lateout("rcx") _,
                lateout("r11") _,
                options(nostack),
            );
        }
        ret == 0
    }

    #[cfg(not(target_os = "linux"))]
    fn amx_permission() -> bool {
        // Other systems need their own request (or none); not supported here.
        false
    }

    /// The fast kernel on rows `rows` (all readable to the kernel's row span) and column
    /// panels `panels`, writing `C` through `c` (row stride `ldc`), or with `fused`
    /// applying its epilogue to those rows and panels of `C` instead (`C` row `g` is
    /// row `g` of the whole GEMM). AMX applies it to each block while it is in L1 and
    /// never touches `C`; VNNI to the registers of the last `K` block, keeping only the
    /// partial sums between blocks in `C`; AVX2 to each panel's rows of `C` after
    /// storing them.
    ///
    /// # Safety
    /// `kernel` is available and not [`Kernel::Portable`]; for every row `r` in `rows`,
    /// `r * lda + kernel.row_span(b.kdim) <= a.len()`; `c` points to at least
    /// `rows.end * ldc` writable `i32`, `ldc == b.n`, and no other thread touches the
    /// `(rows, panels)` part of it during the call; with `fused`, as [`Fused::apply`]
    /// for those rows and the columns of `panels`.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn run(
        kernel: Kernel,
        a: &[u8],
        lda: usize,
        rows: Range<usize>,
        b: &PackedB,
        panels: Range<usize>,
        c: CPtr,
        ldc: usize,
        fused: Option<&Fused>,
    ) {
        if rows.is_empty() {
            return;
        }
        let ap = a.as_ptr().add(rows.start * lda);
        let cp = c.0.add(rows.start * ldc);
        let m = rows.end - rows.start;
        let kq_used = b.kdim.div_ceil(4);
        match kernel {
            Kernel::Avx512Vnni => {
                for p in panels {
                    let bp = b.panel(p).as_ptr() as *const i8;
                    let cols = (b.n - p * NR).min(NR);
                    let at = fused.map(|fused| FusedAt {
                        fused,
                        row: rows.start,
                        col: p * NR,
                    });
                    vnni_panel(ap, lda, m, bp, kq_used, cp.add(p * NR), ldc, cols, at);
                }
            }
            Kernel::Avx2 => {
                for p in panels {
                    let bp = b.panel(p).as_ptr() as *const i8;
                    let cols = (b.n - p * NR).min(NR);
                    let cpp = cp.add(p * NR);
                    avx2_panel(ap, lda, m, bp, kq_used, cpp, ldc, cols);
                    if let Some(f) = fused {
                        for r in 0..m {
                            let acc = std::slice::from_raw_parts(cpp.add(r * ldc), cols);
                            f.apply(rows.start + r, p * NR, acc);
                        }
                    }
                }
            }
            Kernel::Amx => amx_panels(
                ap,
                lda,
                m,
                b,
                panels,
                cp,
                ldc,
                fused.map(|f| (f, rows.start)),
            ),
            Kernel::Portable => {}
        }
    }

    pub(super) fn has_avx512f() -> bool {
        is_x86_feature_detected!("avx512f")
    }

    // ---------------------------------------------------------------- epilogues

    /// [`super::requantise_u8`] on the first `n / 16 * 16` elements; returns how many.
    ///
    /// # Safety
    /// AVX-512F present; every slice holds at least `n` elements.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn requantise_avx512(
        acc: &[i32],
        comp: &[i32],
        mult: &[f32],
        add: &[f32],
        dst: &mut [u8],
        n: usize,
    ) -> usize {
        let (zero, hi, half) = (
            _mm512_setzero_ps(),
            _mm512_set1_ps(255.0),
            _mm512_set1_ps(0.5),
        );
        let mut j = 0;
        while j + 16 <= n {
            let a = _mm512_loadu_si512(acc.as_ptr().add(j) as *const __m512i);
            let c = _mm512_loadu_si512(comp.as_ptr().add(j) as *const __m512i);
            let x = _mm512_cvtepi32_ps(_mm512_sub_epi32(a, c));
            let y = _mm512_add_ps(
                _mm512_mul_ps(x, _mm512_loadu_ps(mult.as_ptr().add(j))),
                _mm512_loadu_ps(add.as_ptr().add(j)),
            );
            let y = _mm512_min_ps(_mm512_max_ps(y, zero), hi);
            let q = _mm512_cvttps_epi32(_mm512_add_ps(y, half));
            _mm_storeu_si128(
                dst.as_mut_ptr().add(j) as *mut __m128i,
                _mm512_cvtepi32_epi8(q),
            );
            j += 16;
        }
        j
    }

    /// [`super::dequantise_relu`] on the first `n / 16 * 16` elements; returns how many.
    ///
    /// # Safety
    /// AVX-512F present; every slice holds at least `n` elements.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn dequantise_avx512(
        acc: &[i32],
        comp: &[i32],
        mult: &[f32],
        add: &[f32],
        dst: &mut [f32],
        n: usize,
    ) -> usize {
        let zero = _mm512_setzero_ps();
        let mut j = 0;
        while j + 16 <= n {
            let a = _mm512_loadu_si512(acc.as_ptr().add(j) as *const __m512i);
            let c = _mm512_loadu_si512(comp.as_ptr().add(j) as *const __m512i);
            let x = _mm512_cvtepi32_ps(_mm512_sub_epi32(a, c));
            let y = _mm512_add_ps(
                _mm512_mul_ps(x, _mm512_loadu_ps(mult.as_ptr().add(j))),
                _mm512_loadu_ps(add.as_ptr().add(j)),
            );
            _mm512_storeu_ps(dst.as_mut_ptr().add(j), _mm512_max_ps(y, zero));
            j += 16;
        }
        j
    }

    // ---------------------------------------------------------------- f32 (AVX-512F)

    /// [`sgemm_rows`] for `mr` (1..=6) rows.
    ///
    /// # Safety
    /// As [`sgemm_rows`].
    pub(super) unsafe fn sgemm_tile(mr: usize, t: &F32Tile) {
        match mr {
            6 => sgemm_rows::<6>(t),
            5 => sgemm_rows::<5>(t),
            4 => sgemm_rows::<4>(t),
            3 => sgemm_rows::<3>(t),
            2 => sgemm_rows::<2>(t),
            1 => sgemm_rows::<1>(t),
            _ => {}
        }
    }

    /// `MR` rows x one 64-column panel over one block of `k` (see [`F32Tile`]): the
    /// accumulators (24 zmm at `MR` = 6) start at zero or at the partial sums in `c`,
    /// and end in `c` or, after the last block, as `max(acc + bias, 0)` in each non-null
    /// `dst[r]`. Only the first `ncols` columns are read from or written to `c` and
    /// `dst`.
    ///
    /// # Safety
    /// AVX-512F present; the pointers of `t` as [`F32Tile`] describes.
    #[target_feature(enable = "avx512f")]
    unsafe fn sgemm_rows<const MR: usize>(t: &F32Tile) {
        let masks: [__mmask16; 4] = std::array::from_fn(|j| {
            let valid = t.ncols.saturating_sub(j * 16).min(16);
            if valid == 16 {
                0xffff
            } else {
                (1u16 << valid) - 1
            }
        });
        let mut acc = [[_mm512_setzero_ps(); 4]; MR];
        if !t.first {
            for (r, row) in acc.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = _mm512_maskz_loadu_ps(masks[j], t.c.add(r * t.ldc + j * 16));
                }
            }
        }
        for k in 0..t.kc {
            let bp = t.b.add(k * 64);
            let bv = [
                _mm512_load_ps(bp),
                _mm512_load_ps(bp.add(16)),
                _mm512_load_ps(bp.add(32)),
                _mm512_load_ps(bp.add(48)),
            ];
            for (r, row) in acc.iter_mut().enumerate() {
                let av = _mm512_set1_ps(*t.a.add(r * t.lda + k));
                for (c, v) in row.iter_mut().zip(&bv) {
                    *c = _mm512_fmadd_ps(av, *v, *c);
                }
            }
        }
        if !t.last {
            for (r, row) in acc.iter().enumerate() {
                for (j, v) in row.iter().enumerate() {
                    _mm512_mask_storeu_ps(t.c.add(r * t.ldc + j * 16), masks[j], *v);
                }
            }
            return;
        }
        let zero = _mm512_setzero_ps();
        for j in 0..4 {
            if masks[j] == 0 {
                break;
            }
            let bv = _mm512_load_ps(t.bias.add(j * 16));
            for (row, &d) in acc.iter().zip(t.dst.iter()) {
                if !d.is_null() {
                    let y = _mm512_max_ps(_mm512_add_ps(row[j], bv), zero);
                    _mm512_mask_storeu_ps(d.add(j * 16), masks[j], y);
                }
            }
        }
    }

    // ---------------------------------------------------------------- AVX-512 VNNI

    /// Rows per VNNI microkernel tile: 6 rows x 4 zmm = 24 accumulators, 4 `B`
    /// registers and one broadcast `A` register of the 32.
    const MR_VNNI: usize = 6;

    /// One 64-column panel on `m` rows, `K` in blocks of [`KC`] quads.
    ///
    /// # Safety
    /// AVX-512 F/BW/VNNI present; `a` readable for `m` rows of `kq_used * 4` bytes at
    /// stride `lda`; `b` one panel of at least `kq_used` quads; `c` writable for `m`
    /// rows of `cols <= 64` values at stride `ldc`.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn vnni_panel(
        a: *const u8,
        lda: usize,
        m: usize,
        b: *const i8,
        kq_used: usize,
        c: *mut i32,
        ldc: usize,
        cols: usize,
        fused: Option<FusedAt<'_>>,
    ) {
        let mut masks = [0u16; 4];
        for (g, mask) in masks.iter_mut().enumerate() {
            let valid = cols.saturating_sub(g * 16).min(16);
            *mask = ((1u32 << valid) - 1) as u16;
        }
        let mut kb = 0;
        while kb < kq_used {
            let kc = KC.min(kq_used - kb);
            let acc = kb > 0;
            // The last `K` block applies the epilogue from the registers, if fused.
            let last = if kb + kc == kq_used { fused } else { None };
            let mut r = 0;
            while r < m {
                let mr = MR_VNNI.min(m - r);
                // The first row block of a `K` block prefetches the next `K` block of
                // the panel (cold: a network's weights outgrow the L2 cache).
                let pf = r == 0 && kb + kc < kq_used;
                let ap = a.add(r * lda + kb * 4);
                let bp = b.add(kb * 256);
                let cp = c.add(r * ldc);
                let f = last.map(|f| FusedAt {
                    row: f.row + r,
                    ..f
                });
                match mr {
                    6 => vnni_tile::<6>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                    5 => vnni_tile::<5>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                    4 => vnni_tile::<4>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                    3 => vnni_tile::<3>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                    2 => vnni_tile::<2>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                    _ => vnni_tile::<1>(ap, lda, bp, kc, cp, ldc, masks, acc, pf, f),
                }
                r += mr;
            }
            kb += kc;
        }
    }

    /// `MR` rows x 64 columns over `kc` quads, starting from the partial sums in `C`
    /// when `accumulate`; stores the sums into `C`, or with `fused` applies its
    /// epilogue to them (rows `fused.row..`, columns `fused.col..`) instead.
    ///
    /// # Safety
    /// As [`vnni_panel`], for `MR` rows and `kc` quads; with `fused`, as
    /// [`Fused::apply`] for those rows and the unmasked columns.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn vnni_tile<const MR: usize>(
        a: *const u8,
        lda: usize,
        b: *const i8,
        kc: usize,
        c: *mut i32,
        ldc: usize,
        masks: [u16; 4],
        accumulate: bool,
        prefetch: bool,
        fused: Option<FusedAt<'_>>,
    ) {
        let mut acc = [[_mm512_setzero_si512(); 4]; MR];
        for q in 0..kc {
            let bq = b.add(q * 256);
            if prefetch {
                // One K block (KC quads) ahead; a hint, it cannot fault.
                let ahead = bq.wrapping_add(KC * 256);
                for line in 0..4 {
                    _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(line * 64));
                }
            }
            let b0 = _mm512_load_si512(bq as *const __m512i);
            let b1 = _mm512_load_si512(bq.add(64) as *const __m512i);
            let b2 = _mm512_load_si512(bq.add(128) as *const __m512i);
            let b3 = _mm512_load_si512(bq.add(192) as *const __m512i);
            for (r, row) in acc.iter_mut().enumerate() {
                let av = (a.add(r * lda + q * 4) as *const i32).read_unaligned();
                let av = _mm512_set1_epi32(av);
                row[0] = _mm512_dpbusd_epi32(row[0], av, b0);
                row[1] = _mm512_dpbusd_epi32(row[1], av, b1);
                row[2] = _mm512_dpbusd_epi32(row[2], av, b2);
                row[3] = _mm512_dpbusd_epi32(row[3], av, b3);
            }
        }
        for (r, row) in acc.iter().enumerate() {
            let at = fused.map(|f| (f, f.fused.out_row(f.row + r)));
            for (g, (&v, &mask)) in row.iter().zip(&masks).enumerate() {
                let p = c.add(r * ldc + g * 16);
                let v = if accumulate {
                    _mm512_add_epi32(v, _mm512_maskz_loadu_epi32(mask, p))
                } else {
                    v
                };
                match at {
                    None => _mm512_mask_storeu_epi32(p, mask, v),
                    Some((f, Some(at))) => {
                        let col = f.col + g * 16;
                        fused16(f.fused, at + col, col, mask, v);
                    }
                    // A row the layer drops (the padding between windows).
                    Some((_, None)) => {}
                }
            }
        }
    }

    // ---------------------------------------------------------------- AVX2

    /// Rows per AVX2 tile (x 8 columns: 12 accumulators of 4 columns x 2 partial sums).
    const MR_AVX2: usize = 6;

    /// One 64-column panel on `m` rows with AVX2.
    ///
    /// # Safety
    /// As [`vnni_panel`], with AVX2 present instead.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn avx2_panel(
        a: *const u8,
        lda: usize,
        m: usize,
        b: *const i8,
        kq_used: usize,
        c: *mut i32,
        ldc: usize,
        cols: usize,
    ) {
        let mut kb = 0;
        while kb < kq_used {
            let kc = KC.min(kq_used - kb);
            let acc = kb > 0;
            let mut j = 0;
            while j < cols {
                let nc = (cols - j).min(8);
                let mut r = 0;
                while r < m {
                    let mr = MR_AVX2.min(m - r);
                    let ap = a.add(r * lda + kb * 4);
                    let bp = b.add(kb * 256 + j * 4);
                    let cp = c.add(r * ldc + j);
                    match mr {
                        6 => avx2_tile::<6>(ap, lda, bp, kc, cp, ldc, nc, acc),
                        5 => avx2_tile::<5>(ap, lda, bp, kc, cp, ldc, nc, acc),
                        4 => avx2_tile::<4>(ap, lda, bp, kc, cp, ldc, nc, acc),
                        3 => avx2_tile::<3>(ap, lda, bp, kc, cp, ldc, nc, acc),
                        2 => avx2_tile::<2>(ap, lda, bp, kc, cp, ldc, nc, acc),
                        _ => avx2_tile::<1>(ap, lda, bp, kc, cp, ldc, nc, acc),
                    }
                    r += mr;
                }
                j += 8;
            }
            kb += kc;
        }
    }

    /// `MR` rows x 8 columns over `kc` quads. Each accumulator holds 4 columns x 2
    /// partial sums (`k` pairs 0-1 and 2-3 of every quad, from `vpmaddwd` on `u8` and
    /// `s8` widened to `i16`: `|a0 b0 + a1 b1| <= 2 * 255 * 128`, exact); the pairs are
    /// added at the end.
    ///
    /// # Safety
    /// As [`vnni_panel`], for `MR` rows, `kc` quads and `nc <= 8` columns.
    #[target_feature(enable = "avx2")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    unsafe fn avx2_tile<const MR: usize>(
        a: *const u8,
        lda: usize,
        b: *const i8,
        kc: usize,
        c: *mut i32,
        ldc: usize,
        nc: usize,
        accumulate: bool,
    ) {
        // Bytes 0..4 of each 128-bit lane to i16 lanes a0 a1 a2 a3 a0 a1 a2 a3.
        let spread = _mm256_setr_epi8(
            0, -128, 1, -128, 2, -128, 3, -128, 0, -128, 1, -128, 2, -128, 3, -128, 0, -128, 1,
            -128, 2, -128, 3, -128, 0, -128, 1, -128, 2, -128, 3, -128,
        );
        let mut acc = [[_mm256_setzero_si256(); 2]; MR];
        for q in 0..kc {
            let bq = b.add(q * 256);
            let b0 = _mm256_cvtepi8_epi16(_mm_loadu_si128(bq as *const __m128i));
            let b1 = _mm256_cvtepi8_epi16(_mm_loadu_si128(bq.add(16) as *const __m128i));
            for (r, row) in acc.iter_mut().enumerate() {
                let av = (a.add(r * lda + q * 4) as *const i32).read_unaligned();
                let av = _mm256_shuffle_epi8(_mm256_set1_epi32(av), spread);
                row[0] = _mm256_add_epi32(row[0], _mm256_madd_epi16(av, b0));
                row[1] = _mm256_add_epi32(row[1], _mm256_madd_epi16(av, b1));
            }
        }
        for (r, row) in acc.iter().enumerate() {
            // [c0 c1 c4 c5 | c2 c3 c6 c7] -> [c0 .. c7].
            let v = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_hadd_epi32(row[0], row[1]));
            let p = c.add(r * ldc);
            if nc == 8 {
                let v = if accumulate {
                    _mm256_add_epi32(v, _mm256_loadu_si256(p as *const __m256i))
                } else {
                    v
                };
                _mm256_storeu_si256(p as *mut __m256i, v);
            } else {
                let mut tmp = [0i32; 8];
                _mm256_storeu_si256(tmp.as_mut_ptr() as *mut __m256i, v);
                for (j, &t) in tmp.iter().enumerate().take(nc) {
                    let d = p.add(j);
                    *d = if accumulate { *d + t } else { t };
                }
            }
        }
    }

    // ---------------------------------------------------------------- AMX

    /// The 64-byte tile configuration of `ldtilecfg` (palette 1).
    #[repr(C, align(64))]
    struct TileCfg {
        palette: u8,
        start_row: u8,
        reserved: [u8; 14],
        colsb: [u16; 16],
        rows: [u8; 16],
    }

    impl TileCfg {
        /// tmm0, tmm1 (`C`, columns 0-15 and 16-31) and tmm4 (`A`) of `r0` rows; tmm2,
        /// tmm3 and tmm5 the same for the next `r1` rows (unused when 0); tmm6 and
        /// tmm7 (`B`) of 16 quads; every row 64 bytes.
        fn new(r0: u8, r1: u8) -> Self {
            let mut cfg = TileCfg {
                palette: 1,
                start_row: 0,
                reserved: [0; 14],
                colsb: [0; 16],
                rows: [0; 16],
            };
            for (t, rows) in [(0, r0), (1, r0), (4, r0), (2, r1), (3, r1), (5, r1)] {
                if rows > 0 {
                    cfg.rows[t] = rows;
                    cfg.colsb[t] = 64;
                }
            }
            for t in [6, 7] {
                cfg.rows[t] = 16;
                cfg.colsb[t] = 64;
            }
            cfg
        }
    }

    /// Every row block (32 rows, then the tail) x every 32-column half of `panels`.
    ///
    /// # Safety
    /// AMX-TILE/INT8 present and permitted; `a` readable for `m` rows of
    /// `b.kq_pad * 4` bytes at stride `lda`; `c` writable for `m` rows of `b.n` at
    /// stride `ldc`.
    #[allow(clippy::too_many_arguments)]
    unsafe fn amx_panels(
        a: *const u8,
        lda: usize,
        m: usize,
        b: &PackedB,
        panels: Range<usize>,
        c: *mut i32,
        ldc: usize,
        fused: Option<(&Fused, usize)>,
    ) {
        let full = m / 32;
        let tail = m % 32;
        let mut blocks: [(usize, usize, u8, u8); 2] = [(0, 0, 0, 0); 2];
        let mut nb = 0;
        if full > 0 {
            blocks[nb] = (0, full, 16, 16);
            nb += 1;
        }
        if tail > 0 {
            let (r0, r1) = if tail > 16 {
                (16, tail - 16)
            } else {
                (tail, 0)
            };
            blocks[nb] = (full, full + 1, r0 as u8, r1 as u8);
            nb += 1;
        }
        let mut scratch = [0i32; 32 * 32];
        let avx512 = has_avx512f();
        for &(rb0, rb1, r0, r1) in &blocks[..nb] {
            let cfg = TileCfg::new(r0, r1);
            // SAFETY: the CPU has AMX and the process may use it (caller); `cfg` is a
            // valid palette-1 configuration (rows <= 16, colsb <= 64).
            asm!("ldtilecfg [{}]", in(reg) &cfg as *const TileCfg, options(nostack, readonly));
            let rows_here = usize::from(r0) + usize::from(r1);
            for rb in rb0..rb1 {
                for p in panels.clone() {
                    let panel = b.panel(p).as_ptr() as *const i8;
                    for half in 0..2 {
                        let col0 = p * NR + half * 32;
                        if col0 >= b.n {
                            break;
                        }
                        let ap = a.add(rb * 32 * lda);
                        // The first row block meets the panel cold (the weights of a
                        // whole network outgrow the L2 cache): prefetch ahead of it.
                        let prefetch = rb == 0 && half == 0;
                        amx_block(
                            ap,
                            lda,
                            r1 > 0,
                            panel.add(half * 128),
                            b.kq_pad / 16,
                            prefetch,
                            &mut scratch,
                        );
                        let ncols = (b.n - col0).min(32);
                        match fused {
                            Some((f, row0)) if ncols == 32 && avx512 => {
                                for r in 0..rows_here {
                                    if let Some(at) = f.out_row(row0 + rb * 32 + r) {
                                        fused32(f, at + col0, col0, scratch.as_ptr().add(r * 32));
                                    }
                                }
                            }
                            Some((f, row0)) => {
                                for (r, acc) in scratch.chunks_exact(32).take(rows_here).enumerate()
                                {
                                    f.apply(row0 + rb * 32 + r, col0, &acc[..ncols]);
                                }
                            }
                            None => {
                                for (r, acc) in scratch.chunks_exact(32).take(rows_here).enumerate()
                                {
                                    let dst = c.add((rb * 32 + r) * ldc + col0);
                                    std::ptr::copy_nonoverlapping(acc.as_ptr(), dst, ncols);
                                }
                            }
                        }
                    }
                }
            }
        }
        // SAFETY: releases the tile state configured above.
        asm!("tilerelease", options(nostack, nomem));
    }

    /// [`Fused::apply`] on 32 values at `acc` into `out` element `at` onwards (the
    /// epilogue's columns `col0..col0 + 32`), inlined into the AMX kernel.
    ///
    /// # Safety
    /// AVX-512F present; as [`Fused::apply`] for those 32 columns; `acc` readable for 32.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn fused32(f: &Fused, at: usize, col0: usize, acc: *const i32) {
        for h in [0usize, 16] {
            let a = _mm512_loadu_si512(acc.add(h) as *const __m512i);
            fused16(f, at + h, col0 + h, 0xffff, a);
        }
    }

    /// [`Fused::apply`] on the lanes of `acc` that `mask` selects, the epilogue's columns
    /// `col0..col0 + 16`, into `out` element `at` onwards: the same operations as
    /// [`requantise_avx512`] and [`dequantise_avx512`], so the same bits. Lanes outside
    /// `mask` are neither read from the epilogue's vectors nor written.
    ///
    /// # Safety
    /// AVX-512F present; as [`Fused::apply`] for the selected columns.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn fused16(f: &Fused, at: usize, col0: usize, mask: __mmask16, acc: __m512i) {
        let c = _mm512_maskz_loadu_epi32(mask, f.comp.add(col0));
        let x = _mm512_cvtepi32_ps(_mm512_sub_epi32(acc, c));
        let y = _mm512_add_ps(
            _mm512_mul_ps(x, _mm512_maskz_loadu_ps(mask, f.mult.add(col0))),
            _mm512_maskz_loadu_ps(mask, f.add.add(col0)),
        );
        let zero = _mm512_setzero_ps();
        match f.out {
            FusedOut::U8(p) => {
                let y = _mm512_min_ps(_mm512_max_ps(y, zero), _mm512_set1_ps(255.0));
                let q = _mm512_cvttps_epi32(_mm512_add_ps(y, _mm512_set1_ps(0.5)));
                _mm512_mask_cvtepi32_storeu_epi8(p.add(at) as *mut i8, mask, q);
            }
            FusedOut::F32(p) => _mm512_mask_storeu_ps(p.add(at), mask, _mm512_max_ps(y, zero)),
        }
    }

    /// `k` blocks (of 64) that [`amx_block`] prefetches ahead.
    const PREFETCH_KB: usize = 2;

    /// Ask for the 4 KiB of packed weights at `p` (one `k` block of a panel) in L1.
    /// Prefetches never fault, so `p` may lie past the panel's end.
    #[inline]
    fn prefetch_block(p: *const i8) {
        for line in 0..64 {
            // SAFETY: a prefetch is a hint: it reads nothing architecturally and cannot
            // fault on any address; SSE is part of the x86-64 baseline.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(line * 64)) };
        }
    }

    /// `C` tiles of one row block (16 rows + optionally 16 more) x 32 columns, over
    /// `kblocks` blocks of 64 `k`, stored into `scratch` (`[32][32]`).
    ///
    /// # Safety
    /// Tiles configured by [`TileCfg::new`] with `r1 > 0` iff `two`; `a` readable for
    /// the configured rows of `kblocks * 64` bytes at stride `lda`; `b` a panel column
    /// offset with `kblocks * 16` quads of 256 bytes.
    #[inline]
    unsafe fn amx_block(
        a: *const u8,
        lda: usize,
        two: bool,
        b: *const i8,
        kblocks: usize,
        prefetch: bool,
        scratch: &mut [i32; 32 * 32],
    ) {
        let ldb = 256usize;
        let s = scratch.as_mut_ptr();
        let lds = 128usize;
        if two {
            asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                options(nostack, nomem)
            );
            for kb in 0..kblocks {
                let ap = a.add(kb * 64);
                let bp = b.add(kb * 16 * 256);
                if prefetch {
                    prefetch_block(b.wrapping_add((kb + PREFETCH_KB) * 16 * 256));
                }
                asm!(
                    "tileloadd tmm4, [{a0} + {lda} * 1]",
                    "tileloadd tmm5, [{a1} + {lda} * 1]",
                    "tileloadd tmm6, [{b0} + {ldb} * 1]",
                    "tileloadd tmm7, [{b1} + {ldb} * 1]",
                    "tdpbusd tmm0, tmm4, tmm6",
                    "tdpbusd tmm1, tmm4, tmm7",
                    "tdpbusd tmm2, tmm5, tmm6",
                    "tdpbusd tmm3, tmm5, tmm7",
                    a0 = in(reg) ap,
                    a1 = in(reg) ap.add(16 * lda),
                    lda = in(reg) lda,
                    b0 = in(reg) bp,
                    b1 = in(reg) bp.add(64),
                    ldb = in(reg) ldb,
                    options(nostack, readonly),
                );
            }
            asm!(
                "tilestored [{s0} + {lds} * 1], tmm0",
                "tilestored [{s1} + {lds} * 1], tmm1",
                "tilestored [{s2} + {lds} * 1], tmm2",
                "tilestored [{s3} + {lds} * 1], tmm3",
                s0 = in(reg) s,
                s1 = in(reg) s.add(16),
                s2 = in(reg) s.add(16 * 32),
                s3 = in(reg) s.add(16 * 32 + 16),
                lds = in(reg) lds,
                options(nostack),
            );
        } else {
            asm!("tilezero tmm0", "tilezero tmm1", options(nostack, nomem));
            for kb in 0..kblocks {
                let ap = a.add(kb * 64);
                let bp = b.add(kb * 16 * 256);
                if prefetch {
                    prefetch_block(b.wrapping_add((kb + PREFETCH_KB) * 16 * 256));
                }
                asm!(
                    "tileloadd tmm4, [{a0} + {lda} * 1]",
                    "tileloadd tmm6, [{b0} + {ldb} * 1]",
                    "tileloadd tmm7, [{b1} + {ldb} * 1]",
                    "tdpbusd tmm0, tmm4, tmm6",
                    "tdpbusd tmm1, tmm4, tmm7",
                    a0 = in(reg) ap,
                    lda = in(reg) lda,
                    b0 = in(reg) bp,
                    b1 = in(reg) bp.add(64),
                    ldb = in(reg) ldb,
                    options(nostack, readonly),
                );
            }
            asm!(
                "tilestored [{s0} + {lds} * 1], tmm0",
                "tilestored [{s1} + {lds} * 1], tmm1",
                s0 = in(reg) s,
                s1 = in(reg) s.add(16),
                lds = in(reg) lds,
                options(nostack),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn lcg(seed: &mut u64) -> u64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *seed >> 33
    }

    fn naive(a: &[u8], m: usize, lda: usize, w: &[i8], kdim: usize, n: usize) -> Vec<i32> {
        let mut c = vec![0i32; m * n];
        for r in 0..m {
            for j in 0..n {
                c[r * n + j] = (0..kdim)
                    .map(|k| i32::from(a[r * lda + k]) * i32::from(w[k * n + j]))
                    .sum();
            }
        }
        c
    }

    #[test]
    fn every_kernel_equals_naive() {
        let mut seed = 7u64;
        for &(m, kdim, n, lda, slack) in &[
            (1, 1, 1, 1, 0),
            (5, 14, 70, 4, 0),
            (13, 130, 64, 130, 64),
            (40, 77, 129, 9, 3),
            (33, 256, 200, 512, 0),
        ] {
            let alen = (m - 1) * lda + kdim + slack;
            let a: Vec<u8> = (0..alen).map(|_| lcg(&mut seed) as u8).collect();
            let w: Vec<i8> = (0..kdim * n).map(|_| lcg(&mut seed) as u8 as i8).collect();
            let b = PackedB::new(&w, kdim, n).unwrap();
            let want = naive(&a, m, lda, &w, kdim, n);
            for k in Kernel::available() {
                let mut c = vec![0i32; m * n];
                qgemm(k, &a, m, lda, &b, &mut c, None).unwrap();
                assert_eq!(c, want, "{k} m {m} kdim {kdim} n {n}");
            }
        }
    }

    #[test]
    fn names_round_trip_and_detect_is_available() {
        for k in Kernel::ALL {
            assert_eq!(Kernel::from_name(k.name()), Some(k));
        }
        assert!(Kernel::detect().is_available());
        assert_eq!(Kernel::available().last(), Some(&Kernel::Portable));
        assert!(Kernel::Portable.require().is_ok());
    }

    #[test]
    fn simd_epilogues_equal_the_scalar_formula() {
        let mut seed = 3u64;
        let n = 37;
        let acc: Vec<i32> = (0..n).map(|_| lcg(&mut seed) as i32 - (1 << 30)).collect();
        let comp: Vec<i32> = (0..n).map(|_| (lcg(&mut seed) % 100_000) as i32).collect();
        let mult: Vec<f32> = (0..n)
            .map(|_| (lcg(&mut seed) % 1000) as f32 * 1e-9)
            .collect();
        let add: Vec<f32> = (0..n)
            .map(|_| (lcg(&mut seed) % 300) as f32 - 100.0)
            .collect();
        let mut q = vec![0u8; n];
        let mut f = vec![0f32; n];
        requantise_u8(&acc, &comp, &mult, &add, &mut q);
        dequantise_relu(&acc, &comp, &mult, &add, &mut f);
        for j in 0..n {
            let y = (acc[j] - comp[j]) as f32 * mult[j] + add[j];
            assert_eq!(q[j], (y.clamp(0.0, 255.0) + 0.5) as u8, "{j}");
            assert_eq!(f[j].to_bits(), y.max(0.0).to_bits(), "{j}");
        }
    }

    #[test]
    fn split_covers_the_range() {
        let parts: Vec<_> = split(3..10, 3).collect();
        assert_eq!(parts, vec![3..5, 5..7, 7..10]);
        let parts: Vec<_> = split(0..2, 5).collect();
        assert_eq!(parts, vec![0..1, 1..2]);
    }
}
