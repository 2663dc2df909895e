//! Spatial (6-D) vectors and Plücker transforms in Featherstone's convention (Rigid Body Dynamics Algorithms, ch. 2):
//! a motion is [ω; v], a force [n; f], both in a body's own coordinates, with v and n taken at the body frame's origin.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// A spatial motion vector [ω; v] (angular velocity, linear velocity of the point at the frame's origin).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    pub w: Vector3<f64>,
    pub v: Vector3<f64>,
}

/// A spatial force vector [n; f] (moment about the frame's origin, force).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    pub n: Vector3<f64>,
    pub f: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion { w: Vector3::new(0.0, 0.0, 0.0), v: Vector3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn new(w: Vector3<f64>, v: Vector3<f64>) -> Self {
        Self { w, v }
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion { w: self.w * s, v: self.v * s }
    }

    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion { w: self.w + o.w, v: self.v + o.v }
    }

    /// The motion cross product self ×ₘ m (Featherstone's crm(self)·m).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion { w: self.w.cross(&m.w), v: self.w.cross(&m.v) + self.v.cross(&m.w) }
    }

    /// The force cross product self ×_f f (Featherstone's crf(self)·f = −crm(self)ᵀ·f).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force { n: self.w.cross(&f.n) + self.v.cross(&f.f), f: self.w.cross(&f.f) }
    }

    /// The power pairing m · f = ω·n + v·f.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.w.dot(&f.n) + self.v.dot(&f.f)
    }

    #[inline]
    pub fn to_vector(self) -> Vector6<f64> {
        Vector6::new(self.w.x, self.w.y, self.w.z, self.v.x, self.v.y, self.v.z)
    }

    #[inline]
    pub fn from_vector(x: &Vector6<f64>) -> Self {
        Self { w: Vector3::new(x[0], x[1], x[2]), v: Vector3::new(x[3], x[4], x[5]) }
    }
}

impl Force {
    pub const ZERO: Force = Force { n: Vector3::new(0.0, 0.0, 0.0), f: Vector3::new(0.0, 0.0, 0.0) };

    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force { n: self.n + o.n, f: self.f + o.f }
    }

    #[inline]
    pub fn to_vector(self) -> Vector6<f64> {
        Vector6::new(self.n.x, self.n.y, self.n.z, self.f.x, self.f.y, self.f.z)
    }

    #[inline]
    pub fn from_vector(x: &Vector6<f64>) -> Self {
        Self { n: Vector3::new(x[0], x[1], x[2]), f: Vector3::new(x[3], x[4], x[5]) }
    }
}

/// The Plücker transform from frame A to frame B: `e` takes A coordinates to B coordinates and `r` is B's origin in
/// A coordinates, so a point maps as p_B = e (p_A − r) (Featherstone's X = rot(E) xlt(r)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    pub e: Matrix3<f64>,
    pub r: Vector3<f64>,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// [a]×, the matrix of a × ·.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The rotation R(a, θ) = cos θ 1 + sin θ [a]× + (1 − cos θ) a aᵀ about the unit axis a (Rodrigues), taking the
/// rotated frame's coordinates to the fixed frame's.
#[inline]
pub fn axis_angle(a: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let (s, c) = libm::sincos(theta);
    let t = 1.0 - c;
    let (x, y, z) = (a.x, a.y, a.z);
    Matrix3::new(
        c + t * x * x,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        c + t * y * y,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        c + t * z * z,
    )
}

/// URDF's roll-pitch-yaw: R = R_z(yaw) R_y(pitch) R_x(roll), taking child coordinates to parent coordinates.
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = libm::sincos(roll);
    let (sp, cp) = libm::sincos(pitch);
    let (sy, cy) = libm::sincos(yaw);
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

