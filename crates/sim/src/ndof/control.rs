//! FoFtNTSM (Eqs. 10, 13) and the FTSMC comparator for N joints with per-joint gains: the equations of
//! [`crate::control::foftntsm`] and [`crate::control::ftsmc`], evaluated per joint in the same IEEE operations and
//! order (so on the paper's arm with equal gains they give its bits: tested in `ndof::tests`). One streaming RL
//! operator per joint and order ([`FastGl`] sharing one [`FastKernel`] per order, or [`ExactGl`]), signed powers from
//! the two-lane [`PowerPair`] tables on pairs of joints. The 2-joint controllers are left as they are (their hot
//! path is tuned separately); this is the code path for URDF models.

use std::sync::Arc;

use nalgebra::SVector;

use crate::control::{ControlOutput, Controller, Definition, RefSample, RobustTerm, SingularTerm, sig, sign};
use crate::fractional::{ExactGl, FastGl, FastKernel, Method};
use crate::metrics::{self, FixedTimeBounds};
use crate::plant::Plant;
use crate::sigpow::PowerPair;

/// FoFtNTSM gains for n joints: the linear gains per joint (`len` = n), the exponents and β one per run.
#[derive(Debug, Clone, PartialEq)]
pub struct NFoftntsmParams {
    pub k1: Vec<f64>,
    pub k2: Vec<f64>,
    pub kbar1: Vec<f64>,
    pub kbar2: Vec<f64>,
    pub big_k1: Vec<f64>,
    pub big_k2: Vec<f64>,
    /// Bound on |M⁻¹d| per joint (Assumption 1).
    pub zeta: Vec<f64>,
    pub psi1: f64,
    pub psi2: f64,
    pub psi11: f64,
    pub psi22: f64,
    pub beta: f64,
    pub omega1: f64,
    pub omega2: f64,
    pub robust_term: RobustTerm,
    pub singular_term: SingularTerm,
    pub definition: Definition,
}

impl NFoftntsmParams {
    /// The 2-joint parameters with every gain the same on all n joints.
    pub fn uniform(p: &crate::control::FoftntsmParams, n: usize) -> Self {
        Self {
            k1: vec![p.k1; n],
            k2: vec![p.k2; n],
            kbar1: vec![p.kbar1; n],
            kbar2: vec![p.kbar2; n],
            big_k1: vec![p.big_k1; n],
            big_k2: vec![p.big_k2; n],
            zeta: vec![p.zeta; n],
            psi1: p.psi1,
            psi2: p.psi2,
            psi11: p.psi11,
            psi22: p.psi22,
            beta: p.beta,
            omega1: p.omega1,
            omega2: p.omega2,
            robust_term: p.robust_term,
            singular_term: p.singular_term,
            definition: p.definition,
        }
    }

    /// The paper's fixed-time bounds (Eqs. 25, 35 and T₃) of each joint with its own gains, Lemma 1 in n
    /// dimensions (n the joint count, as the paper's n = 2).
    pub fn bounds_per_joint(&self) -> Vec<FixedTimeBounds> {
        let n = self.k1.len();
        (0..n)
            .map(|i| FixedTimeBounds {
                t1: metrics::lemma1_bound(self.big_k1[i], self.omega1, self.big_k2[i], self.omega2, n),
                t2: metrics::lemma1_bound(self.k1[i], self.psi1, self.k2[i], self.psi2, n),
                t3: metrics::lemma1_bound(self.kbar1[i], self.psi11, self.kbar2[i], self.psi22, n),
            })
            .collect()
    }
}

/// FTSMC gains for n joints: a, b, η, ζ per joint, γ₁, γ₂ one per run.
#[derive(Debug, Clone, PartialEq)]
pub struct NFtsmcParams {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    pub eta: Vec<f64>,
    pub zeta: Vec<f64>,
    pub gamma1: f64,
    pub gamma2: f64,
}

impl NFtsmcParams {
    pub fn uniform(p: &crate::control::FtsmcParams, n: usize) -> Self {
        Self {
            a: vec![p.a; n],
            b: vec![p.b; n],
            eta: vec![p.eta; n],
            zeta: vec![p.zeta; n],
            gamma1: p.gamma1,
            gamma2: p.gamma2,
        }
    }
}

/// Which controller an n-joint run uses.
#[derive(Debug, Clone, PartialEq)]
pub enum NControllerConfig {
    Foftntsm(NFoftntsmParams),
    Ftsmc(NFtsmcParams),
}

impl NControllerConfig {
    /// The number of joints the gains are for (every gain vector has this length: [`NControllerConfig::check`]).
    pub fn joints(&self) -> usize {
        match self {
            Self::Foftntsm(p) => p.k1.len(),
            Self::Ftsmc(p) => p.a.len(),
        }
    }

