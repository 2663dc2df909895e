//! The bridge from a rigid-body [`Model`] with a runtime joint count to the integrator's and controllers'
//! [`Plant<N>`] with a compile-time N: [`RigidPlant::<N>::new`] checks that the model has N joints and lays it out
//! as a [`FixedModel<N>`] (bodies in arrays of N, joints re-framed about their z axes); the plant keeps its
//! [`FixedWorkspace`] in a `RefCell` (one plant per run, as the integrator uses it: `Send`, not `Sync`).

use std::cell::RefCell;

use nalgebra::SVector;

use super::algorithms::{FixedModel, FixedWorkspace, solve_spd};
use super::model::Model;
use crate::plant::{Plant, Terms};

/// A [`Model`] of N joints as a [`Plant<N>`].
#[derive(Debug, Clone)]
pub struct RigidPlant<const N: usize> {
    model: Model,
    fixed: FixedModel<N>,
    ws: RefCell<FixedWorkspace<N>>,
}

/// The model's joint count is not the plant's N.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the model has {model} joints, the plant expects {expected}")]
pub struct JointCountMismatch {
    pub model: usize,
    pub expected: usize,
}

impl<const N: usize> RigidPlant<N> {
    pub fn new(model: Model) -> Result<Self, JointCountMismatch> {
        let Some(fixed) = FixedModel::<N>::new(&model) else {
            return Err(JointCountMismatch { model: model.dof(), expected: N });
        };
        Ok(Self { model, fixed, ws: RefCell::new(FixedWorkspace::new()) })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
}

impl<const N: usize> PartialEq for RigidPlant<N> {
    /// Two plants are equal when their models are (the fixed layout is a function of the model, the workspace carries no state between calls).
    fn eq(&self, other: &Self) -> bool {
        self.model == other.model
    }
}

impl<const N: usize> Plant<N> for RigidPlant<N> {
    /// M (CRBA), C q̇ + G (RNEA with q̈ = 0) and G (from CRBA's composite inertias) from one forward and one
    /// backward pass ([`FixedModel::terms`]); C q̇ is the difference of the last two.
    #[inline]
    fn terms(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> Terms<N> {
        let (m, bias, g) = self.fixed.terms(&mut self.ws.borrow_mut(), q, dq);
        (m, bias - g, g)
    }

    /// Cholesky of M (on the stack); non-finite when M is not positive definite.
    #[inline]
    fn acceleration_from(&self, (m, cq, g): &Terms<N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        solve_spd(m, f - cq - g)
    }

    /// Forward dynamics by M and C q̇ + G from one pass and a Cholesky solve ([`FixedModel::forward_dynamics`]:
    /// fewer instructions than ABA at n ≤ 9 in this layout, `benches/dynamics.rs`).
    #[inline]
    fn acceleration(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        self.fixed.forward_dynamics(&mut self.ws.borrow_mut(), q, dq, f)
    }

    fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        self.fixed.potential_energy(&mut self.ws.borrow_mut(), q)
    }
}
