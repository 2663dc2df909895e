//! Euler–Lagrange plants M(q) q̈ + C(q, q̇) q̇ + G(q) = τ + d (paper Eq. 6), and the paper's 2-DOF manipulator
//! (Section 5, Table 1). Units: rad, rad/s, N·m, kg, m.
//!
//! The paper prints C(q, q̇) as a vector [C₁, C₂]; it is the vector C(q, q̇) q̇ (with it the unforced plant conserves
//! energy, which a test checks). M₁₁ is offered as printed, m₁r₁² + m₁(r₁² + l₁²) + 2cos(q₂)m₂l₁r₂ + J₁ + J₂, and in the
//! textbook form with m₂(l₁² + r₂²) in place of m₁(r₁² + l₁²); both are symmetric positive definite and differ by a
//! constant, so both satisfy the skew symmetry of Ṁ − 2C.

use nalgebra::{SMatrix, SVector};

/// M(q), the Coriolis and centripetal vector C(q, q̇) q̇ and G(q) at one state.
pub type Terms<const N: usize> = (SMatrix<f64, N, N>, SVector<f64, N>, SVector<f64, N>);

/// An n-DOF Euler–Lagrange plant, as the integrator and the controllers see it. They are generic over it (static
/// dispatch), so a plant's closed forms inline into the hot loop.
pub trait Plant<const N: usize> {
    /// M(q) (symmetric positive definite), the Coriolis and centripetal vector C(q, q̇) q̇ and the gravity vector
    /// G(q) = ∂P/∂q, at once, so that a plant can share work (trigonometry, recursions) between them: what a
    /// model-based controller needs at each control step.
    fn terms(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> Terms<N>;

    /// q̈ = M⁻¹(f − C q̇ − G) from the terms at a state, for the generalised force f = τ + d. M is positive definite
    /// for a valid plant; were it not, the result is non-finite and the run ends with [`crate::SimError::NonFinite`].
    fn acceleration_from(&self, terms: &Terms<N>, f: &SVector<f64, N>) -> SVector<f64, N>;

    /// q̈ = M⁻¹(q) (f − C(q, q̇) q̇ − G(q)): what the integrator calls at each RK4 stage.
    #[inline]
    fn acceleration(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        self.acceleration_from(&self.terms(q, dq), f)
    }

    /// Potential energy P(q), with G = ∂P/∂q: for the energy balance of [`crate::run::energy`].
    fn potential_energy(&self, q: &SVector<f64, N>) -> f64;
}

/// Which M₁₁ the two-link model uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InertiaModel {
    /// As printed in Section 5: m₁r₁² + m₁(r₁² + l₁²) + 2cos(q₂)m₂l₁r₂ + J₁ + J₂.
    #[default]
    AsPrinted,
    /// Textbook: m₁r₁² + m₂(l₁² + r₂²) + 2cos(q₂)m₂l₁r₂ + J₁ + J₂.
    Textbook,
}

/// Table 1 parameters of the 2-DOF arm. `l2` does not enter the printed model; it is kept for completeness.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoLinkParams {
    pub m1: f64,
    pub m2: f64,
    pub r1: f64,
    pub r2: f64,
    pub l1: f64,
    pub l2: f64,
    pub j1: f64,
    pub j2: f64,
    pub g: f64,
}

impl Default for TwoLinkParams {
    /// Table 1 (m₁ is link 1's mass; the table's "mass of link 2" for m₁ is a typo).
    fn default() -> Self {
        Self { m1: 0.4, m2: 1.2, r1: 0.5, r2: 0.85, l1: 1.0, l2: 1.0, j1: 5.0, j2: 5.0, g: 9.8 }
    }
}

