//! Riemann–Liouville fractional operators on a uniform grid tₙ = n·h, lower terminal 0, zero pre-history
//! (paper Definition 1, Eq. 1), as streaming operators: push fₙ, read the value at tₙ.
//!
//! Order α ∈ (−1, 1]: α > 0 is the derivative D^α, α < 0 the integral I^(−α) = D^α, α = 0 the identity. Both methods
//! use the Grünwald–Letnikov (GL) sum
//!
//! ```text
//!   D^α f(tₙ) ≈ h^(−α) Σ_{j=0..n} w_j f(t_{n−j}),   w₀ = 1,  w_j = w_{j−1} (1 − (α + 1)/j),
//! ```
//!
//! which is first-order accurate for smooth f (error O(h) at fixed t > 0).
//!
//! * [`Method::Exact`]: the full-memory sum, O(n) work at step n. The reference.
//! * [`Method::Fast`]: the most recent `J` lags with exact weights, and the rest of the kernel by a sum of
//!   exponentials, so work and memory per step are O(1). The weights have the exact integral representation
//!   (Beta function, u = e^(−σ))
//!
//!   ```text
//!     w_j = −(sin πα / π) ∫₀^∞ e^(−jσ) e^(ασ) (1 − e^(−σ))^α dσ,   j ≥ 1,
//!   ```
//!
//!   and the trapezoidal rule in x = ln σ turns it into Σ_k c_k e^(−λ_k j), exponentially accurate in the node
//!   spacing (Beylkin–Monzón; the same idea as Jiang et al. 2017 and Baffet–Hesthaven 2017). The nodes with
//!   σ·max_len < 1, where e^(−σj) is a low-degree polynomial in σ for every lag j of the run, are not kept one by one:
//!   an 8-point Gauss rule of their discrete measure replaces them (exact to degree 15 in σ). Each mode updates
//!   recursively, V_k ← e^(−λ_k) V_k + c_k e^(−λ_k J) f_{n−J}. With J = 8 and node spacing 0.3 the tail weights match
//!   the exact ones to a few 1e-12 relative with 48 modes for the paper's 20 000-step run (56 for 2e5 steps, 64 for
//!   2e6; tested). A pair of signals with one kernel ([`FracPair`]) is advanced in one pass over the kernel (AVX
//!   where the CPU has it: the same operations in the same order, so the same bits), in two halves: `advance` sums
//!   everything the earlier samples give before the new ones exist, `finish` adds h^(−α)fₙ, so only one product and
//!   one sum of the operator are on the controller's chain.

use std::sync::Arc;

/// How a fractional operator is discretised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// O(1) per step: exact recent weights plus a sum of exponentials.
    #[default]
    Fast,
    /// Full-memory Grünwald–Letnikov: O(n) at step n.
    Exact,
}

/// GL weights w₀..w_{len−1} of order α.
pub fn gl_weights(alpha: f64, len: usize) -> Vec<f64> {
    let mut w = Vec::with_capacity(len);
    let mut prev = 1.0;
    for j in 0..len {
        if j > 0 {
            prev *= 1.0 - (alpha + 1.0) / j as f64;
        }
        w.push(prev);
    }
    w
}

/// Dot product with eight independent accumulators, in two groups of four lanes that map onto SIMD registers.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            lo[k] += x[k] * y[k];
        }
        for k in 0..4 {
            hi[k] += x[k + 4] * y[k + 4];
        }
    }
    reduce(lo, hi) + tail
}

/// (lo + hi) summed pairwise.
#[inline(always)]
fn reduce(lo: [f64; 4], hi: [f64; 4]) -> f64 {
    let s = [lo[0] + hi[0], lo[1] + hi[1], lo[2] + hi[2], lo[3] + hi[3]];
    (s[0] + s[2]) + (s[1] + s[3])
}

/// Advances every mode by one step with inflow `x` and returns their sum. The AVX version below performs the same
/// IEEE operations (no FMA) on the same lanes in the same order, so the two give bit-identical results (tested).
#[inline(always)]
fn update_and_sum(modes: &mut [f64], decay: &[f64], inflow: &[f64], x: f64) -> f64 {
    for ((v, a), b) in modes.iter_mut().zip(decay).zip(inflow) {
        *v = a * *v + b * x;
    }
    sum(modes)
}

/// AVX version of [`update_and_sum`]: the same IEEE operations on the same lanes, in the same order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn update_and_sum_avx(modes: &mut [f64], decay: &[f64], inflow: &[f64], x: f64) -> f64 {
    use std::arch::x86_64::*;
    let n = modes.len().min(decay.len()).min(inflow.len());
    let n8 = n / 8 * 8;
    let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let xv = _mm256_set1_pd(x);
    let mut i = 0;
    while i < n8 {
        // SAFETY: i + 8 ≤ n8 ≤ the length of each slice, so every 4-lane load and store is in bounds.
        unsafe {
            let v0 = _mm256_add_pd(
                _mm256_mul_pd(_mm256_loadu_pd(decay.as_ptr().add(i)), _mm256_loadu_pd(modes.as_ptr().add(i))),
                _mm256_mul_pd(_mm256_loadu_pd(inflow.as_ptr().add(i)), xv),
            );
            let v1 = _mm256_add_pd(
                _mm256_mul_pd(_mm256_loadu_pd(decay.as_ptr().add(i + 4)), _mm256_loadu_pd(modes.as_ptr().add(i + 4))),
                _mm256_mul_pd(_mm256_loadu_pd(inflow.as_ptr().add(i + 4)), xv),
            );
            _mm256_storeu_pd(modes.as_mut_ptr().add(i), v0);
            _mm256_storeu_pd(modes.as_mut_ptr().add(i + 4), v1);
            lo = _mm256_add_pd(lo, v0);
            hi = _mm256_add_pd(hi, v1);
        }
        i += 8;
    }
    for k in n8..n {
        modes[k] = decay[k] * modes[k] + inflow[k] * x;
    }
    let rest: f64 = modes[n8..n].iter().sum();
    reduce(lanes(lo), lanes(hi)) + rest
}

