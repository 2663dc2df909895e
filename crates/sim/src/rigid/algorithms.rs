//! Featherstone's recursive algorithms on a [`Model`]: RNEA (inverse dynamics), CRBA (mass matrix), ABA (forward
//! dynamics), and forward dynamics through a Cholesky factorisation of the CRBA matrix. Every call works in a
//! [`Workspace`] sized once for the model, so no call allocates.
//!
//! The recursions run in world coordinates (as Pinocchio's do): one forward pass places each body in the world
//! (its joint's motion specialised by axis: a revolute joint about ±x, ±y or ±z, the URDF common case, rotates two
//! rows of the frame) and expresses its motion subspace Sᵢ and its inertia Yᵢ there. After it no 6-D transform is
//! applied: a parent's velocity and acceleration are added to its children's, and forces and (articulated)
//! inertias are summed onto the parent as they are. The derivative of a world-frame subspace is vᵢ ×ₘ Sᵢ, so the
//! velocity-product term of body i is vᵢ ×ₘ Sᵢq̇ᵢ as in body coordinates.

use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};

use super::model::{Body, JointKind, Model, joint_transform};
use super::spatial::{Force, Inertia, Motion, SymInertia6, Transform, axis_angle};

/// Buffers for one model's calls (one per thread; build it with [`Workspace::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Workspace {
    n: usize,
    /// World → body placements.
    ox: Vec<Transform>,
    /// Motion subspaces in world coordinates.
    s: Vec<Motion>,
    /// Body inertias in world coordinates (composite inertias in CRBA).
    y: Vec<Inertia>,
    v: Vec<Motion>,
    a: Vec<Motion>,
    f: Vec<Force>,
    ia: Vec<SymInertia6>,
    pa: Vec<Force>,
    u: Vec<Force>,
    d: Vec<f64>,
    uu: Vec<f64>,
    c: Vec<Motion>,
    zero: Vec<f64>,
    m: DMatrix<f64>,
}

impl Workspace {
    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        Self {
            n,
            ox: vec![Transform::IDENTITY; n],
            s: vec![Motion::ZERO; n],
            y: vec![Inertia::ZERO; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            ia: vec![SymInertia6::ZERO; n],
            pa: vec![Force::ZERO; n],
            u: vec![Force::ZERO; n],
            d: vec![0.0; n],
            uu: vec![0.0; n],
            c: vec![Motion::ZERO; n],
            zero: vec![0.0; n],
            m: DMatrix::zeros(n, n),
        }
    }
}

/// Rows k and l of `e` replaced by c·row k − s·row l and s·row k + c·row l: e ← R e for the rotation R by θ (c, s its
/// cosine and sine) about the third coordinate axis, (k, l) = (0, 1) for z, (1, 2) for x, (2, 0) for y.
#[inline(always)]
fn rotate_rows(e: &mut nalgebra::Matrix3<f64>, k: usize, l: usize, c: f64, s: f64) {
    for j in 0..3 {
        let (ek, el) = (e[(k, j)], e[(l, j)]);
        e[(k, j)] = c * ek - s * el;
        e[(l, j)] = s * ek + c * el;
    }
}

