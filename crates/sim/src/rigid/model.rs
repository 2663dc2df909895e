//! A kinematic tree of rigid bodies, built from a description of links and joints (what a URDF says, without
//! XML): fixed joints, and joints locked at a value, are merged into their parent body, so the model has one body
//! per actuated joint, in depth-first order (children in the order of their joints in the description, which is
//! URDF order for a serial chain), each body's parent before it.
//!
//! Model mismatch (the simulated plant differs from the nominal model the controller uses) is a change of links'
//! inertias in the description before the bodies are built ([`TreeDesc::changed`]), so a change at a link that is
//! merged into its parent body (a fixed child such as a tool flange) is carried into the body's frame by the same
//! exact transform of spatial inertias as the link's own inertial.

use nalgebra::{Matrix3, Vector3};

use super::spatial::{Inertia, Transform, axis_angle};

/// A joint's type as a URDF names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A hinge with position limits.
    Revolute,
    /// A hinge without position limits.
    Continuous,
    /// A slider along its axis.
    Prismatic,
    /// No motion: the child is merged into its parent.
    Fixed,
}

impl JointKind {
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }
}

/// A joint's limits as a URDF gives them (rad or m, N·m or N, rad/s or m/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub effort: Option<f64>,
    pub velocity: Option<f64>,
}

/// A link: its name and, if it has one, its inertia in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkDesc {
    pub name: String,
    pub inertia: Option<Inertia>,
}

/// A joint between two links (indices into the links). `origin` is the joint frame in the parent link's frame
/// (parent → joint); the child link's frame is the joint frame moved by q about or along the unit `axis`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointDesc {
    pub name: String,
    pub kind: JointKind,
    pub parent: usize,
    pub child: usize,
    pub origin: Transform,
    pub axis: Vector3<f64>,
    pub limits: Limits,
}

/// Links and joints, as parsed.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TreeDesc {
    pub links: Vec<LinkDesc>,
    pub joints: Vec<JointDesc>,
}

/// Why a description is not a tree the dynamics can use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("the description has no links")]
    NoLinks,
    #[error("several root links (links that are no joint's child): {0}; a model has exactly one")]
    SeveralRoots(String),
    #[error("no root link: every link is some joint's child, so the joints form a loop")]
    NoRoot,
    #[error(
        "link `{link}` is the child of two joints, `{first}` and `{second}` (a loop: a tree has one parent per link)"
    )]
    TwoParents { link: String, first: String, second: String },
    #[error("links {0} are not reachable from the root: their joints form a loop")]
    Unreachable(String),
    #[error("joint `{0}` names a link index that does not exist")]
    BadLinkIndex(String),
    #[error("locked joint `{0}` is not a revolute, continuous or prismatic joint of the model")]
    UnknownLocked(String),
    #[error("joint `{joint}`: its child link `{link}` has no inertial (a moving link needs mass and inertia)")]
    MissingInertia { joint: String, link: String },
    #[error("the model has no actuated joints")]
    NoJoints,
    #[error("a model change names link index {0}, which does not exist")]
    BadChangeLink(usize),
    #[error("link `{0}` has no inertial to scale")]
    NothingToScale(String),
}

/// How one link of the simulated plant differs from the link as described (model mismatch). Scales apply to the
/// link's own inertial, never to a payload, whatever the order in which the changes are given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkChange {
    /// Mass and rotational inertia × factor together (the same shape, the density × factor): the link's whole
    /// spatial inertia × factor; its centre of mass stays.
    MassScale(f64),
    /// The rotational inertia about the centre of mass × factor; mass and centre of mass stay.
    InertiaScale(f64),
    /// A rigid payload fixed to the link: its spatial inertia in the link's frame ([`Inertia::from_com`]), added
    /// to the link's (a link without an inertial gets the payload's).
    Payload(Inertia),
}