/// The paper's 2-DOF manipulator, with its constant groups precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoLink {
    pub params: TwoLinkParams,
    pub inertia_model: InertiaModel,
    /// Constant part of M₁₁.
    a11: f64,
    /// m₂ l₁ r₂: the coefficient of cos q₂ in M₁₂ (twice it in M₁₁) and of sin q₂ in C.
    b: f64,
    /// M₂₂ = m₂r₂² + J₂, also the constant part of M₁₂.
    c22: f64,
    /// (m₁r₁ + m₂l₁) g.
    g1: f64,
    /// m₂ r₂ g.
    g2: f64,
}

impl TwoLink {
    pub fn new(params: TwoLinkParams, inertia_model: InertiaModel) -> Self {
        let p = params;
        let a11 = match inertia_model {
            InertiaModel::AsPrinted => p.m1 * p.r1 * p.r1 + p.m1 * (p.r1 * p.r1 + p.l1 * p.l1) + p.j1 + p.j2,
            InertiaModel::Textbook => p.m1 * p.r1 * p.r1 + p.m2 * (p.l1 * p.l1 + p.r2 * p.r2) + p.j1 + p.j2,
        };
        Self {
            params,
            inertia_model,
            a11,
            b: p.m2 * p.l1 * p.r2,
            c22: p.m2 * p.r2 * p.r2 + p.j2,
            g1: (p.m1 * p.r1 + p.m2 * p.l1) * p.g,
            g2: p.m2 * p.r2 * p.g,
        }
    }

    /// The paper's arm with Table 1 parameters and M₁₁ as printed.
    pub fn paper() -> Self {
        Self::new(TwoLinkParams::default(), InertiaModel::AsPrinted)
    }
}

impl Plant<2> for TwoLink {
    /// M, C q̇ and G sharing the trigonometry: the hot path of the controllers.
    #[inline]
    fn terms(&self, q: &SVector<f64, 2>, dq: &SVector<f64, 2>) -> Terms<2> {
        // libm (pure Rust) rather than the platform libm: faster here, and the same bits on every machine.
        let (s1, c1) = libm::sincos(q[0]);
        let (s2, c2) = libm::sincos(q[1]);
        let c12 = c1 * c2 - s1 * s2;
        let m12 = self.c22 + self.b * c2;
        let m = SMatrix::<f64, 2, 2>::new(self.a11 + 2.0 * self.b * c2, m12, m12, self.c22);
        let h = self.b * s2;
        let cq = SVector::<f64, 2>::new(-h * dq[0] * dq[1] - h * (dq[0] + dq[1]) * dq[1], h * dq[0] * dq[0]);
        let g = SVector::<f64, 2>::new(c1 * self.g1 + c12 * self.g2, c12 * self.g2);
        (m, cq, g)
    }

    /// The closed-form 2×2 solve (M is positive definite, so det > 0): the hot path of the integrator.
    #[inline]
    fn acceleration_from(&self, (m, cq, g): &Terms<2>, f: &SVector<f64, 2>) -> SVector<f64, 2> {
        let r = f - cq - g;
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        SVector::<f64, 2>::new((m[(1, 1)] * r[0] - m[(0, 1)] * r[1]) / det, (m[(0, 0)] * r[1] - m[(1, 0)] * r[0]) / det)
    }