/// The placement world → body of `b` at q, given the placement world → joint frame `t`, and the joint's motion
/// subspace in world coordinates. The joint frame → body transform is `model::joint_transform`'s: E = R(a, −q) for a
/// revolute joint, r = a q for a prismatic one.
#[inline(always)]
fn joint_motion(b: &Body, q: f64, mut t: Transform) -> (Transform, Motion) {
    let a = &b.axis;
    match b.kind {
        JointKind::Prismatic => {
            t.r += t.e.tr_mul(&(a * q));
            let v = t.e.tr_mul(a);
            (t, Motion::new(Vector3::zeros(), v))
        }
        JointKind::Fixed => (t, Motion::ZERO),
        JointKind::Revolute | JointKind::Continuous => {
            // A coordinate axis ±e_k: R(±e_k, −q) = R(e_k, ∓q), and Eᵀ(±e_k) = ±(row k of E).
            let axis = if a.x == 0.0 && a.y == 0.0 && a.z.abs() == 1.0 {
                Some((0, 1, 2, a.z))
            } else if a.y == 0.0 && a.z == 0.0 && a.x.abs() == 1.0 {
                Some((1, 2, 0, a.x))
            } else if a.x == 0.0 && a.z == 0.0 && a.y.abs() == 1.0 {
                Some((2, 0, 1, a.y))
            } else {
                None
            };
            match axis {
                Some((k, l, row, sign)) => {
                    let (s, c) = libm::sincos(-sign * q);
                    rotate_rows(&mut t.e, k, l, c, s);
                    let w = Vector3::new(t.e[(row, 0)], t.e[(row, 1)], t.e[(row, 2)]) * sign;
                    let v = t.r.cross(&w);
                    (t, Motion::new(w, v))
                }
                None => {
                    t.e = axis_angle(a, -q) * t.e;
                    let w = t.e.tr_mul(a);
                    let v = t.r.cross(&w);
                    (t, Motion::new(w, v))
                }
            }
        }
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

    /// World placements, world-frame motion subspaces and inertias at q, into the workspace.
    #[inline]
    fn kinematics(&self, ws: &mut Workspace, q: &[f64]) {
        for (i, b) in self.bodies.iter().enumerate() {
            let t = match b.parent {
                Some(p) => b.x_tree.after(&ws.ox[p]),
                None => b.x_tree,
            };
            let (x, s) = joint_motion(b, q[i], t);
            ws.ox[i] = x;
            ws.s[i] = s;
            ws.y[i] = b.inertia.transformed_back(&x);
        }
    }

    /// The base's spatial acceleration −g (gravity as a fictitious upward acceleration of the base).
    #[inline]
    fn base_acceleration(&self) -> Motion {
        Motion::new(Vector3::zeros(), -self.gravity)
    }

    /// RNEA's passes after [`Model::kinematics`]: τ into `tau` (q̈ = None: zero).
    #[inline]
    fn rnea_passes(&self, ws: &mut Workspace, dq: &[f64], ddq: Option<&[f64]>, tau: &mut [f64]) {
        let a0 = self.base_acceleration();
        for (i, b) in self.bodies.iter().enumerate() {
            let s = ws.s[i];
            let vj = s.scale(dq[i]);
            let (v, ap) = match b.parent {
                Some(p) => (ws.v[p].add(&vj), ws.a[p]),
                None => (vj, a0),
            };
            let mut a = ap.add(&v.cross_motion(&vj));
            if let Some(ddq) = ddq {
                a = a.add(&s.scale(ddq[i]));
            }
            let y = &ws.y[i];
            ws.f[i] = y.apply(&a).add(&v.cross_force(&y.apply(&v)));
            ws.v[i] = v;
            ws.a[i] = a;
        }
        for i in (0..self.dof()).rev() {
            tau[i] = ws.s[i].dot(&ws.f[i]);
            if let Some(p) = self.bodies[i].parent {
                ws.f[p] = ws.f[p].add(&ws.f[i]);
            }
        }
    }

    /// Inverse dynamics (RNEA): τ = M(q) q̈ + C(q, q̇) q̇ + G(q).
    pub fn rnea(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], ddq: &[f64], tau: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("ddq", ddq.len()), ("tau", tau.len())]);
        self.kinematics(ws, q);
        self.rnea_passes(ws, dq, Some(ddq), tau);
    }

    /// The nonlinear effects C(q, q̇) q̇ + G(q) (RNEA with q̈ = 0).
    pub fn nonlinear_effects(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], out: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("out", out.len())]);
        self.kinematics(ws, q);
        self.rnea_passes(ws, dq, None, out);
    }

    /// The generalised gravity G(q) (RNEA with q̇ = q̈ = 0, so it is [`Model::rnea`] and [`Model::nonlinear_effects`]
    /// at rest to the bit).
    pub fn gravity(&self, ws: &mut Workspace, q: &[f64], out: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("out", out.len())]);
        self.kinematics(ws, q);
        let zero = std::mem::take(&mut ws.zero);
        self.rnea_passes(ws, &zero, None, out);
        ws.zero = zero;
    }

    /// The composite inertia of each body's subtree, in world coordinates, in place of the body inertias.
    #[inline]
    fn composite_inertias(&self, ws: &mut Workspace) {
        for i in (0..self.dof()).rev() {
            if let Some(p) = self.bodies[i].parent {
                ws.y[p] = ws.y[p].add(&ws.y[i]);
            }
        }
    }

    #[inline]
    fn gravity_from_composites(&self, ws: &Workspace, out: &mut [f64]) {
        let a0 = self.base_acceleration();
        for i in 0..self.dof() {
            // Y (0; a₀) = (h × a₀; m a₀).
            let y = &ws.y[i];
            out[i] = ws.s[i].w.dot(&y.h.cross(&a0.v)) + ws.s[i].v.dot(&(a0.v * y.m));
        }
    }

    /// M from the composite inertias (column-major n × n into `m`, full and symmetric; entries between bodies on
    /// different branches zero).
    #[inline]
    fn mass_matrix_from_composites(&self, ws: &Workspace, m: &mut [f64]) {
        let n = self.dof();
        m.fill(0.0);
        for i in 0..n {
            let f = ws.y[i].apply(&ws.s[i]);
            m[i + n * i] = ws.s[i].dot(&f);
            let mut j = i;
            while let Some(p) = self.bodies[j].parent {
                j = p;
                let mij = ws.s[j].dot(&f);
                m[i + n * j] = mij;
                m[j + n * i] = mij;
            }
        }
    }

    /// The joint-space mass matrix M(q) (CRBA), full and symmetric.
    pub fn crba(&self, ws: &mut Workspace, q: &[f64], m: &mut DMatrix<f64>) {
        self.check(ws, &[("q", q.len()), ("mass matrix rows", m.nrows()), ("mass matrix columns", m.ncols())]);
        self.kinematics(ws, q);
        self.composite_inertias(ws);
        self.mass_matrix_from_composites(ws, m.as_mut_slice());
    }

    /// M(q), the nonlinear effects C(q, q̇) q̇ + G(q) and G(q) at once, sharing one kinematics pass (what a
    /// model-based controller needs); G from CRBA's composite inertias, Gᵢ = Sᵢ · Yᶜᵢ(0; −g) (equal to
    /// [`Model::gravity`] up to rounding). `m` is column-major n × n.
    pub fn mass_bias_gravity(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        dq: &[f64],
        m: &mut [f64],
        bias: &mut [f64],
        gravity: &mut [f64],
    ) {
        let n = self.dof();
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("bias", bias.len()), ("gravity", gravity.len())]);
        assert_eq!(m.len(), n * n, "the mass matrix has {} entries, the model needs {}", m.len(), n * n);
        self.mass_and_bias(ws, q, dq, m, bias);
        self.gravity_from_composites(ws, gravity);
    }

    /// M(q) (column-major n × n) and C(q, q̇) q̇ + G(q) from one kinematics pass; leaves the composite inertias in
    /// the workspace. The lengths are the caller's to check.
    pub(crate) fn mass_and_bias(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], m: &mut [f64], bias: &mut [f64]) {
        self.kinematics(ws, q);
        self.rnea_passes(ws, dq, None, bias);
        self.composite_inertias(ws);
        self.mass_matrix_from_composites(ws, m);
    }

    /// Forward dynamics by the articulated-body algorithm (ABA): q̈ = M⁻¹(τ − C q̇ − G).
    pub fn aba(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("tau", tau.len()), ("ddq", ddq.len())]);
        self.kinematics(ws, q);
        for (i, b) in self.bodies.iter().enumerate() {
            let vj = ws.s[i].scale(dq[i]);
            let v = match b.parent {
                Some(p) => ws.v[p].add(&vj),
                None => vj,
            };
            ws.v[i] = v;
            ws.c[i] = v.cross_motion(&vj);
            let y = &ws.y[i];
            ws.ia[i] = SymInertia6::from_inertia(y);
            ws.pa[i] = v.cross_force(&y.apply(&v));
        }
        for i in (0..self.dof()).rev() {
            let s = ws.s[i];
            let u = ws.ia[i].apply(&s);
            let d = s.dot(&u);
            let uu = tau[i] - s.dot(&ws.pa[i]);
            ws.u[i] = u;
            ws.d[i] = d;
            ws.uu[i] = uu;
            if let Some(p) = self.bodies[i].parent {
                // Iᵃ = Iᴬ − U Uᵀ/D onto the parent, and pᵃ = pᴬ + Iᵃ c + U u/D with Iᵃ c = Iᴬ c − U (U·c)/D.
                let dinv = 1.0 / d;
                let ic = ws.ia[i].apply(&ws.c[i]);
                let k = (uu - ws.c[i].dot(&u)) * dinv;
                let pa = Force { n: ws.pa[i].n + ic.n + u.n * k, f: ws.pa[i].f + ic.f + u.f * k };
                let (child, parent) = (ws.ia[i], &mut ws.ia[p]);
                parent.add_reduced(&child, &u, dinv);
                ws.pa[p] = ws.pa[p].add(&pa);
            }
        }
        let a0 = self.base_acceleration();
        for (i, b) in self.bodies.iter().enumerate() {
            let ap = match b.parent {
                Some(p) => ws.a[p],
                None => a0,
            };
            let a1 = ap.add(&ws.c[i]);
            let qdd = (ws.uu[i] - a1.dot(&ws.u[i])) / ws.d[i];
            ddq[i] = qdd;
            ws.a[i] = a1.add(&ws.s[i].scale(qdd));
        }
    }

    /// Forward dynamics through M(q) (CRBA) and its Cholesky factor: q̈ = M⁻¹(τ − (C q̇ + G)), the bias by RNEA with
    /// q̈ = 0, both from one kinematics pass. A mass matrix that is not positive definite (an invalid model) gives
    /// non-finite q̈.
    pub fn forward_dynamics_cholesky(&self, ws: &mut Workspace, q: &[f64], dq: &[f64], tau: &[f64], ddq: &mut [f64]) {
        self.check(ws, &[("q", q.len()), ("dq", dq.len()), ("tau", tau.len()), ("ddq", ddq.len())]);
        let mut m = std::mem::replace(&mut ws.m, DMatrix::zeros(0, 0));
        self.mass_and_bias(ws, q, dq, m.as_mut_slice(), ddq);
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
        self.kinematics(ws, q);
        // The world inertia's first moment is m times the world position of the centre of mass.
        ws.y.iter().map(|y| -self.gravity.dot(&y.h)).sum()
    }

    /// Kinetic energy ½ Σ vᵢ·(Iᵢ vᵢ) = ½ q̇ᵀ M(q) q̇.
    pub fn kinetic_energy(&self, ws: &mut Workspace, q: &[f64], dq: &[f64]) -> f64 {
        self.check(ws, &[("q", q.len()), ("dq", dq.len())]);
        self.kinematics(ws, q);
        let mut e = 0.0;
        for (i, b) in self.bodies.iter().enumerate() {
            let vj = ws.s[i].scale(dq[i]);
            let v = match b.parent {
                Some(p) => ws.v[p].add(&vj),
                None => vj,
            };
            ws.v[i] = v;
            e += 0.5 * v.dot(&ws.y[i].apply(&v));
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

/// A body of a [`FixedModel`]: its joint re-framed so that it turns about (or slides along) its own z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FixedBody {
    /// The parent body's index, or [`FixedModel::WORLD`].
    parent: usize,
    prismatic: bool,
    /// The joint frame's rotation into the parent's frame (joint → parent coordinates), None when it is exactly the
    /// identity (then no 3×3 product is formed).
    rot: Option<Matrix3<f64>>,
    /// The joint frame's origin in the parent's coordinates.
    pos: Vector3<f64>,
    /// The body's spatial inertia in its own (re-framed) coordinates: mass, first moment m·c, rotational inertia
    /// about the body frame's origin.
    inertia: Inertia,
}

/// One body's quantities in a [`FixedModel`] call (world coordinates).
#[derive(Debug, Clone, Copy)]
struct BodyState {
    /// Rotation body → world and the body frame's origin.
    r: Matrix3<f64>,
    p: Vector3<f64>,
    s: Motion,
    /// The body's inertia, then its composite inertia.
    y: Inertia,
    v: Motion,
    a: Motion,
    f: Force,
}

impl BodyState {
    const ZERO: BodyState = BodyState {
        r: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        p: Vector3::new(0.0, 0.0, 0.0),
        s: Motion::ZERO,
        y: Inertia::ZERO,
        v: Motion::ZERO,
        a: Motion::ZERO,
        f: Force::ZERO,
    };
}

/// The buffers of a [`FixedModel`]'s calls, built once (zeroing them per call would cost more than the call's
/// bookkeeping).
#[derive(Debug, Clone)]
pub struct FixedWorkspace<const N: usize>([BodyState; N]);

impl<const N: usize> FixedWorkspace<N> {
    pub fn new() -> Self {
        Self([BodyState::ZERO; N])
    }
}

impl<const N: usize> Default for FixedWorkspace<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// A model of N joints laid out for the integrator's hot loop ([`super::RigidPlant`]): its bodies in an array of
/// N, each joint's frame turned once, at construction, so that its axis is its z axis (for a joint about ±x, ±y or
/// ±z a signed permutation of the coordinates, so the model's numbers are carried exactly), so that the rotation by
/// q mixes two columns of the placement and the motion subspace is a column of it. A call's buffers are a
/// [`FixedWorkspace`] of N bodies built once; results come back on the stack (SMatrix, SVector), nothing allocates.
///
/// [`FixedModel::terms`] gives M (CRBA), C q̇ + G (RNEA with q̈ = 0) and G (from the composite inertias) in one
/// forward and one backward pass, in world coordinates as [`Model`]'s algorithms; forward dynamics solves with M's
/// Cholesky factor (at n ≤ 9 fewer operations than ABA: `benches/dynamics.rs` prints both).
#[derive(Debug, Clone, PartialEq)]
pub struct FixedModel<const N: usize> {
    bodies: [FixedBody; N],
    /// The base's spatial acceleration's linear part, −g.
    a0: Vector3<f64>,
}

/// M, C q̇ + G and G of a [`FixedModel`] (M column-major, full and symmetric).
pub type FixedTerms<const N: usize> = (SMatrix<f64, N, N>, SVector<f64, N>, SVector<f64, N>);

/// A rotation A with A e_z = a for the unit axis a: for ±x, ±y, ±z a signed permutation (its columns a coordinate
/// axis u, a × u and a), else u the coordinate axis least along a, made normal to a.
fn z_to_axis(a: &Vector3<f64>) -> Matrix3<f64> {
    let u = if a.x == 0.0 && a.y == 0.0 {
        Vector3::x()
    } else if a.y == 0.0 && a.z == 0.0 {
        Vector3::y()
    } else if a.x == 0.0 && a.z == 0.0 {
        Vector3::z()
    } else {
        let k = a.iamin();
        let mut e = Vector3::zeros();
        e[k] = 1.0;
        (e - a * a.dot(&e)).normalize()
    };
    let v = a.cross(&u);
    Matrix3::from_columns(&[u, v, *a])
}

/// Aᵀ X A for a 3×3 X.
fn conjugate(a: &Matrix3<f64>, x: &Matrix3<f64>) -> Matrix3<f64> {
    a.tr_mul(&(x * a))
}

impl<const N: usize> FixedModel<N> {
    const WORLD: usize = usize::MAX;

    /// The model's bodies re-framed; None when the model has not N joints.
    pub fn new(model: &Model) -> Option<Self> {
        if model.dof() != N {
            return None;
        }
        let frames: Vec<Matrix3<f64>> = model.bodies.iter().map(|b| z_to_axis(&b.axis)).collect();
        let bodies = std::array::from_fn(|i| {
            let b = &model.bodies[i];
            let a = &frames[i];
            // The parent's re-framed coordinates are its frame's times Aₚ: x_parent = Aₚ x_parent'.
            let ap = b.parent.map_or(Matrix3::identity(), |p| frames[p]);
            let rot = ap.tr_mul(&(b.x_tree.e.transpose() * a));
            let inertia = &b.inertia;
            FixedBody {
                parent: b.parent.unwrap_or(Self::WORLD),
                prismatic: b.kind == JointKind::Prismatic,
                rot: (rot != Matrix3::identity()).then_some(rot),
                pos: ap.tr_mul(&b.x_tree.r),
                inertia: Inertia { m: inertia.m, h: a.tr_mul(&inertia.h), i: conjugate(a, &inertia.i) },
            }
        });
        Some(Self { bodies, a0: -model.gravity })
    }

    /// World placement (rotation body → world, origin) of body i, its motion subspace and its inertia in world
    /// coordinates, from its parent's placement.
    #[inline(always)]
    fn place(
        &self,
        i: usize,
        q: f64,
        parent: Option<(&Matrix3<f64>, &Vector3<f64>)>,
    ) -> (Matrix3<f64>, Vector3<f64>, Motion, Inertia) {
        let b = &self.bodies[i];
        let (mut r, mut p) = match (parent, &b.rot) {
            (Some((rp, pp)), Some(rot)) => (rp * rot, pp + rp * b.pos),
            (Some((rp, pp)), None) => (*rp, pp + rp * b.pos),
            (None, Some(rot)) => (*rot, b.pos),
            (None, None) => (Matrix3::identity(), b.pos),
        };
        let z = Vector3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]);
        let s = if b.prismatic {
            p += z * q;
            Motion::new(Vector3::zeros(), z)
        } else {
            // R Rz(q): the first two columns turn.
            let (sn, cs) = libm::sincos(q);
            for k in 0..3 {
                let (x, y) = (r[(k, 0)], r[(k, 1)]);
                r[(k, 0)] = cs * x + sn * y;
                r[(k, 1)] = cs * y - sn * x;
            }
            Motion::new(z, p.cross(&z))
        };
        // The inertia about the world origin in world coordinates: R i Rᵀ − [p]×[R h]× − [R h + m p]×[p]×.
        let y = &b.inertia;
        let m = y.m;
        let h = r * y.h;
        let ha = h + p * m;
        let ri = r * y.i;
        let diag = p.dot(&h) + ha.dot(&p);
        let entry = |j: usize, k: usize| {
            ri[(j, 0)] * r[(k, 0)] + ri[(j, 1)] * r[(k, 1)] + ri[(j, 2)] * r[(k, 2)] - h[j] * p[k] - p[j] * ha[k]
        };
        let (i01, i02, i12) = (entry(0, 1), entry(0, 2), entry(1, 2));
        let i = Matrix3::new(entry(0, 0) + diag, i01, i02, i01, entry(1, 1) + diag, i12, i02, i12, entry(2, 2) + diag);
        (r, p, s, Inertia { m, h: ha, i })
    }

    /// M(q), C(q, q̇) q̇ + G(q) and G(q) from one forward pass (placements, velocities, RNEA's forces at q̈ = 0) and
    /// one backward pass (forces and composite inertias onto the parents, M's column and G of each body).
    pub fn terms(&self, ws: &mut FixedWorkspace<N>, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> FixedTerms<N> {
        self.passes::<true>(ws, q, dq)
    }

    /// [`FixedModel::terms`], G left zero unless `GRAVITY` (forward dynamics needs only M and C q̇ + G).
    #[inline(always)]
    fn passes<const GRAVITY: bool>(
        &self,
        ws: &mut FixedWorkspace<N>,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
    ) -> FixedTerms<N> {
        let st = &mut ws.0;
        for i in 0..N {
            let p = self.bodies[i].parent;
            let (done, rest) = st.split_at_mut(i);
            let parent = done.get(p);
            let (r, x, si, yi) = self.place(i, q[i], parent.map(|b| (&b.r, &b.p)));
            let vj = si.scale(dq[i]);
            let (vi, ai) = match parent {
                Some(b) => (b.v.add(&vj), b.a.add(&b.v.cross_motion(&vj))),
                None => (vj, Motion::new(Vector3::zeros(), self.a0)),
            };
            let fi = yi.apply(&ai).add(&vi.cross_force(&yi.apply(&vi)));
            rest[0] = BodyState { r, p: x, s: si, y: yi, v: vi, a: ai, f: fi };
        }
        let mut m = SMatrix::<f64, N, N>::zeros();
        let mut bias = SVector::<f64, N>::zeros();
        let mut g = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            let (done, rest) = st.split_at_mut(i);
            let b = &rest[0];
            let si = &b.s;
            bias[i] = si.dot(&b.f);
            let yc = &b.y;
            if GRAVITY {
                // Gᵢ = Sᵢ · Yᶜᵢ (0; −g) with Y (0; a) = (h × a; m a).
                g[i] = si.w.dot(&yc.h.cross(&self.a0)) + si.v.dot(&(self.a0 * yc.m));
            }
            let fi = yc.apply(si);
            m[(i, i)] = si.dot(&fi);
            let mut j = self.bodies[i].parent;
            while let Some(a) = done.get(j) {
                let mij = a.s.dot(&fi);
                m[(i, j)] = mij;
                m[(j, i)] = mij;
                j = self.bodies[j].parent;
            }
            if let Some(pb) = done.get_mut(self.bodies[i].parent) {
                pb.f = pb.f.add(&b.f);
                pb.y = pb.y.add(yc);
            }
        }
        (m, bias, g)
    }

    /// Forward dynamics q̈ = M⁻¹(τ − C q̇ − G) by [`FixedModel::terms`] and [`solve_spd`].
    pub fn forward_dynamics(
        &self,
        ws: &mut FixedWorkspace<N>,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let (m, bias, _) = self.passes::<false>(ws, q, dq);
        solve_spd(&m, tau - bias)
    }

    /// Potential energy −Σ mᵢ g·cᵢ (world positions of the centres of mass).
    pub fn potential_energy(&self, ws: &mut FixedWorkspace<N>, q: &SVector<f64, N>) -> f64 {
        let st = &mut ws.0;
        let mut e = 0.0;
        for i in 0..N {
            let (done, rest) = st.split_at_mut(i);
            let parent = done.get(self.bodies[i].parent).map(|b| (&b.r, &b.p));
            let (r, x, _, y) = self.place(i, q[i], parent);
            e += self.a0.dot(&y.h);
            (rest[0].r, rest[0].p) = (r, x);
        }
        e
    }
}