/// The inertia scaled about its centre of mass: i + (f − 1)·I_c with I_c = i − [h]×[h]×ᵀ/m (i alone when the mass
/// is zero), so mass and first moment keep their bits and a factor of 1 changes nothing.
fn scale_about_com(a: &Inertia, f: f64) -> Inertia {
    if f == 1.0 {
        return *a;
    }
    let i_com = if a.m > 0.0 {
        let hx = super::spatial::skew(&a.h);
        a.i - hx * hx.transpose() / a.m
    } else {
        a.i
    };
    Inertia { m: a.m, h: a.h, i: a.i + i_com * (f - 1.0) }
}

impl TreeDesc {
    /// The description with the links' inertias changed: `(link index, change)` pairs, any number per link. On each
    /// link the scales come first (mass and inertia scales commute), then the payloads are added. A factor of 1
    /// leaves the link's bits as they were; scaling a link without an inertial is an error (it would change
    /// nothing).
    pub fn changed(&self, changes: &[(usize, LinkChange)]) -> Result<TreeDesc, ModelError> {
        let mut out = self.clone();
        for &(link, change) in changes {
            let l = out.links.get_mut(link).ok_or(ModelError::BadChangeLink(link))?;
            match change {
                LinkChange::MassScale(f) | LinkChange::InertiaScale(f) => {
                    let Some(a) = l.inertia.as_mut() else {
                        return Err(ModelError::NothingToScale(l.name.clone()));
                    };
                    *a = match change {
                        _ if f == 1.0 => *a,
                        LinkChange::MassScale(_) => Inertia { m: a.m * f, h: a.h * f, i: a.i * f },
                        _ => scale_about_com(a, f),
                    };
                }
                LinkChange::Payload(_) => {}
            }
        }
        for &(link, change) in changes {
            if let LinkChange::Payload(p) = change {
                let l = &mut out.links[link];
                l.inertia = Some(l.inertia.map_or(p, |a| a.add(&p)));
            }
        }
        Ok(out)
    }
}

/// One actuated joint with the body it moves (that body's own link and everything fixed to it).
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    /// The joint's name.
    pub name: String,
    pub kind: JointKind,
    pub limits: Limits,
    /// The parent body (None: the world, i.e. the root link and what is fixed to it).
    pub parent: Option<usize>,
    /// The joint frame in the parent body's frame (parent → joint, fixed).
    pub x_tree: Transform,
    /// The unit joint axis in the joint frame.
    pub axis: Vector3<f64>,
    /// The body's inertia in its frame (the joint frame moved by q).
    pub inertia: Inertia,
}

/// A rigid-body model: one body per actuated joint, parents first, and gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub bodies: Vec<Body>,
    /// Gravity in world coordinates, m/s² (default (0, 0, −9.81), URDF convention: z up).
    pub gravity: Vector3<f64>,
}

/// The transform of a joint's motion by q: joint frame → child frame.
#[inline]
pub(crate) fn joint_transform(kind: JointKind, axis: &Vector3<f64>, q: f64) -> Transform {
    match kind {
        JointKind::Prismatic => Transform { e: Matrix3::identity(), r: axis * q },
        JointKind::Fixed => Transform::IDENTITY,
        // p_joint = R(a, q) p_child, so E = Rᵀ = R(a, −q).
        JointKind::Revolute | JointKind::Continuous => Transform { e: axis_angle(axis, -q), r: Vector3::zeros() },
    }
}

impl Model {
    pub const DEFAULT_GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

