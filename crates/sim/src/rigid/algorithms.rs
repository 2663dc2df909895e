//! Featherstone's recursive algorithms on a [`Model`]: RNEA (inverse dynamics), CRBA (mass matrix), ABA (forward
//! dynamics), and forward dynamics through a Cholesky factorisation of the CRBA matrix. Every call works in a
//! [`Workspace`] sized once for the model, so no call allocates.

use nalgebra::{DMatrix, Vector3};

use super::model::{JointKind, Model, joint_transform};
use super::spatial::{Force, Inertia, Motion, SymInertia6, Transform};

/// Buffers for one model's calls (one per thread; build it with [`Workspace::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    n: usize,
    x: Vec<Transform>,
    v: Vec<Motion>,
    a: Vec<Motion>,
    f: Vec<Force>,
    ic: Vec<Inertia>,
    ia: Vec<SymInertia6>,
    pa: Vec<Force>,
    u: Vec<Force>,
    d: Vec<f64>,
    uu: Vec<f64>,
    c: Vec<Motion>,
    tmp: Vec<f64>,
    m: DMatrix<f64>,
}

impl Workspace {
    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        Self {
            n,
            x: vec![Transform::IDENTITY; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            ic: vec![Inertia::ZERO; n],
            ia: vec![SymInertia6::ZERO; n],
            pa: vec![Force::ZERO; n],
            u: vec![Force::ZERO; n],
            d: vec![0.0; n],
            uu: vec![0.0; n],
            c: vec![Motion::ZERO; n],
            tmp: vec![0.0; n],
            m: DMatrix::zeros(n, n),
        }
    }
}

/// The motion subspace S of a body's joint (a unit motion in the body frame).
#[inline]
fn subspace(kind: JointKind, axis: &Vector3<f64>) -> Motion {
    match kind {
        JointKind::Prismatic => Motion::new(Vector3::zeros(), *axis),
        _ => Motion::new(*axis, Vector3::zeros()),
    }
}

impl Model {
    fn check(&self, ws: &Workspace, vectors: &[(&str, usize)]) {
        let n = self.dof();
        assert_eq!(ws.n, n, "the workspace was built for another model ({} joints, this one has {n})", ws.n);
        for (name, len) in vectors {
            assert_eq!(*len, n, "{name} has {len} entries, the model has {n} joints");
        }
    }

    /// Body transforms parent → body at q, into the workspace.
    #[inline]
    fn kinematics(&self, ws: &mut Workspace, q: &[f64]) {
        for (i, b) in self.bodies.iter().enumerate() {
            ws.x[i] = joint_transform(b.kind, &b.axis, q[i]).after(&b.x_tree);
        }
    }

    /// The base's spatial acceleration −g (gravity as a fictitious upward acceleration of the base).
    #[inline]
    fn base_acceleration(&self) -> Motion {
        Motion::new(Vector3::zeros(), -self.gravity)
    }