/// x = M⁻¹ b for a symmetric positive definite M (N × N, on the stack) by its Cholesky factor; non-finite when M is
/// not positive definite.
#[inline]
pub fn solve_spd<const N: usize>(m: &SMatrix<f64, N, N>, mut b: SVector<f64, N>) -> SVector<f64, N> {
    // The lower triangle of L (M = L Lᵀ) over a copy of M, column j below the diagonal from column j of M.
    let mut l = *m;
    for j in 0..N {
        let (done, rest) = l.as_mut_slice().split_at_mut(j * N);
        let col = &mut rest[..N];
        for k in 0..j {
            let lk = &done[k * N..k * N + N];
            let ljk = lk[j];
            for i in j..N {
                col[i] -= lk[i] * ljk;
            }
        }
        let d = col[j];
        let d = if d > 0.0 { d.sqrt() } else { f64::NAN };
        col[j] = d;
        let inv = 1.0 / d;
        for x in &mut col[j + 1..] {
            *x *= inv;
        }
    }
    let l = l.as_slice();
    // L y = b, then Lᵀ x = y.
    for j in 0..N {
        let col = &l[j * N..j * N + N];
        let x = b[j] / col[j];
        b[j] = x;
        for i in j + 1..N {
            b[i] -= col[i] * x;
        }
    }
    for j in (0..N).rev() {
        let col = &l[j * N..j * N + N];
        let mut x = b[j];
        for i in j + 1..N {
            x -= col[i] * b[i];
        }
        b[j] = x / col[j];
    }
    b
}