    /// P = (m₁r₁ + m₂l₁) g sin q₁ + m₂r₂ g sin(q₁ + q₂): the potential whose gradient is the printed G.
    fn potential_energy(&self, q: &SVector<f64, 2>) -> f64 {
        self.g1 * libm::sin(q[0]) + self.g2 * libm::sin(q[0] + q[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn mass(arm: &TwoLink, q: &SVector<f64, 2>) -> SMatrix<f64, 2, 2> {
        arm.terms(q, &SVector::zeros()).0
    }
    fn coriolis(arm: &TwoLink, q: &SVector<f64, 2>, dq: &SVector<f64, 2>) -> SVector<f64, 2> {
        arm.terms(q, dq).1
    }
    fn gravity(arm: &TwoLink, q: &SVector<f64, 2>) -> SVector<f64, 2> {
        arm.terms(q, &SVector::zeros()).2
    }

    proptest! {
        #[test]
        fn mass_is_symmetric_positive_definite(q1 in -10.0..10.0f64, q2 in -10.0..10.0f64, textbook in any::<bool>()) {
            let model = if textbook { InertiaModel::Textbook } else { InertiaModel::AsPrinted };
            let arm = TwoLink::new(TwoLinkParams::default(), model);
            let m = mass(&arm, &SVector::<f64, 2>::new(q1, q2));
            prop_assert_eq!(m[(0, 1)], m[(1, 0)]);
            prop_assert!(m[(0, 0)] > 0.0);
            prop_assert!(m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)] > 0.0);
        }

        /// Ṁ − 2C is skew symmetric: q̇ᵀ(Ṁ q̇ − 2 C q̇) = 0, i.e. ½ q̇ᵀṀq̇ = q̇ᵀ(Cq̇).
        #[test]
        fn passivity_identity(q2 in -4.0..4.0f64, dq1 in -3.0..3.0f64, dq2 in -3.0..3.0f64) {
            let arm = TwoLink::paper();
            let q = SVector::<f64, 2>::new(0.3, q2);
            let dq = SVector::<f64, 2>::new(dq1, dq2);
            let eps = 1e-6;
            let mdot = (mass(&arm, &(q + dq * eps)) - mass(&arm, &(q - dq * eps))) / (2.0 * eps);
            let lhs = 0.5 * dq.dot(&(mdot * dq));
            let rhs = dq.dot(&coriolis(&arm, &q, &dq));
            prop_assert!((lhs - rhs).abs() < 1e-6 * (1.0 + lhs.abs()));
        }

        /// G is the gradient of the potential energy.
        #[test]
        fn gravity_is_gradient_of_potential(q1 in -4.0..4.0f64, q2 in -4.0..4.0f64) {
            let arm = TwoLink::paper();
            let q = SVector::<f64, 2>::new(q1, q2);
            let eps = 1e-6;
            for i in 0..2 {
                let mut e = SVector::<f64, 2>::zeros();
                e[i] = eps;
                let num = (arm.potential_energy(&(q + e)) - arm.potential_energy(&(q - e))) / (2.0 * eps);
                prop_assert!((num - gravity(&arm, &q)[i]).abs() < 1e-6);
            }
        }

        #[test]
        fn closed_form_solve_matches_cholesky(q1 in -4.0..4.0f64, q2 in -4.0..4.0f64, f1 in -50.0..50.0f64, f2 in -50.0..50.0f64) {
            let arm = TwoLink::paper();
            let q = SVector::<f64, 2>::new(q1, q2);
            let dq = SVector::<f64, 2>::new(0.7, -1.1);
            let f = SVector::<f64, 2>::new(f1, f2);
            let rhs = f - coriolis(&arm, &q, &dq) - gravity(&arm, &q);
            let reference = mass(&arm, &q).cholesky().map(|c| c.solve(&rhs));
            prop_assert!(reference.is_some());
            if let Some(reference) = reference {
                prop_assert!((arm.acceleration(&q, &dq, &f) - reference).norm() < 1e-12 * (1.0 + reference.norm()));
            }
        }
    }

    #[test]
    fn textbook_and_printed_differ_by_the_documented_constant() {
        let p = TwoLinkParams::default();
        let a = mass(&TwoLink::new(p, InertiaModel::AsPrinted), &SVector::<f64, 2>::new(0.0, 0.4));
        let b = mass(&TwoLink::new(p, InertiaModel::Textbook), &SVector::<f64, 2>::new(0.0, 0.4));
        let expected = p.m2 * (p.l1 * p.l1 + p.r2 * p.r2) - p.m1 * (p.r1 * p.r1 + p.l1 * p.l1);
        assert!((b[(0, 0)] - a[(0, 0)] - expected).abs() < 1e-12);
        assert_eq!(a[(0, 1)], b[(0, 1)]);
        assert_eq!(a[(1, 1)], b[(1, 1)]);
    }
}