    /// Inverse dynamics (RNEA): τ = M(q) q̈ + C(q, q̇) q̇ + G(q).
    pub fn rnea(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("ddq", ddq.len()), ("tau", tau.len())]);
        self.kinematics(ws, q);
        let a0 = self.base_acceleration();
        for (i, b) in self.bodies.iter().enumerate() {
            let s = subspace(b.kind, &b.axis);
            let vj = s.scale(dq[i]);
            let (vp, ap) = match b.parent {
                Some(p) => (ws.x[i].apply_motion(&ws.v[p]), ws.x[i].apply_motion(&ws.a[p])),
                None => (Motion::ZERO, ws.x[i].apply_motion(&a0)),
            };
            let v = vp.add(&vj);
            let a = ap.add(&s.scale(ddq[i])).add(&v.cross_motion(&vj));
            ws.f[i] = b.inertia.apply(&a).add(&v.cross_force(&b.inertia.apply(&v)));
            ws.v[i] = v;
            ws.a[i] = a;
        }
        for i in (0..self.dof()).rev() {
            let b = &self.bodies[i];
            tau[i] = subspace(b.kind, &b.axis).dot(&ws.f[i]);
            if let Some(p) = b.parent {
                let fp = ws.x[i].inv_apply_force(&ws.f[i]);
                ws.f[p] = ws.f[p].add(&fp);
            }
        }
    }

    /// The nonlinear effects C(q, q̇) q̇ + G(q) (RNEA with q̈ = 0).
    pub fn nonlinear_effects(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], out: &mut [f64]) {
        let mut zero = std::mem::take(&mut ws.tmp);
        zero.fill(0.0);
        self.rnea(ws, q, dq, &zero, out);
        ws.tmp = zero;
    }

    /// The generalised gravity G(q) (RNEA with q̇ = q̈ = 0).
    pub fn gravity(&self, ws: &mut Workspace, q: &[f64], out: &mut [f64]) {
        let mut zero = std::mem::take(&mut ws.tmp);
        zero.fill(0.0);
        self.rnea(ws, q, &zero, &zero, out);
        ws.tmp = zero;
    }

    /// The joint-space mass matrix M(q) (CRBA), full and symmetric.
    pub fn crba(&self, ws: &mut Workspace, q: &[f64], m: &mut DMatrix<f64>) {
        self.check(ws, &[("q", q.len()), ("mass matrix rows", m.nrows()), ("mass matrix columns", m.ncols())]);
        self.kinematics(ws, q);
        // Entries between bodies on different branches stay zero.
        m.fill(0.0);
        for (i, b) in self.bodies.iter().enumerate() {
            ws.ic[i] = b.inertia;
        }
        for i in (0..self.dof()).rev() {
            if let Some(p) = self.bodies[i].parent {
                let back = ws.ic[i].transformed_back(&ws.x[i]);
                ws.ic[p] = ws.ic[p].add(&back);
            }
        }
        for i in 0..self.dof() {
            let b = &self.bodies[i];
            let mut f = ws.ic[i].apply(&subspace(b.kind, &b.axis));
            m[(i, i)] = subspace(b.kind, &b.axis).dot(&f);
            let mut j = i;
            while let Some(p) = self.bodies[j].parent {
                f = ws.x[j].inv_apply_force(&f);
                j = p;
                let bj = &self.bodies[j];
                let mij = subspace(bj.kind, &bj.axis).dot(&f);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
            }
        }
    }

    /// Forward dynamics by the articulated-body algorithm (ABA): q̈ = M⁻¹(τ − C q̇ − G).
    pub fn aba(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("tau", tau.len()), ("ddq", ddq.len())]);
        self.kinematics(ws, q);
        for (i, b) in self.bodies.iter().enumerate() {
            let vj = subspace(b.kind, &b.axis).scale(dq[i]);
            let v = match b.parent {
                Some(p) => ws.x[i].apply_motion(&ws.v[p]).add(&vj),
                None => vj,
            };
            ws.v[i] = v;
            ws.c[i] = v.cross_motion(&vj);
            ws.ia[i] = SymInertia6::from_inertia(&b.inertia);
            ws.pa[i] = v.cross_force(&b.inertia.apply(&v));
        }
        for i in (0..self.dof()).rev() {
            let b = &self.bodies[i];
            let s = subspace(b.kind, &b.axis);
            let u = ws.ia[i].apply(&s);
            let d = s.dot(&u);
            let uu = tau[i] - s.dot(&ws.pa[i]);
            ws.u[i] = u;
            ws.d[i] = d;
            ws.uu[i] = uu;
            if let Some(p) = b.parent {
                let ia = ws.ia[i].minus_outer(&u, d);
                let c = ia.apply(&ws.c[i]);
                let pa = Force { n: ws.pa[i].n + c.n + u.n * (uu / d), f: ws.pa[i].f + c.f + u.f * (uu / d) };
                let back = ia.transformed_back(&ws.x[i]);
                ws.ia[p].add_assign(&back);
                let fp = ws.x[i].inv_apply_force(&pa);
                ws.pa[p] = ws.pa[p].add(&fp);
            }
        }
        let a0 = self.base_acceleration();
        for (i, b) in self.bodies.iter().enumerate() {
            let ap = match b.parent {
                Some(p) => ws.x[i].apply_motion(&ws.a[p]),
                None => ws.x[i].apply_motion(&a0),
            };
            let a1 = ap.add(&ws.c[i]);
            let qdd = (ws.uu[i] - a1.dot(&ws.u[i])) / ws.d[i];
            ddq[i] = qdd;
            ws.a[i] = a1.add(&subspace(b.kind, &b.axis).scale(qdd));
        }
    }

    /// Forward dynamics through M(q) (CRBA) and its Cholesky factor: q̈ = M⁻¹(τ − (C q̇ + G)), the bias by RNEA with
    /// q̈ = 0. A mass matrix that is not positive definite (an invalid model) gives non-finite q̈.
    pub fn forward_dynamics_cholesky(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("tau", tau.len()), ("ddq", ddq.len())]);
        let mut m = std::mem::replace(&mut ws.m, DMatrix::zeros(0, 0));
        self.crba(ws, q, &mut m);
        self.nonlinear_effects(ws, q, dq, ddq);
        for i in 0..self.dof() {
            ddq[i] = tau[i] - ddq[i];
        }
        cholesky_solve_in_place(&mut m, ddq);
        ws.m = m;
    }

    /// Forward kinematics: each body's frame relative to the world (world → body), into `out`.
    pub fn body_placements(&self, q: &[f64], out: &mut [Transform]) {
        assert_eq!(q.len(), self.dof(), "q has {} entries, the model has {} joints", q.len(), self.dof());
        for (i, b) in self.bodies.iter().enumerate() {
            let x = joint_transform(b.kind, &b.axis, q[i]).after(&b.x_tree);
            out[i] = match b.parent {
                Some(p) => x.after(&out[p]),
                None => x,
            };
        }
    }

    /// Potential energy P(q) = −Σ mᵢ g·cᵢ (world positions of the centres of mass), with G = ∂P/∂q.
    pub fn potential_energy(&self, ws: &mut Workspace, q: &[f64]) -> f64 {
        self.check(ws, &[("q", q.len())]);
        let mut x = std::mem::take(&mut ws.x);
        self.body_placements(q, &mut x);
        let p = self
            .bodies
            .iter()
            .zip(&x)
            .map(|(b, x)| -self.gravity.dot(&(x.e.tr_mul(&b.inertia.h) + x.r * b.inertia.m)))
            .sum();
        ws.x = x;
        p
    }

    /// Kinetic energy ½ Σ vᵢ·(Iᵢ vᵢ) = ½ q̇ᵀ M(q) q̇.
    pub fn kinetic_energy(&self, ws: &mut Workspace, q: &[f64], dq: &[f64]) -> f64 {
        self.check(ws, &[("q", q.len()), ("dq", dq.len())]);
        self.kinematics(ws, q);
        let mut e = 0.0;
        for (i, b) in self.bodies.iter().enumerate() {
            let vj = subspace(b.kind, &b.axis).scale(dq[i]);
            let v = match b.parent {
                Some(p) => ws.x[i].apply_motion(&ws.v[p]).add(&vj),
                None => vj,
            };
            ws.v[i] = v;
            e += 0.5 * v.dot(&b.inertia.apply(&v));
        }
        e
    }
}

/// Solves M x = b in place for a symmetric positive definite M (its lower triangle is overwritten by the Cholesky
/// factor L, M = L Lᵀ); b becomes x. Non-finite x when M is not positive definite.
pub fn cholesky_solve_in_place(m: &mut DMatrix<f64>, b: &mut [f64]) {
    let n = b.len();
    for j in 0..n {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        let d = if d > 0.0 { d.sqrt() } else { f64::NAN };
        m[(j, j)] = d;
        for i in j + 1..n {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= m[(i, k)] * b[k];
        }
        b[i] = s / m[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= m[(k, i)] * b[k];
        }
        b[i] = s / m[(i, i)];
    }
}