    /// Builds the model of a description, with the named joints locked at the given values (merged like fixed
    /// joints) and the default gravity.
    pub fn from_tree(tree: &TreeDesc, locked: &[(&str, f64)]) -> Result<Model, ModelError> {
        let n_links = tree.links.len();
        if n_links == 0 {
            return Err(ModelError::NoLinks);
        }
        for j in &tree.joints {
            if j.parent >= n_links || j.child >= n_links {
                return Err(ModelError::BadLinkIndex(j.name.clone()));
            }
        }
        for (name, _) in locked {
            if !tree.joints.iter().any(|j| j.name == *name && j.kind != JointKind::Fixed) {
                return Err(ModelError::UnknownLocked((*name).to_string()));
            }
        }
        // Each link's joint to its parent.
        let mut parent_joint: Vec<Option<usize>> = vec![None; n_links];
        for (k, j) in tree.joints.iter().enumerate() {
            if let Some(first) = parent_joint[j.child] {
                return Err(ModelError::TwoParents {
                    link: tree.links[j.child].name.clone(),
                    first: tree.joints[first].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint[j.child] = Some(k);
        }
        let roots: Vec<usize> = (0..n_links).filter(|&l| parent_joint[l].is_none()).collect();
        let root = match roots.as_slice() {
            [] => return Err(ModelError::NoRoot),
            [r] => *r,
            many => {
                let names: Vec<String> = many.iter().map(|&l| format!("`{}`", tree.links[l].name)).collect();
                return Err(ModelError::SeveralRoots(names.join(", ")));
            }
        };
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n_links];
        for (k, j) in tree.joints.iter().enumerate() {
            children[j.parent].push(k);
        }

        // Depth-first from the root; per link: its body (None = world) and the transform body frame → link frame.
        let mut place: Vec<Option<(Option<usize>, Transform)>> = vec![None; n_links];
        place[root] = Some((None, Transform::IDENTITY));
        let mut bodies: Vec<Body> = Vec::new();
        let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
        while let Some(k) = stack.pop() {
            let j = &tree.joints[k];
            let Some((body, to_parent_link)) = place[j.parent] else {
                return Err(ModelError::BadLinkIndex(j.name.clone()));
            };
            let to_joint = j.origin.after(&to_parent_link);
            let lock = locked.iter().find(|(name, _)| *name == j.name).map(|&(_, v)| v);
            let child_link = &tree.links[j.child];
            if j.kind == JointKind::Fixed || lock.is_some() {
                let to_child = joint_transform(j.kind, &j.axis, lock.unwrap_or(0.0)).after(&to_joint);
                if let (Some(b), Some(inertia)) = (body, child_link.inertia) {
                    bodies[b].inertia = bodies[b].inertia.add(&inertia.transformed_back(&to_child));
                }
                place[j.child] = Some((body, to_child));
            } else {
                let Some(inertia) = child_link.inertia else {
                    return Err(ModelError::MissingInertia { joint: j.name.clone(), link: child_link.name.clone() });
                };
                bodies.push(Body {
                    name: j.name.clone(),
                    kind: j.kind,
                    limits: j.limits,
                    parent: body,
                    x_tree: to_joint,
                    axis: j.axis,
                    inertia,
                });
                place[j.child] = Some((Some(bodies.len() - 1), Transform::IDENTITY));
            }
            stack.extend(children[j.child].iter().rev().copied());
        }
        let unreachable: Vec<String> =
            (0..n_links).filter(|&l| place[l].is_none()).map(|l| format!("`{}`", tree.links[l].name)).collect();
        if !unreachable.is_empty() {
            return Err(ModelError::Unreachable(unreachable.join(", ")));
        }
        if bodies.is_empty() {
            return Err(ModelError::NoJoints);
        }
        Ok(Model { bodies, gravity: Self::DEFAULT_GRAVITY })
    }

    /// The same model with another gravity vector (world coordinates, m/s²).
    pub fn with_gravity(mut self, gravity: Vector3<f64>) -> Self {
        self.gravity = gravity;
        self
    }

    /// The number of actuated joints n (the length of q, q̇, q̈, τ).
    pub fn dof(&self) -> usize {
        self.bodies.len()
    }

    /// The actuated joints' names, in the order of q.
    pub fn joint_names(&self) -> Vec<&str> {
        self.bodies.iter().map(|b| b.name.as_str()).collect()
    }

    /// The mass of the moving bodies (what is fixed to the world is not counted).
    pub fn moving_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.m).sum()
    }
}

#[cfg(test)]
#[path = "mismatch_tests.rs"]
mod mismatch_tests;