impl Transform {
    pub const IDENTITY: Transform =
        Transform { e: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), r: Vector3::new(0.0, 0.0, 0.0) };

    /// A child frame placed in its parent as URDF's `<origin xyz rpy>` says: p_parent = R p_child + xyz; the result
    /// is the transform parent → child.
    pub fn from_origin(xyz: Vector3<f64>, rotation_child_to_parent: Matrix3<f64>) -> Self {
        Self { e: rotation_child_to_parent.transpose(), r: xyz }
    }

    /// X m: a motion in A coordinates expressed in B coordinates.
    #[inline]
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        Motion { w: self.e * m.w, v: self.e * (m.v - self.r.cross(&m.w)) }
    }

    /// X⁻¹ m: a motion in B coordinates expressed in A coordinates.
    #[inline]
    pub fn inv_apply_motion(&self, m: &Motion) -> Motion {
        let w = self.e.tr_mul(&m.w);
        Motion { w, v: self.e.tr_mul(&m.v) + self.r.cross(&w) }
    }

    /// X* f: a force in A coordinates expressed in B coordinates.
    #[inline]
    pub fn apply_force(&self, f: &Force) -> Force {
        Force { n: self.e * (f.n - self.r.cross(&f.f)), f: self.e * f.f }
    }

    /// Xᵀ f = (X*)⁻¹ f: a force in B coordinates expressed in A coordinates.
    #[inline]
    pub fn inv_apply_force(&self, f: &Force) -> Force {
        let ff = self.e.tr_mul(&f.f);
        Force { n: self.e.tr_mul(&f.n) + self.r.cross(&ff), f: ff }
    }

    /// The composition `self ∘ first`: first A → B, then (self) B → C, giving A → C.
    #[inline]
    pub fn after(&self, first: &Transform) -> Transform {
        Transform { e: self.e * first.e, r: first.r + first.e.tr_mul(&self.r) }
    }

    /// The 6×6 motion-transform matrix [E 0; −E[r]× E].
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let erx = -self.e * skew(&self.r);
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.e);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&erx);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.e);
        x
    }
}

/// A rigid body's spatial inertia in its own frame: mass m, first moment h = m c (c the centre of mass) and the
/// rotational inertia `i` about the frame's origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    pub m: f64,
    pub h: Vector3<f64>,
    pub i: Matrix3<f64>,
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        m: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From the mass, the centre of mass c and the rotational inertia about c, all in the body frame:
    /// i = I_c + m([c]×[c]×ᵀ).
    pub fn from_com(m: f64, c: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let cx = skew(&c);
        Self { m, h: c * m, i: i_com + cx * cx.transpose() * m }
    }

    /// I v.
    #[inline]
    pub fn apply(&self, v: &Motion) -> Force {
        Force { n: self.i * v.w + self.h.cross(&v.v), f: v.v * self.m - self.h.cross(&v.w) }
    }

    #[inline]
    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia { m: self.m + o.m, h: self.h + o.h, i: self.i + o.i }
    }

    /// Xᵀ I X: this inertia, given in B coordinates, expressed in A coordinates, for X: A → B. The rotational part
    /// Eᵀ i E + shift is symmetric: its upper triangle is computed and mirrored.
    #[inline]
    pub fn transformed_back(&self, x: &Transform) -> Inertia {
        let (e, r, m) = (&x.e, &x.r, self.m);
        let h = e.tr_mul(&self.h);
        let ha = h + r * m;
        let b = self.i * e;
        // −[r]×[h]× − [hₐ]×[r]×, with [a]×[b]× = b aᵀ − (a·b) 1: (r·h + hₐ·r) δⱼₖ − hⱼrₖ − rⱼhₐₖ.
        let diag = r.dot(&h) + ha.dot(r);
        let entry = |j: usize, k: usize| {
            e[(0, j)] * b[(0, k)] + e[(1, j)] * b[(1, k)] + e[(2, j)] * b[(2, k)] - h[j] * r[k] - r[j] * ha[k]
        };
        let (i01, i02, i12) = (entry(0, 1), entry(0, 2), entry(1, 2));
        let i = Matrix3::new(entry(0, 0) + diag, i01, i02, i01, entry(1, 1) + diag, i12, i02, i12, entry(2, 2) + diag);
        Inertia { m, h: ha, i }
    }

    /// The 6×6 matrix [i [h]×; [h]×ᵀ m1].
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        let hx = skew(&self.h);
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i);
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        a.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(&(Matrix3::identity() * self.m));
        a
    }
}