/// AVX version of [`dot`]: the same IEEE operations on the same lanes, in the same order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn dot_avx(a: &[f64], b: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len());
    let n8 = n / 8 * 8;
    let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let mut i = 0;
    while i < n8 {
        // SAFETY: i + 8 ≤ n8 ≤ both lengths, so every 4-lane load is in bounds.
        unsafe {
            lo = _mm256_add_pd(
                lo,
                _mm256_mul_pd(_mm256_loadu_pd(a.as_ptr().add(i)), _mm256_loadu_pd(b.as_ptr().add(i))),
            );
            hi = _mm256_add_pd(
                hi,
                _mm256_mul_pd(_mm256_loadu_pd(a.as_ptr().add(i + 4)), _mm256_loadu_pd(b.as_ptr().add(i + 4))),
            );
        }
        i += 8;
    }
    let tail: f64 = a[n8..n].iter().zip(&b[n8..n]).map(|(x, y)| x * y).sum();
    reduce(lanes(lo), lanes(hi)) + tail
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn lanes(v: std::arch::x86_64::__m256d) -> [f64; 4] {
    let mut out = [0.0f64; 4];
    // SAFETY: `out` has room for exactly four f64.
    unsafe { std::arch::x86_64::_mm256_storeu_pd(out.as_mut_ptr(), v) };
    out
}

