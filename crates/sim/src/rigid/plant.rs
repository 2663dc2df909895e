//! The bridge from a rigid-body [`Model`] with a runtime joint count to the integrator's and controllers'
//! [`Plant<N>`] with a compile-time N: [`RigidPlant::<N>::new`] checks that the model has N joints, and the plant
//! keeps its [`Workspace`] in a `RefCell` (one plant per run, as the integrator uses it: `Send`, not `Sync`).

use std::cell::RefCell;

use nalgebra::{SMatrix, SVector};

use super::algorithms::Workspace;
use super::model::Model;
use crate::plant::{Plant, Terms};

#[derive(Debug, Clone)]
struct Scratch {
    ws: Workspace,
}

/// A [`Model`] of N joints as a [`Plant<N>`].
#[derive(Debug, Clone)]
pub struct RigidPlant<const N: usize> {
    model: Model,
    scratch: RefCell<Scratch>,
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
        if model.dof() != N {
            return Err(JointCountMismatch { model: model.dof(), expected: N });
        }
        let scratch = Scratch { ws: Workspace::new(&model) };
        Ok(Self { model, scratch: RefCell::new(scratch) })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
}

impl<const N: usize> PartialEq for RigidPlant<N> {
    /// Two plants are equal when their models are (the scratch buffers carry no state between calls).
    fn eq(&self, other: &Self) -> bool {
        self.model == other.model
    }
}

impl<const N: usize> Plant<N> for RigidPlant<N> {
    /// M (CRBA), C q̇ + G (RNEA with q̈ = 0) and G (from CRBA's composite inertias) from one kinematics pass
    /// ([`Model::mass_bias_gravity`]); C q̇ is the difference of the last two.
    fn terms(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> Terms<N> {
        let s = &mut *self.scratch.borrow_mut();
        let mut m = SMatrix::<f64, N, N>::zeros();
        let mut bias = SVector::<f64, N>::zeros();
        let mut g = SVector::<f64, N>::zeros();
        self.model.mass_bias_gravity(
            &mut s.ws,
            q.as_slice(),
            dq.as_slice(),
            m.as_mut_slice(),
            bias.as_mut_slice(),
            g.as_mut_slice(),
        );
        (m, bias - g, g)
    }

    /// Cholesky of M (on the stack); non-finite when M is not positive definite.
    fn acceleration_from(&self, (m, cq, g): &Terms<N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        let r = f - cq - g;
        match m.cholesky() {
            Some(c) => c.solve(&r),
            None => SVector::repeat(f64::NAN),
        }
    }

    /// Forward dynamics by ABA, without forming M (fewer instructions than M and C q̇ + G from one kinematics pass
    /// and a Cholesky solve at 6 and 7 joints, about the same at 2: `benches/dynamics.rs`).
    fn acceleration(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>, f: &SVector<f64, N>) -> SVector<f64, N> {
        let s = &mut *self.scratch.borrow_mut();
        let mut ddq = SVector::<f64, N>::zeros();
        self.model.aba(&mut s.ws, q.as_slice(), dq.as_slice(), f.as_slice(), ddq.as_mut_slice());
        ddq
    }

    fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        let s = &mut *self.scratch.borrow_mut();
        self.model.potential_energy(&mut s.ws, q.as_slice())
    }
}