    /// Every gain vector has n entries.
    pub fn check(&self, n: usize) -> Result<(), String> {
        let lens: Vec<(&str, usize)> = match self {
            Self::Foftntsm(p) => vec![
                ("k1", p.k1.len()),
                ("k2", p.k2.len()),
                ("kbar1", p.kbar1.len()),
                ("kbar2", p.kbar2.len()),
                ("big_k1", p.big_k1.len()),
                ("big_k2", p.big_k2.len()),
                ("zeta", p.zeta.len()),
            ],
            Self::Ftsmc(p) => vec![("a", p.a.len()), ("b", p.b.len()), ("eta", p.eta.len()), ("zeta", p.zeta.len())],
        };
        match lens.iter().find(|(_, l)| *l != n) {
            Some((name, l)) => Err(format!("gain `{name}` has {l} entries, the model has {n} joints")),
            None => Ok(()),
        }
    }

    /// Builds the controller of N joints on the nominal plant (the gain vectors must have N entries).
    pub fn build<P: Plant<N> + Send + 'static, const N: usize>(
        &self,
        nominal: P,
        h: f64,
        steps: usize,
        method: Method,
    ) -> Box<dyn Controller<N> + Send> {
        match self {
            Self::Foftntsm(p) => Box::new(NFoftntsm::new(p, nominal, h, steps + 1, method)),
            Self::Ftsmc(p) => Box::new(NFtsmc::new(p, nominal)),
        }
    }
}

fn arr<const N: usize>(v: &[f64]) -> [f64; N] {
    std::array::from_fn(|i| v[i])
}

/// N streaming operators of one order.
enum Ops<const N: usize> {
    Exact(Box<[ExactGl; N]>),
    Fast(Box<[FastGl; N]>),
}

impl<const N: usize> Ops<N> {
    fn new(method: Method, alpha: f64, h: f64, max_len: usize) -> Self {
        match method {
            Method::Exact => {
                let op = ExactGl::new(alpha, h, max_len);
                Self::Exact(Box::new(std::array::from_fn(|_| op.clone())))
            }
            Method::Fast => {
                let kernel = Arc::new(FastKernel::new(alpha, h, max_len));
                Self::Fast(Box::new(std::array::from_fn(|_| FastGl::new(kernel.clone()))))
            }
        }
    }

    #[inline]
    fn push(&mut self, x: [f64; N]) -> [f64; N] {
        match self {
            Self::Exact(ops) => std::array::from_fn(|i| ops[i].push(x[i])),
            Self::Fast(ops) => std::array::from_fn(|i| ops[i].push(x[i])),
        }
    }
}

/// (⌈x⌋^a, ⌈x⌋^b, |x|^a, |x|^b) per joint from the two-lane tables (an odd last joint paired with a zero lane).
#[inline]
fn powers<const N: usize>(pp: &PowerPair, x: [f64; N]) -> [[f64; N]; 4] {
    let mut out = [[0.0; N]; 4];
    let mut i = 0;
    while i < N {
        let pair = [x[i], if i + 1 < N { x[i + 1] } else { 0.0 }];
        let r = pp.powers2(pair);
        for (o, v) in out.iter_mut().zip(r) {
            o[i] = v[0];
            if i + 1 < N {
                o[i + 1] = v[1];
            }
        }
        i += 2;
    }
    out
}

/// FoFtNTSM for N joints (see [`crate::control::foftntsm`] for the equations and the choices).
pub struct NFoftntsm<P, const N: usize> {
    k1: [f64; N],
    k2: [f64; N],
    kbar1: [f64; N],
    kbar2: [f64; N],
    big_k1: [f64; N],
    big_k2: [f64; N],
    zeta: [f64; N],
    psi11: f64,
    psi22: f64,
    robust_term: RobustTerm,
    singular_term: SingularTerm,
    definition: Definition,
    plant: P,
    h: f64,
    i_surface: Ops<N>,
    prev_e: [f64; N],
    i_reach: Ops<N>,
    prev_sig: Option<[f64; N]>,
    e0: Option<[f64; N]>,
    powers: Box<[PowerPair; 3]>,
}

impl<P: Plant<N>, const N: usize> NFoftntsm<P, N> {
    pub fn new(p: &NFoftntsmParams, plant: P, h: f64, max_len: usize, method: Method) -> Self {
        Self {
            k1: arr(&p.k1),
            k2: arr(&p.k2),
            kbar1: arr(&p.kbar1),
            kbar2: arr(&p.kbar2),
            big_k1: arr(&p.big_k1),
            big_k2: arr(&p.big_k2),
            zeta: arr(&p.zeta),
            psi11: p.psi11,
            psi22: p.psi22,
            robust_term: p.robust_term,
            singular_term: p.singular_term,
            definition: p.definition,
            plant,
            h,
            i_surface: Ops::new(method, p.beta - 1.0, h, max_len),
            prev_e: [0.0; N],
            i_reach: Ops::new(method, -p.beta, h, max_len),
            prev_sig: None,
            e0: None,
            powers: Box::new([
                PowerPair::new(p.psi11, p.psi22),
                PowerPair::new(p.psi1, p.psi2),
                PowerPair::new(p.omega1, p.omega2),
            ]),
        }
    }
}