/// Whether the AVX versions may run on this CPU (std caches the detection).
#[inline]
fn has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dot`, on AVX where available.
#[inline]
fn dot_dispatch(avx: bool, a: &[f64], b: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: `avx` is true only when the CPU supports AVX (checked by `has_avx`).
        return unsafe { dot_avx(a, b) };
    }
    let _ = avx;
    dot(a, b)
}

/// `update_and_sum`, on AVX where available.
#[inline]
fn update_and_sum_dispatch(avx: bool, modes: &mut [f64], decay: &[f64], inflow: &[f64], x: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: `avx` is true only when the CPU supports AVX (checked by `has_avx`).
        return unsafe { update_and_sum_avx(modes, decay, inflow, x) };
    }
    let _ = avx;
    update_and_sum(modes, decay, inflow, x)
}

/// Sum with eight independent accumulators (vectorisable, fixed association order).
#[inline(always)]
fn sum(a: &[f64]) -> f64 {
    let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
    let chunks = a.chunks_exact(8);
    let rest: f64 = chunks.remainder().iter().sum();
    for x in chunks {
        for k in 0..4 {
            lo[k] += x[k];
        }
        for k in 0..4 {
            hi[k] += x[k + 4];
        }
    }
    reduce(lo, hi) + rest
}

/// Full-memory GL: keeps every sample. Weights are stored reversed so the sum is one contiguous dot product.
#[derive(Debug, Clone)]
pub struct ExactGl {
    alpha: f64,
    avx: bool,
    scale: f64,
    /// `rev[i] = w_{cap−1−i}`.
    rev: Arc<Vec<f64>>,
    hist: Vec<f64>,
}

impl ExactGl {
    /// An operator of order α for at most `capacity` samples at step `h`.
    pub fn new(alpha: f64, h: f64, capacity: usize) -> Self {
        let mut w = gl_weights(alpha, capacity.max(1));
        w.reverse();
        Self {
            alpha,
            avx: has_avx(),
            scale: libm::pow(h, -alpha),
            rev: Arc::new(w),
            hist: Vec::with_capacity(capacity.max(1)),
        }
    }

    /// Pushes fₙ and returns the GL approximation of D^α f(tₙ).
    pub fn push(&mut self, x: f64) -> f64 {
        if self.hist.len() == self.rev.len() {
            // Past the planned capacity: extend the weights (rare; keeps the operator correct for any length).
            let mut w = gl_weights(self.alpha, 2 * self.rev.len());
            w.reverse();
            self.rev = Arc::new(w);
        }
        self.hist.push(x);
        let n = self.hist.len();
        let cap = self.rev.len();
        self.scale * dot_dispatch(self.avx, &self.rev[cap - n..], &self.hist)
    }
}

/// A compressed GL kernel: exact recent weights and the exponential modes of the tail. Shared between joints.
#[derive(Debug, Clone)]
pub struct FastKernel {
    /// The order α.
    pub alpha: f64,
    scale: f64,
    /// w₀..w_{J−1}.
    recent: [f64; FAST_WINDOW],
    /// e^(−λ_k).
    decay: Vec<f64>,
    /// c_k e^(−λ_k J).
    inflow: Vec<f64>,
    avx: bool,
}

/// Number of lags with exact weights in the fast method. Small, because one more exponential mode (a node at
/// larger σ) costs less than the lags it replaces; eight is one SIMD-friendly chunk.
pub const FAST_WINDOW: usize = 8;

/// Quadrature settings of the fast kernel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// Node spacing of the trapezoidal rule in x = ln σ.
    pub spacing: f64,
    /// Trapezoid nodes with σ·max_len below this are not kept one by one but compressed into `gauss` modes.
    pub lump: f64,
    /// The largest node is σ = upper / J (e^(−upper) is negligible).
    pub upper: f64,
    /// Number of Gauss nodes that replace the trapezoid nodes below `lump / max_len`.
    pub gauss: usize,
}

impl Default for Tuning {
    /// Every tail weight within a few 1e-12 relative of the recursive GL weight for runs of 2e4 to 2e5 steps, and
    /// within 5e-11 up to 2e6 (where the recursion's own round-off dominates): tested. The trapezoid error in
    /// x = ln σ grows with the order (the weights' integrand e^((1+α)x) is steeper): a spacing per order, 0.375 for
    /// α ≤ −0.8, would save one SIMD chunk of eight modes in I^0.9 but doubles the fast–exact difference of the
    /// closed loop, so one spacing serves every order. The compressed nodes have σ·j ≤ 1 for every lag j of the run,
    /// where eight Gauss nodes (exact to degree 15 in σ) leave an error far below the trapezoid's. Compressing more
    /// (σ·max_len < 32 into 11 Gauss nodes: 40 modes at 2e4 steps, 48 at 2e5, 56 at 2e6) keeps every tail weight
    /// within 2.2e-12 (2e4), 5e-12 (2e5) and 4.1e-11 (2e6) and even narrows the fast–exact difference of the paper's
    /// 20 000-step closed loop, but over 200 000 steps (h = 0.1 ms) it moves q 20× and τ 500× further from exact
    /// (5e-13 and 3.7e-10 relative, against 2.5e-14 and 7e-13), so it is not the default.
    fn default() -> Self {
        Self { spacing: 0.3, lump: 1.0, upper: 40.0, gauss: 8 }
    }
}

/// The m-point Gauss rule of the discrete positive measure Σ wₖ δ(t − tₖ): nodes and weights that integrate every
/// polynomial of degree ≤ 2m − 1 exactly against it. The orthonormal polynomials come from the Stieltjes procedure
/// with full re-orthogonalisation (Lanczos on the diagonal matrix of the tₖ, stable for the m ≤ 10 used here), their
/// recurrence coefficients form the Jacobi matrix, and its eigen-decomposition gives the rule (Golub–Welsch).
fn discrete_gauss(t: &[f64], w: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    let m = m.min(n);
    let mass: f64 = w.iter().sum();
    let inner = |u: &[f64], v: &[f64]| -> f64 { (0..n).map(|i| w[i] * u[i] * v[i]).sum() };
    let mut basis: Vec<Vec<f64>> = vec![vec![1.0 / mass.sqrt(); n]];
    let (mut diag, mut off) = (Vec::with_capacity(m), Vec::with_capacity(m));
    for k in 0..m {
        let tq: Vec<f64> = (0..n).map(|i| t[i] * basis[k][i]).collect();
        diag.push(inner(&tq, &basis[k]));
        if k + 1 == m {
            break;
        }
        let mut r = tq;
        // Against every previous polynomial, not only the last two of the recurrence: keeps them orthogonal to
        // round-off for the few m used here.
        for q in &basis {
            let proj = inner(&r, q);
            for i in 0..n {
                r[i] -= proj * q[i];
            }
        }
        let beta = inner(&r, &r).sqrt();
        off.push(beta);
        basis.push(r.into_iter().map(|x| x / beta).collect());
    }
    let mut jac = nalgebra::DMatrix::<f64>::zeros(m, m);
    for k in 0..m {
        jac[(k, k)] = diag[k];
        if k + 1 < m {
            jac[(k, k + 1)] = off[k];
            jac[(k + 1, k)] = off[k];
        }
    }
    let eig = jac.symmetric_eigen();
    let nodes = eig.eigenvalues.iter().copied().collect();
    let weights = (0..m).map(|i| mass * eig.eigenvectors[(0, i)] * eig.eigenvectors[(0, i)]).collect();
    (nodes, weights)
}

impl FastKernel {
    /// Builds the kernel of order α at step h for runs of up to `max_len` samples.
    pub fn new(alpha: f64, h: f64, max_len: usize) -> Self {
        Self::with_tuning(alpha, h, max_len, Tuning::default())
    }

    /// As [`FastKernel::new`] with explicit quadrature settings.
    pub fn with_tuning(alpha: f64, h: f64, max_len: usize, tuning: Tuning) -> Self {
        let window = FAST_WINDOW;
        let mut recent = [0.0; FAST_WINDOW];
        recent.copy_from_slice(&gl_weights(alpha, window));
        let (mut decay, mut inflow) = (Vec::new(), Vec::new());
        let pi = std::f64::consts::PI;
        // C = −sin(πα)/π; zero for integer α (then the tail weights vanish: α = 1 has w_j = 0 for j ≥ 2). The
        // pure-Rust libm makes the weights the same bits on every machine.
        let c = -libm::sin(pi * alpha) / pi;
        if c.abs() > 1e-300 {
            let g = |sigma: f64| c * libm::exp(alpha * sigma) * libm::pow(-libm::expm1(-sigma), alpha);
            // Upper end: e^(−Jσ) negligible. Below σ_split every lag of the run has σ·j ≤ lump.
            let sigma_hi = tuning.upper / window as f64;
            let sigma_split = tuning.lump / max_len.max(window) as f64;
            let dx = tuning.spacing;
            let x_hi = libm::log(sigma_hi);
            let n_nodes = ((x_hi - libm::log(sigma_split)) / dx).ceil() as i64;
            let x_lo = x_hi - n_nodes as f64 * dx;
            let jf = window as f64;
            let mut push = |lambda: f64, weight: f64| {
                decay.push(libm::exp(-lambda));
                inflow.push(weight * libm::exp(-lambda * jf));
            };
            for k in 0..=n_nodes {
                let lambda = libm::exp(x_lo + k as f64 * dx);
                push(lambda, dx * lambda * g(lambda));
            }
            // The trapezoid nodes below x_lo, continued to −∞: their terms decay like e^((1+α)x), so collect them
            // until they no longer change the total, then replace them by a Gauss rule of the same discrete
            // measure in λ (all weights share the sign of C).
            let (mut t, mut w) = (Vec::new(), Vec::new());
            let mut total = 0.0;
            for k in 1..=1_000_000i64 {
                let lambda = libm::exp(x_lo - k as f64 * dx);
                if lambda < 1e-13 * sigma_split {
                    // Here e^(−λj) = 1 to 1e-13 for every lag and g(σ) = C σ^α to 1e-18, so the rest of the nodes sum
                    // in closed form, a geometric series of ratio e^(−(1+α)dx), placed at λ = 0.
                    t.push(0.0);
                    w.push(dx * libm::pow(lambda, 1.0 + alpha) / -libm::expm1(-(1.0 + alpha) * dx));
                    break;
                }
                let term = dx * lambda * g(lambda);
                total += term;
                t.push(lambda / sigma_split);
                w.push(term / c);
                if term.abs() <= 1e-17 * total.abs() {
                    break;
                }
            }
            let (nodes, weights) = discrete_gauss(&t, &w, tuning.gauss);
            for (node, weight) in nodes.iter().zip(&weights) {
                push(node * sigma_split, c * weight);
            }
            // Padding to whole SIMD chunks: modes that decay to and stay at exactly 0, so the sum is unchanged.
            while decay.len() % 8 != 0 {
                decay.push(0.0);
                inflow.push(0.0);
            }
        }
        Self { alpha, scale: libm::pow(h, -alpha), recent, decay, inflow, avx: has_avx() }
    }

    /// The tail weight w_j (j ≥ J) that the modes represent: for tests.
    pub fn tail_weight(&self, j: usize) -> f64 {
        let extra = (j - FAST_WINDOW) as i32;
        self.decay.iter().zip(&self.inflow).map(|(a, b)| b * a.powi(extra)).sum()
    }

    /// Number of exponential modes (including the zero padding to whole SIMD chunks).
    pub fn modes(&self) -> usize {
        self.decay.len()
    }
}

const _: () = assert!(FAST_WINDOW == 8, "window_dot is written for one chunk of eight lags");

/// Σ_{0<k<J} w_k f_{n−k} over the ring buffer's newest-first slice at `head`, whose slot 0 (the sample not yet
/// known) enters as an exact zero: fixed sizes, so it inlines into a few SIMD instructions of the baseline target,
/// with the same association order everywhere.
#[inline(always)]
fn window_rest(recent: &[f64; FAST_WINDOW], buf: &[f64; 2 * FAST_WINDOW], head: usize) -> f64 {
    // head < J always; the mask lets the compiler drop the bounds checks.
    let h = head % FAST_WINDOW;
    let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
    for k in 0..4 {
        lo[k] = recent[k] * if k == 0 { 0.0 } else { buf[h + k] };
    }
    for k in 0..4 {
        hi[k] = recent[k + 4] * buf[h + k + 4];
    }
    reduce(lo, hi)
}

/// The streaming fast operator for one signal.
#[derive(Debug, Clone)]
pub struct FastGl {
    kernel: Arc<FastKernel>,
    /// Ring buffer of the last J samples, stored twice so that newest-first is one contiguous slice.
    buf: [f64; 2 * FAST_WINDOW],
    head: usize,
    count: usize,
    modes: Vec<f64>,
}

impl FastGl {
    pub fn new(kernel: Arc<FastKernel>) -> Self {
        let m = kernel.modes();
        Self { kernel, buf: [0.0; 2 * FAST_WINDOW], head: 0, count: 0, modes: vec![0.0; m] }
    }

    /// Pushes fₙ and returns the approximation of D^α f(tₙ): h^(−α)fₙ (w₀ = 1) plus the part of the sum that the
    /// samples before fₙ give, as [`FastGlPair`] computes them.
    #[inline]
    pub fn push(&mut self, x: f64) -> f64 {
        let j = FAST_WINDOW;
        self.head = if self.head == 0 { j - 1 } else { self.head - 1 };
        // The slot being reused holds f_{n−J}, the sample that leaves the exact window.
        let leaving = self.buf[self.head];
        self.count += 1;
        let k = &*self.kernel;
        let tail = if self.count > j {
            update_and_sum_dispatch(k.avx, &mut self.modes, &k.decay, &k.inflow, leaving)
        } else {
            0.0
        };
        let rest = k.scale * (window_rest(&k.recent, &self.buf, self.head) + tail);
        self.buf[self.head] = x;
        self.buf[self.head + j] = x;
        k.scale * x + rest
    }
}

/// Two streaming fast operators with one kernel, advanced together: the signal pair of a two-joint controller. The
/// same values, bit for bit, as two [`FastGl`] (tested), with one pass over the kernel per step.
///
/// The two signals are interleaved (index 2k + i holds signal i's value of mode or lag k, and the kernel's
/// coefficients are stored twice in a row), so one 4-lane register holds two modes or lags of both signals: the
/// update, the exact window and both reductions are a few AVX instructions per eight modes, with the lanes and the
/// association order of [`FastGl`] per signal.
///
/// A push is two halves. [`FastGlPair::advance`] does everything that does not depend on the new samples fₙ: the
/// modes take the sample leaving the window (f_{n−J}), and the window's lags 1 … J − 1 and the modes are summed into
/// `rest`. [`FastGlPair::finish`] then returns h^(−α)fₙ + rest (w₀ = 1): one product and one sum after fₙ is known,
/// so a controller that calls `advance` before it computes fₙ has the operator's whole sum off its chain.
#[derive(Debug, Clone)]
pub struct FastGlPair {
    kernel: Arc<FastKernel>,
    /// e^(−λ_k), each twice.
    decay: Vec<f64>,
    /// c_k e^(−λ_k J), each twice.
    inflow: Vec<f64>,
    /// w₀..w_{J−1}, each twice.
    recent: [f64; 2 * FAST_WINDOW],
    /// Interleaved ring buffer of the last J samples of both signals, stored twice so that newest-first is one
    /// contiguous slice from 2·head.
    buf: [f64; 4 * FAST_WINDOW],
    head: usize,
    count: usize,
    /// The modes of both signals, interleaved.
    modes: Vec<f64>,
    /// h^(−α) times what the samples before fₙ contribute to the step's sum, per signal (set by `advance`).
    rest: [f64; 2],
    avx: bool,
}

impl FastGlPair {
    pub fn new(kernel: Arc<FastKernel>) -> Self {
        let twice = |v: &[f64]| -> Vec<f64> { v.iter().flat_map(|&a| [a, a]).collect() };
        let mut recent = [0.0; 2 * FAST_WINDOW];
        for (k, w) in kernel.recent.iter().enumerate() {
            recent[2 * k] = *w;
            recent[2 * k + 1] = *w;
        }
        Self {
            decay: twice(&kernel.decay),
            inflow: twice(&kernel.inflow),
            recent,
            buf: [0.0; 4 * FAST_WINDOW],
            head: 0,
            count: 0,
            modes: vec![0.0; 2 * kernel.modes()],
            rest: [0.0; 2],
            avx: kernel.avx,
            kernel,
        }
    }

    /// Pushes the newest sample of each signal and returns the approximations of D^α at its time.
    #[inline(always)]
    pub fn push(&mut self, x: [f64; 2]) -> [f64; 2] {
        self.advance();
        self.finish(x)
    }

    /// The first half of a push, before the new samples are known (see the type's doc). Call it once per step,
    /// then [`FastGlPair::finish`] once.
    #[inline(always)]
    pub fn advance(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: `avx` is true only when the CPU supports AVX (checked by `has_avx`).
            unsafe { self.advance_avx() };
            return;
        }
        self.advance_plain();
    }

    /// The second half of a push: stores fₙ of both signals and returns h^(−α)fₙ + rest.
    #[inline(always)]
    pub fn finish(&mut self, x: [f64; 2]) -> [f64; 2] {
        let j = FAST_WINDOW;
        // head < J always; the mask lets the compiler drop the bounds checks.
        let h = self.head % j;
        for i in 0..2 {
            self.buf[2 * h + i] = x[i];
            self.buf[2 * (h + j) + i] = x[i];
        }
        let scale = self.kernel.scale;
        std::array::from_fn(|i| scale * x[i] + self.rest[i])
    }

    /// Moves the ring buffer on by one sample: returns the index of the newest sample's slot, which still holds the
    /// leaving ones.
    #[inline(always)]
    fn rotate(&mut self) -> usize {
        let j = FAST_WINDOW;
        self.head = if self.head == 0 { j - 1 } else { self.head - 1 };
        self.count += 1;
        // head < J always; the mask lets the compiler drop the bounds checks.
        self.head % j
    }

    /// The portable push: per signal, the operations of [`FastGl::push`].
    #[cfg(test)]
    fn push_plain(&mut self, x: [f64; 2]) -> [f64; 2] {
        self.advance_plain();
        self.finish(x)
    }

    /// The portable [`FastGlPair::advance`]: per signal, the operations of [`FastGl::push`] before fₙ.
    #[inline(always)]
    fn advance_plain(&mut self) {
        let j = FAST_WINDOW;
        let h = self.rotate();
        let leaving = [self.buf[2 * h], self.buf[2 * h + 1]];
        for i in 0..2 {
            let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
            if self.count > j {
                let n = self.modes.len() / 16 * 16;
                for c in (0..n).step_by(16) {
                    for k in 0..8 {
                        let at = c + 2 * k + i;
                        let v = self.decay[at] * self.modes[at] + self.inflow[at] * leaving[i];
                        self.modes[at] = v;
                        if k < 4 {
                            lo[k] += v;
                        } else {
                            hi[k - 4] += v;
                        }
                    }
                }
            }
            let tail = reduce(lo, hi);
            // Lag 0, the sample not yet known, as an exact zero (as in `window_rest`).
            let p: [f64; 8] =
                std::array::from_fn(|k| self.recent[2 * k + i] * if k == 0 { 0.0 } else { self.buf[2 * (h + k) + i] });
            let window = reduce([p[0], p[1], p[2], p[3]], [p[4], p[5], p[6], p[7]]);
            self.rest[i] = self.kernel.scale * (window + tail);
        }
    }

    /// AVX version of [`FastGlPair::advance_plain`]: the same IEEE operations on the same lanes, in the same order.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn advance_avx(&mut self) {
        use std::arch::x86_64::*;
        let j = FAST_WINDOW;
        let h = self.rotate();
        // SAFETY: 2h + 2 ≤ 2J ≤ the ring buffer's length; the mode loop reads and writes i..i + 16 with
        // i + 16 ≤ n ≤ the length of `modes`, `decay` and `inflow`; the window reads 2h..2h + 16 ≤ 4J; `rest` has
        // room for two f64.
        unsafe {
            let bp = self.buf.as_ptr();
            let leaving = _mm_loadu_pd(bp.add(2 * h));
            // [a, b] + [c, d] of the two 2-lane halves: the last step of `reduce` for both signals at once.
            let halves = |v: __m256d| _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
            let tail = if self.count > j {
                let lv = _mm256_insertf128_pd(_mm256_castpd128_pd256(leaving), leaving, 1);
                let n = self.modes.len().min(self.decay.len()).min(self.inflow.len()) / 16 * 16;
                let (mp, dp, ip) = (self.modes.as_mut_ptr(), self.decay.as_ptr(), self.inflow.as_ptr());
                let mut acc = [_mm256_setzero_pd(); 4];
                let mut i = 0;
                while i < n {
                    for (r, a) in acc.iter_mut().enumerate() {
                        let at = i + 4 * r;
                        let v = _mm256_add_pd(
                            _mm256_mul_pd(_mm256_loadu_pd(dp.add(at)), _mm256_loadu_pd(mp.add(at))),
                            _mm256_mul_pd(_mm256_loadu_pd(ip.add(at)), lv),
                        );
                        _mm256_storeu_pd(mp.add(at), v);
                        *a = _mm256_add_pd(*a, v);
                    }
                    i += 16;
                }
                halves(_mm256_add_pd(_mm256_add_pd(acc[0], acc[2]), _mm256_add_pd(acc[1], acc[3])))
            } else {
                _mm_setzero_pd()
            };
            let (rp, wp) = (self.recent.as_ptr(), bp.add(2 * h));
            // Lag 0 as an exact zero, lag 1 from the buffer.
            let first = _mm256_insertf128_pd(_mm256_setzero_pd(), _mm_loadu_pd(wp.add(2)), 1);
            let p: [__m256d; 4] = std::array::from_fn(|r| {
                let w = if r == 0 { first } else { _mm256_loadu_pd(wp.add(4 * r)) };
                _mm256_mul_pd(_mm256_loadu_pd(rp.add(4 * r)), w)
            });
            let window = halves(_mm256_add_pd(_mm256_add_pd(p[0], p[2]), _mm256_add_pd(p[1], p[3])));
            let v = _mm_mul_pd(_mm_set1_pd(self.kernel.scale), _mm_add_pd(window, tail));
            _mm_storeu_pd(self.rest.as_mut_ptr(), v);
        }
    }
}

/// A streaming RL operator, exact or fast.
#[derive(Debug, Clone)]
pub enum FracOp {
    Exact(ExactGl),
    Fast(FastGl),
}

impl FracOp {
    /// An operator of order α (D^α for α > 0, I^(−α) for α < 0) at step h, for runs of up to `max_len` samples.
    pub fn new(method: Method, alpha: f64, h: f64, max_len: usize) -> Self {
        match method {
            Method::Exact => Self::Exact(ExactGl::new(alpha, h, max_len)),
            Method::Fast => Self::Fast(FastGl::new(Arc::new(FastKernel::new(alpha, h, max_len)))),
        }
    }

    /// Pushes the newest sample and returns the operator's value at its time.
    #[inline]
    pub fn push(&mut self, x: f64) -> f64 {
        match self {
            Self::Exact(op) => op.push(x),
            Self::Fast(op) => op.push(x),
        }
    }
}

/// A pair of streaming RL operators of one order, exact or fast, advanced together.
// A controller holds two of these, so the fast variant's inline ring buffers are cheaper than a box's indirection.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum FracPair {
    Exact([ExactGl; 2]),
    Fast(FastGlPair),
}

impl FracPair {
    /// Two operators of order α at step h, for runs of up to `max_len` samples, as [`FracOp::new`].
    pub fn new(method: Method, alpha: f64, h: f64, max_len: usize) -> Self {
        match method {
            Method::Exact => {
                let op = ExactGl::new(alpha, h, max_len);
                Self::Exact([op.clone(), op])
            }
            Method::Fast => Self::Fast(FastGlPair::new(Arc::new(FastKernel::new(alpha, h, max_len)))),
        }
    }

    /// Pushes the newest sample of each signal and returns the operators' values at its time.
    #[inline(always)]
    pub fn push(&mut self, x: [f64; 2]) -> [f64; 2] {
        self.advance();
        self.finish(x)
    }

    /// The part of a push that does not need the new samples ([`FastGlPair::advance`]; nothing for `exact`). Call
    /// it once per step before [`FracPair::finish`].
    #[inline(always)]
    pub fn advance(&mut self) {
        if let Self::Fast(op) = self {
            op.advance();
        }
    }

    /// The rest of the push begun by [`FracPair::advance`]: the operators' values at the new samples' time.
    #[inline(always)]
    pub fn finish(&mut self, x: [f64; 2]) -> [f64; 2] {
        match self {
            Self::Exact([a, b]) => [a.push(x[0]), b.push(x[1])],
            Self::Fast(op) => op.finish(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gamma(x: f64) -> f64 {
        libm::tgamma(x)
    }

    /// Applies the operator to f on the grid and returns the value at the last point t = n·h.
    fn apply(method: Method, alpha: f64, h: f64, n: usize, f: impl Fn(f64) -> f64) -> Vec<f64> {
        let mut op = FracOp::new(method, alpha, h, n + 1);
        (0..=n).map(|k| op.push(f(k as f64 * h))).collect()
    }

    /// D^α t^k = Γ(k+1)/Γ(k+1−α) t^(k−α), checked at t = 1 for both methods.
    #[test]
    fn derivative_of_powers_matches_closed_form() {
        let h = 1e-4;
        let n = 10_000;
        for &alpha in &[0.1, 0.5, 0.9] {
            for k in 0..=2 {
                let exact = gamma(k as f64 + 1.0) / gamma(k as f64 + 1.0 - alpha);
                for method in [Method::Exact, Method::Fast] {
                    let v = *apply(method, alpha, h, n, |t| t.powi(k)).last().unwrap_or(&f64::NAN);
                    let err = (v - exact).abs() / exact.abs();
                    // First order: the relative error is a modest multiple of h.
                    assert!(err < 20.0 * h, "alpha={alpha} k={k} {method:?}: got {v}, want {exact}, rel err {err}");
                }
            }
        }
    }

    /// I^α 1 = t^α/Γ(1+α), I^α t = t^(1+α)/Γ(2+α).
    #[test]
    fn integral_of_one_and_t_matches_closed_form() {
        let h = 1e-4;
        let n = 20_000; // t = 2
        let t = n as f64 * h;
        for &a in &[0.1, 0.5, 0.9] {
            for method in [Method::Exact, Method::Fast] {
                let one = *apply(method, -a, h, n, |_| 1.0).last().unwrap_or(&f64::NAN);
                let want = t.powf(a) / gamma(1.0 + a);
                assert!((one - want).abs() / want < 10.0 * h, "I^{a} 1 {method:?}: {one} vs {want}");
                let lin = *apply(method, -a, h, n, |s| s).last().unwrap_or(&f64::NAN);
                let want = t.powf(1.0 + a) / gamma(2.0 + a);
                assert!((lin - want).abs() / want < 10.0 * h, "I^{a} t {method:?}: {lin} vs {want}");
            }
        }
    }

    /// α = 1 is the backward difference, i.e. the ordinary derivative to first order.
    #[test]
    fn order_one_is_the_ordinary_derivative() {
        let h = 1e-4;
        for method in [Method::Exact, Method::Fast] {
            let v = apply(method, 1.0, h, 10_000, f64::sin);
            let got = v[10_000];
            assert!((got - 1.0f64.cos()).abs() < h, "{method:?}: {got}");
        }
    }

    /// Halving h halves the error: observed order log2(err(h)/err(h/2)) ≈ 1.
    #[test]
    fn observed_order_is_one() {
        for &alpha in &[0.5, -0.9, 0.9, -0.1] {
            let f = |t: f64| t * t + t;
            // Closed form at t = 1: D^α t² + D^α t = 2/Γ(3−α) + 1/Γ(2−α).
            let reference = 2.0 / gamma(3.0 - alpha) + 1.0 / gamma(2.0 - alpha);
            let e1 = (apply(Method::Exact, alpha, 1e-3, 1000, f)[1000] - reference).abs();
            let e2 = (apply(Method::Exact, alpha, 5e-4, 2000, f)[2000] - reference).abs();
            let order = (e1 / e2).log2();
            assert!((order - 1.0).abs() < 0.1, "alpha={alpha}: order {order} (e1={e1}, e2={e2})");
        }
    }

    /// The exponential modes reproduce the exact tail weights, every lag up to 8J and then geometrically sampled:
    /// to 2.5e-12 relative over the paper's 20 000-step run, 5e-12 over 2e5 steps and 5e-11 over the longest allowed
    /// run (2e6 steps), where part of the budget is the round-off of the 2e6-term recursion of the reference weights
    /// themselves. Every mode decays (0 ≤ e^(−λ) ≤ 1) and every coefficient has the sign of the weights, so the
    /// modes' sum has no cancellation.
    #[test]
    fn fast_kernel_tail_weights_match_exact() {
        for (len, tol) in [(20_001, 2.5e-12), (200_001, 5e-12), (2_000_000, 5e-11)] {
            for &alpha in &[0.9, 0.5, 0.1, -0.1, -0.5, -0.9] {
                let kernel = FastKernel::new(alpha, 1e-3, len);
                assert!(kernel.decay.iter().all(|a| (0.0..=1.0).contains(a)), "alpha={alpha} len={len}");
                let sign = gl_weights(alpha, FAST_WINDOW + 1)[FAST_WINDOW].signum();
                assert!(kernel.inflow.iter().all(|b| b * sign >= 0.0), "alpha={alpha} len={len}");
                let w = gl_weights(alpha, len);
                let mut j = FAST_WINDOW;
                while j < len {
                    let rel = (kernel.tail_weight(j) - w[j]).abs() / w[j].abs();
                    assert!(rel < tol, "alpha={alpha} len={len} j={j}: rel err {rel:e} with {} modes", kernel.modes());
                    j = if j < 8 * FAST_WINDOW { j + 1 } else { j * 5 / 4 + 1 };
                }
            }
        }
    }

    /// The number of modes grows like the logarithm of the run length: 48 for the paper's run, 64 for 2e6 steps
    /// (it was 111–131 with one λ = 0 lump and a 32-lag window).
    #[test]
    fn mode_count_is_logarithmic_in_the_run_length() {
        for (len, modes) in [(20_001, 48), (200_001, 56), (2_000_000, 64)] {
            for &alpha in &[0.9, -0.1, -0.9] {
                assert_eq!(FastKernel::new(alpha, 1e-3, len).modes(), modes, "alpha={alpha} len={len}");
            }
        }
    }

    /// The discrete Gauss rule integrates t^k exactly for k ≤ 2m − 1 against a discrete measure (here, weights
    /// e^(−tᵢ) on 200 points of (0, 1]), and not t^(2m), whose error is positive (the Gauss remainder's sign).
    #[test]
    fn discrete_gauss_rule_is_exact_to_degree_2m_minus_1() {
        let t: Vec<f64> = (1..=200).map(|i| f64::from(i) / 200.0).collect();
        let w: Vec<f64> = t.iter().map(|x| (-x).exp()).collect();
        let m = 6;
        let (nodes, weights) = discrete_gauss(&t, &w, m);
        assert!(nodes.iter().all(|&x| x > 0.0 && x <= 1.0) && weights.iter().all(|&v| v > 0.0));
        for k in 0..=2 * m as i32 {
            let exact: f64 = t.iter().zip(&w).map(|(x, v)| v * x.powi(k)).sum();
            let rule: f64 = nodes.iter().zip(&weights).map(|(x, v)| v * x.powi(k)).sum();
            let rel = (rule - exact) / exact;
            if k < 2 * m as i32 {
                assert!(rel.abs() < 1e-13, "degree {k}: rel err {rel:e}");
            } else {
                assert!(rel < -1e-8, "degree {k} should not be exact: rel err {rel:e}");
            }
        }
    }

    /// The AVX and the plain code paths give bit-identical results.
    #[test]
    fn avx_and_plain_paths_agree_bit_for_bit() {
        let a: Vec<f64> = (0..117).map(|k| (k as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..117).map(|k| (k as f64 * 0.11).cos()).collect();
        assert_eq!(dot_dispatch(has_avx(), &a, &b).to_bits(), dot(&a, &b).to_bits());
        let mut m1 = b.clone();
        let mut m2 = b.clone();
        for step in 0..10 {
            let x = step as f64 * 0.3 - 1.0;
            let s1 = update_and_sum_dispatch(has_avx(), &mut m1, &a, &b, x);
            let s2 = update_and_sum(&mut m2, &a, &b, x);
            assert_eq!(s1.to_bits(), s2.to_bits());
        }
        assert_eq!(m1, m2);
    }

    /// The AVX and the portable code of a fast pair give the same bits, also across the start of the tail.
    #[test]
    fn pair_avx_and_plain_paths_agree_bit_for_bit() {
        for &alpha in &[-0.9, -0.1, 0.5] {
            let kernel = Arc::new(FastKernel::new(alpha, 1e-3, 5000));
            let (mut a, mut b) = (FastGlPair::new(kernel.clone()), FastGlPair::new(kernel));
            for k in 0..5000 {
                let x = [(k as f64 * 0.013).sin() * 1e3, 1.0 / (1.0 + k as f64) - 0.01];
                assert_eq!(a.push(x).map(f64::to_bits), b.push_plain(x).map(f64::to_bits), "alpha={alpha} k={k}");
            }
            assert_eq!(a.modes, b.modes);
        }
    }

    /// A pair of fast operators gives the bits of two single ones, and so does a pair of exact ones.
    #[test]
    fn pairs_match_single_operators_bit_for_bit() {
        let n = 3000;
        for method in [Method::Fast, Method::Exact] {
            let mut pair = FracPair::new(method, -0.9, 1e-3, n);
            let (mut a, mut b) = (FracOp::new(method, -0.9, 1e-3, n), FracOp::new(method, -0.9, 1e-3, n));
            for k in 0..n {
                let x = [(k as f64 * 0.01).sin(), 1.0 / (1.0 + k as f64)];
                assert_eq!(pair.push(x).map(f64::to_bits), [a.push(x[0]).to_bits(), b.push(x[1]).to_bits()]);
            }
        }
    }

    #[test]
    #[ignore = "exploration: prints the tail-weight error for quadrature settings"]
    fn explore_tuning() {
        let len = 200_000;
        let var = |name: &str| std::env::var(name).ok().and_then(|v| v.parse::<f64>().ok());
        let len = var("LEN").map_or(len, |v| v as usize);
        for &alpha in &[0.9, 0.5, 0.1, -0.1, -0.5, -0.9] {
            let d = Tuning::default();
            let tuning = Tuning {
                spacing: var("SP").unwrap_or(d.spacing),
                lump: var("LUMP").unwrap_or(d.lump),
                upper: var("UP").unwrap_or(d.upper),
                gauss: var("GAUSS").map_or(d.gauss, |v| v as usize),
            };
            let kernel = FastKernel::with_tuning(alpha, 1e-3, len, tuning);
            let w = gl_weights(alpha, len);
            let (mut worst, mut at) = (0.0f64, 0);
            let mut j = FAST_WINDOW;
            while j < len {
                let rel = (kernel.tail_weight(j) - w[j]).abs() / w[j].abs();
                if rel > worst {
                    (worst, at) = (rel, j);
                }
                j = if j < 8 * FAST_WINDOW { j + 1 } else { j * 9 / 8 + 1 };
            }
            println!("alpha={alpha} modes={} worst={worst:e} at j={at}", kernel.modes());
        }
    }

    /// Fast and exact agree over a 200 000-step run to 1e-9 relative (to the signal's scale).
    #[test]
    fn fast_matches_exact_over_a_long_run() {
        let n = 200_000;
        let h = 1e-4;
        let f = |t: f64| 1.0 + 0.5 * (3.0 * t).sin() + 0.2 * (37.0 * t).cos() * (-0.1 * t).exp();
        for &alpha in &[0.9, -0.1, -0.9] {
            let mut exact = FracOp::new(Method::Exact, alpha, h, n + 1);
            let mut fast = FracOp::new(Method::Fast, alpha, h, n + 1);
            let mut worst = 0.0f64;
            for k in 0..=n {
                let x = f(k as f64 * h);
                let (a, b) = (exact.push(x), fast.push(x));
                worst = worst.max((a - b).abs() / a.abs().max(1.0));
            }
            eprintln!("alpha={alpha}: worst relative difference {worst:.2e} over {n} steps");
            assert!(worst < 1e-9, "alpha={alpha}: worst relative difference {worst:e}");
        }
    }

    /// I^α followed by D^α gives back the signal (Property 2), to first order.
    #[test]
    fn derivative_undoes_integral() {
        let h = 1e-4;
        let n = 10_000;
        let mut i = FracOp::new(Method::Fast, -0.9, h, n + 1);
        let mut d = FracOp::new(Method::Fast, 0.9, h, n + 1);
        let mut last = 0.0;
        for k in 0..=n {
            let t = k as f64 * h;
            last = d.push(i.push(t.cos()));
        }
        assert!((last - 1.0f64.cos()).abs() < 1e-3, "{last}");
    }
}