/// A symmetric 6×6 spatial inertia [a b; bᵀ c] (a, c symmetric), the articulated-body inertia of ABA: kept as its
/// 3×3 blocks, so that its transform costs 3×3 products.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymInertia6 {
    pub a: Matrix3<f64>,
    pub b: Matrix3<f64>,
    pub c: Matrix3<f64>,
}

impl SymInertia6 {
    pub const ZERO: SymInertia6 = SymInertia6 {
        a: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        c: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A rigid body's inertia: a = i, b = [h]×, c = m 1.
    pub fn from_inertia(i: &Inertia) -> Self {
        Self { a: i.i, b: skew(&i.h), c: Matrix3::identity() * i.m }
    }

    /// I v.
    #[inline]
    pub fn apply(&self, v: &Motion) -> Force {
        Force { n: self.a * v.w + self.b * v.v, f: self.b.tr_mul(&v.w) + self.c * v.v }
    }

    /// I − u uᵀ / d for u = (un; uf) a force vector.
    #[inline]
    pub fn minus_outer(&self, u: &Force, d: f64) -> Self {
        let (n, f) = (u.n / d, u.f / d);
        Self { a: self.a - n * u.n.transpose(), b: self.b - n * u.f.transpose(), c: self.c - f * u.f.transpose() }
    }

    /// self += o − u uᵀ k (ABA's articulated inertia of a child, reduced by its joint, added to its parent's),
    /// without forming the reduced inertia.
    #[inline]
    pub fn add_reduced(&mut self, o: &SymInertia6, u: &Force, k: f64) {
        let (n, f) = (u.n * k, u.f * k);
        for c in 0..3 {
            for r in 0..3 {
                self.a[(r, c)] += o.a[(r, c)] - n[r] * u.n[c];
                self.b[(r, c)] += o.b[(r, c)] - n[r] * u.f[c];
                self.c[(r, c)] += o.c[(r, c)] - f[r] * u.f[c];
            }
        }
    }

    #[inline]
    pub fn add_assign(&mut self, o: &SymInertia6) {
        self.a += o.a;
        self.b += o.b;
        self.c += o.c;
    }

    /// Xᵀ I X: this inertia, given in B coordinates, expressed in A coordinates, for X: A → B. With X = rot(E)·xlt(r)
    /// and I' = rot(E)ᵀ I rot(E) = [a' b'; b'ᵀ c']: [a' − b'[r]× + [r]×b'ᵀ − [r]×c'[r]×, b' + [r]×c'; ·, c'].
    #[inline]
    pub fn transformed_back(&self, x: &Transform) -> Self {
        let et = x.e.transpose();
        let a = et * self.a * x.e;
        let b = et * self.b * x.e;
        let c = et * self.c * x.e;
        let rx = skew(&x.r);
        let rc = rx * c;
        let br = b * rx;
        // [r]× b'ᵀ = −(b' [r]×)ᵀ.
        Self { a: a - br - br.transpose() - rc * rx, b: b + rc, c }
    }

    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.a);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&self.b);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.b.transpose());
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.c);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> (Transform, Motion, Force, Inertia) {
        let x = Transform { e: rpy(0.3, -0.7, 1.1), r: Vector3::new(0.2, -0.5, 0.9) };
        let m = Motion::new(Vector3::new(0.1, 2.0, -0.3), Vector3::new(-1.0, 0.4, 0.8));
        let f = Force { n: Vector3::new(0.5, -0.2, 1.5), f: Vector3::new(2.0, 0.1, -0.7) };
        let i = Inertia::from_com(
            2.5,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::new(0.3, 0.01, -0.02, 0.01, 0.2, 0.03, -0.02, 0.03, 0.25),
        );
        (x, m, f, i)
    }

    fn close(a: &Vector6<f64>, b: &Vector6<f64>) -> bool {
        (a - b).amax() < 1e-13 * (1.0 + b.amax())
    }

    #[test]
    fn transforms_agree_with_their_matrices() {
        let (x, m, f, _) = sample();
        let xm = x.to_matrix();
        assert!(close(&x.apply_motion(&m).to_vector(), &(xm * m.to_vector())));
        let inv = xm.try_inverse().expect("invertible");
        assert!(close(&x.inv_apply_motion(&m).to_vector(), &(inv * m.to_vector())));
        assert!(close(&x.apply_force(&f).to_vector(), &(inv.transpose() * f.to_vector())));
        assert!(close(&x.inv_apply_force(&f).to_vector(), &(xm.transpose() * f.to_vector())));
        // The power m·f is frame independent.
        assert!((x.apply_motion(&m).dot(&x.apply_force(&f)) - m.dot(&f)).abs() < 1e-13);
    }

    #[test]
    fn composition_and_inertia_transform() {
        let (x, m, _, i) = sample();
        let y = Transform { e: axis_angle(&Vector3::new(0.0, 0.6, 0.8), 0.4), r: Vector3::new(-0.3, 0.1, 0.2) };
        let xy = y.after(&x);
        assert!(close(&xy.apply_motion(&m).to_vector(), &(y.to_matrix() * x.to_matrix() * m.to_vector())));
        let back = i.transformed_back(&x).to_matrix();
        let expected = x.to_matrix().transpose() * i.to_matrix() * x.to_matrix();
        assert!((back - expected).amax() < 1e-13);
        assert!(close(&i.apply(&m).to_vector(), &(i.to_matrix() * m.to_vector())));
        // The articulated form: the same transform, and I − u uᵀ/d.
        let s6 = SymInertia6::from_inertia(&i);
        assert!((s6.to_matrix() - i.to_matrix()).amax() == 0.0);
        let u = s6.apply(&m);
        let reduced = s6.minus_outer(&u, 2.0);
        let expected6 = i.to_matrix() - u.to_vector() * u.to_vector().transpose() / 2.0;
        assert!((reduced.to_matrix() - expected6).amax() < 1e-13);
        let back6 = reduced.transformed_back(&x).to_matrix();
        assert!((back6 - x.to_matrix().transpose() * expected6 * x.to_matrix()).amax() < 1e-12);
        assert!(close(&reduced.apply(&m).to_vector(), &(expected6 * m.to_vector())));
        // crf(v) = −crm(v)ᵀ: (v ×ₘ u)·f = −u·(v ×_f f).
        let u = Motion::new(Vector3::new(0.3, 0.2, -0.1), Vector3::new(0.0, 1.0, 2.0));
        let f = i.apply(&u);
        assert!((m.cross_motion(&u).dot(&f) + u.dot(&m.cross_force(&f))).abs() < 1e-13);
    }

    #[test]
    fn axis_angle_is_rodrigues() {
        let a = Vector3::new(0.3, -0.5, 0.8).normalize();
        let k = skew(&a);
        let expected = Matrix3::identity() + k * libm::sin(0.9) + k * k * (1.0 - libm::cos(0.9));
        assert!((axis_angle(&a, 0.9) - expected).amax() < 1e-15);
        // It rotates: a is fixed, and a vector normal to a turns by θ.
        assert!((axis_angle(&a, 0.9) * a - a).amax() < 1e-15);
        let z = axis_angle(&Vector3::z(), 0.5) * Vector3::x();
        assert!((z - Vector3::new(libm::cos(0.5), libm::sin(0.5), 0.0)).amax() < 1e-16);
    }

    #[test]
    fn rpy_is_z_y_x() {
        let r = rpy(0.3, -0.7, 1.1);
        let z = axis_angle(&Vector3::z(), 1.1);
        let y = axis_angle(&Vector3::y(), -0.7);
        let x = axis_angle(&Vector3::x(), 0.3);
        assert!((r - z * y * x).amax() < 1e-15);
    }
}