#[cfg(test)]
mod tests {
    use nalgebra::Matrix3;

    use super::*;
    use crate::rigid::spatial::rpy;

    /// The joint motion specialised by axis is the general one (`model::joint_transform`, Rodrigues, composed with
    /// the joint frame's placement; S in world coordinates by X⁻¹) for each signed coordinate axis and a general one.
    #[test]
    fn joint_motion_by_axis_is_the_general_transform() {
        let t = Transform { e: rpy(0.3, -0.7, 1.1), r: Vector3::new(0.2, -0.5, 0.9) };
        let mut axes: Vec<Vector3<f64>> = Vec::new();
        for k in 0..3 {
            for sign in [1.0, -1.0] {
                let mut a = Vector3::zeros();
                a[k] = sign;
                axes.push(a);
            }
        }
        axes.push(Vector3::new(0.3, -0.5, 0.8).normalize());
        for kind in [JointKind::Revolute, JointKind::Continuous, JointKind::Prismatic] {
            for axis in &axes {
                let body = Body {
                    name: "j".into(),
                    kind,
                    limits: Default::default(),
                    parent: None,
                    x_tree: Transform::IDENTITY,
                    axis: *axis,
                    inertia: Inertia::from_com(1.0, Vector3::zeros(), Matrix3::identity()),
                };
                for q in [-2.5, -0.4, 0.0, 0.7, 3.0] {
                    let (x, s) = joint_motion(&body, q, t);
                    let expected = joint_transform(kind, axis, q).after(&t);
                    let local = match kind {
                        JointKind::Prismatic => Motion::new(Vector3::zeros(), *axis),
                        _ => Motion::new(*axis, Vector3::zeros()),
                    };
                    let s_expected = expected.inv_apply_motion(&local);
                    let what = format!("{kind:?} about {axis:?} at {q}");
                    assert!((x.e - expected.e).amax() < 1e-15, "{what}: E {} vs {}", x.e, expected.e);
                    assert!((x.r - expected.r).amax() < 1e-15, "{what}: r");
                    assert!((s.to_vector() - s_expected.to_vector()).amax() < 1e-15, "{what}: S");
                }
            }
        }
    }
}