impl<P: Plant<N>, const N: usize> Controller<N> for NFoftntsm<P, N> {
    fn step(&mut self, q: &SVector<f64, N>, dq: &SVector<f64, N>, r: &RefSample<N>) -> ControlOutput<N> {
        let (m, cq, g) = self.plant.terms(q, dq);
        let qb: [f64; N] = std::array::from_fn(|i| q[i] - r.q[i]);
        let dqb: [f64; N] = std::array::from_fn(|i| dq[i] - r.dq[i]);
        let [s11, s22, a11, a22] = powers(&self.powers[0], qb);
        let e: [f64; N] = std::array::from_fn(|i| dqb[i] + self.kbar1[i] * s11[i] + self.kbar2[i] * s22[i]);
        let [se1, se2, _, _] = powers(&self.powers[1], e);
        let e0 = match self.definition {
            Definition::RiemannLiouville => [0.0; N],
            Definition::Caputo => *self.e0.get_or_insert(e),
        };
        let surface: [f64; N] = std::array::from_fn(|i| self.k1[i] * se1[i] + self.k2[i] * se2[i]);
        let x: [f64; N] = std::array::from_fn(|i| e[i] - e0[i]);
        let s = self.i_surface.push(std::array::from_fn(|i| (x[i] - self.prev_e[i]) / self.h + surface[i]));
        self.prev_e = x;
        let [ss1, ss2, _, _] = powers(&self.powers[2], s);
        let reach = self.i_reach.push(std::array::from_fn(|i| self.big_k1[i] * ss1[i] + self.big_k2[i] * ss2[i]));
        let mut v = SVector::<f64, N>::zeros();
        for i in 0..N {
            let paper_11 = if qb[i] == 0.0 { 0.0 } else { self.kbar1[i] * self.psi11 * a11[i] / qb[i].abs() * dqb[i] };
            let singular_11 = match (self.singular_term, self.prev_sig) {
                (SingularTerm::StepAveraged, Some(prev)) => self.kbar1[i] * (s11[i] - prev[i]) / self.h,
                _ => paper_11,
            };
            let singular_22 =
                if qb[i] == 0.0 { 0.0 } else { self.kbar2[i] * self.psi22 * a22[i] / qb[i].abs() * dqb[i] };
            let robust = match self.robust_term {
                RobustTerm::Constant => self.zeta[i],
                RobustTerm::Sign => self.zeta[i] * sign(s[i]),
            };
            v[i] = robust - r.ddq[i] + singular_11 + singular_22 + surface[i] + reach[i];
        }
        self.prev_sig = Some(s11);
        ControlOutput { tau: cq + g - m * v, s: SVector::<f64, N>::from(s), terms: (m, cq, g) }
    }
}

/// The FTSMC comparator for N joints (see [`crate::control::ftsmc`]).
pub struct NFtsmc<P, const N: usize> {
    a: [f64; N],
    b: [f64; N],
    eta: [f64; N],
    zeta: [f64; N],
    gamma1: f64,
    gamma2: f64,
    plant: P,
}

impl<P: Plant<N>, const N: usize> NFtsmc<P, N> {
    pub fn new(p: &NFtsmcParams, plant: P) -> Self {
        Self {
            a: arr(&p.a),
            b: arr(&p.b),
            eta: arr(&p.eta),
            zeta: arr(&p.zeta),
            gamma1: p.gamma1,
            gamma2: p.gamma2,
            plant,
        }
    }
}

impl<P: Plant<N>, const N: usize> Controller<N> for NFtsmc<P, N> {
    fn step(&mut self, q: &SVector<f64, N>, dq: &SVector<f64, N>, r: &RefSample<N>) -> ControlOutput<N> {
        let (m, cq, g) = self.plant.terms(q, dq);
        let mut s = SVector::<f64, N>::zeros();
        let mut v = SVector::<f64, N>::zeros();
        for i in 0..N {
            let (a, b) = (self.a[i], self.b[i]);
            let e = q[i] - r.q[i];
            let de = dq[i] - r.dq[i];
            s[i] = e + a * sig(e, self.gamma1) + b * sig(de, self.gamma2);
            let slope = if e == 0.0 { 0.0 } else { a * self.gamma1 * e.abs().powf(self.gamma1 - 1.0) };
            v[i] = -r.ddq[i]
                + sig(de, 2.0 - self.gamma2) * (1.0 + slope) / (b * self.gamma2)
                + (self.zeta[i] + self.eta[i]) * sign(s[i]);
        }
        ControlOutput { tau: cq + g - m * v, s, terms: (m, cq, g) }
    }
}
