//! Rigid-body dynamics of a kinematic tree (serial or branched arm): spatial algebra, the model built from a
//! link/joint description (fixed and locked joints merged), Featherstone's RNEA, CRBA and ABA, and the bridge to
//! the integrator's [`crate::plant::Plant`]. No I/O: parsing URDF is the `foftsim-urdf` crate's job.

pub mod algorithms;
pub mod kinematics;
pub mod model;
pub mod plant;
pub mod spatial;

pub use algorithms::{FixedModel, FixedWorkspace, Workspace, cholesky_solve_in_place, solve_spd};
pub use model::{Body, JointDesc, JointKind, Limits, LinkDesc, Model, ModelError, TreeDesc};
pub use plant::{JointCountMismatch, RigidPlant};
pub use spatial::{Force, Inertia, Motion, Transform};

#[cfg(test)]
mod tests;
