//! Forward kinematics of a kinematic tree: where every body's frame is in the world for a configuration q, and the
//! points a drawing of the arm joins with segments.
//!
//! A body's placement is the world → body transform X_i = X_J(qᵢ) · X_tree,i · X_parent(i) (Featherstone's
//! notation, [`Transform`] A → B), so the body frame's origin in world coordinates is `X_i.r` and its rotation
//! (body → world) is `X_iᵀ.e`. The body frame is the joint frame moved by q, i.e. URDF's child-link frame: for a
//! prismatic joint the origin slides with q. Units: m (positions), rad (q of revolute joints), m (prismatic q).
//!
//! A [`Skeleton`] adds what the model itself no longer holds once fixed and locked joints are merged: the links that
//! hang from a body by fixed (or locked) joints, such as a UR5's `tool0` or a Panda's fingers, so the last segment of
//! an arm can be drawn. Its points are the root link, every body's own link, every leaf link and every link where
//! the tree branches; each point's parent is the nearest point above it. A body with nothing below it gets one more
//! point at its centre of mass (`"<link> (centre of mass)"`), since a URDF gives no length for its last link.
//!
//! Every computation works in a [`Kinematics`] workspace built once: no allocation per call.

use nalgebra::{Matrix3, Vector3};

use super::model::{JointKind, Model, TreeDesc};
use super::spatial::{Transform, axis_angle};

/// The world placements of a model's bodies, recomputed by [`Kinematics::forward`] without allocating.
#[derive(Debug, Clone)]
pub struct Kinematics {
    /// World → body i, for every body in model order.
    placements: Vec<Transform>,
}

/// The transform joint frame → body frame of a joint's motion by q (p_joint = R(a, q) p_body + a q).
#[inline]
fn motion(kind: JointKind, axis: &Vector3<f64>, q: f64) -> Transform {
    match kind {
        JointKind::Prismatic => Transform { e: Matrix3::identity(), r: axis * q },
        JointKind::Fixed => Transform::IDENTITY,
        JointKind::Revolute | JointKind::Continuous => Transform { e: axis_angle(axis, -q), r: Vector3::zeros() },
    }
}

impl Kinematics {
    /// A workspace for `model` (placements start at the identity).
    pub fn new(model: &Model) -> Self {
        Self { placements: vec![Transform::IDENTITY; model.dof()] }
    }

    /// Computes every body's world placement at configuration `q` (one value per actuated joint, in model order).
    ///
    /// # Panics
    /// If `q` or this workspace does not have the model's joint count.
    pub fn forward(&mut self, model: &Model, q: &[f64]) {
        assert_eq!(q.len(), model.dof(), "q has {} values, the model {} joints", q.len(), model.dof());
        assert_eq!(self.placements.len(), model.dof(), "a workspace of another model");
        for (i, b) in model.bodies.iter().enumerate() {
            let to_joint = match b.parent {
                Some(p) => b.x_tree.after(&self.placements[p]),
                None => b.x_tree,
            };
            self.placements[i] = motion(b.kind, &b.axis, q[i]).after(&to_joint);
        }
    }

    /// World → body i, as last computed.
    pub fn placement(&self, i: usize) -> &Transform {
        &self.placements[i]
    }

    /// The origin of body i's frame in world coordinates (m).
    pub fn position(&self, i: usize) -> Vector3<f64> {
        self.placements[i].r
    }

    /// The rotation of body i's frame: body coordinates → world coordinates.
    pub fn rotation(&self, i: usize) -> Matrix3<f64> {
        self.placements[i].e.transpose()
    }
}

/// One point of a [`Skeleton`]: a frame fixed to a body (or to the world).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The link's name (or `"<link> (centre of mass)"`).
    pub name: String,
    /// The body the point moves with; `None`: fixed to the world.
    pub body: Option<usize>,
    /// Body frame → the point's frame.
    pub offset: Transform,
    /// The point this one is joined to by a segment; `None` for the root.
    pub parent: Option<usize>,
}

/// Why a description does not match the model it is said to describe.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SkeletonError {
    #[error("the description and the model do not match: {0}")]
    Mismatch(String),
}

/// The points and segments that draw a model: see the module's documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    pub points: Vec<Point>,
}

impl Skeleton {
    /// The points of a model alone: the world origin (`"world"`) and every body's frame (named by its joint).
    pub fn of_model(model: &Model) -> Self {
        let mut points = vec![Point { name: "world".into(), body: None, offset: Transform::IDENTITY, parent: None }];
        for (i, b) in model.bodies.iter().enumerate() {
            points.push(Point {
                name: b.name.clone(),
                body: Some(i),
                offset: Transform::IDENTITY,
                parent: Some(b.parent.map_or(0, |p| p + 1)),
            });
        }
        Self { points }
    }

    /// The points of `tree` for the `model` built from it with the joints of `locked` locked at their values (what
    /// [`Model::from_tree`] was given): the root link, each body's link, the leaf links and the links where the tree
    /// branches, each placed on the body it is merged into; then a centre-of-mass point below each body that has no
    /// point below it. Names are link names.
    pub fn from_tree(tree: &TreeDesc, model: &Model, locked: &[(&str, f64)]) -> Result<Self, SkeletonError> {
        let n_links = tree.links.len();
        let mismatch = |what: String| SkeletonError::Mismatch(what);
        if tree.joints.iter().any(|j| j.parent >= n_links || j.child >= n_links) {
            return Err(mismatch("a joint names a link index that does not exist".into()));
        }
        let mut has_parent = vec![false; n_links];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n_links];
        for (k, j) in tree.joints.iter().enumerate() {
            has_parent[j.child] = true;
            children[j.parent].push(k);
        }
        let Some(root) = (0..n_links).find(|&l| !has_parent[l]) else {
            return Err(mismatch("no root link".into()));
        };
        let root_point =
            Point { name: tree.links[root].name.clone(), body: None, offset: Transform::IDENTITY, parent: None };
        let mut points = vec![root_point];
        // Per link, once reached: its body, body frame → link frame, and the nearest point at or above it.
        let mut place: Vec<Option<(Option<usize>, Transform, usize)>> = vec![None; n_links];
        place[root] = Some((None, Transform::IDENTITY, 0));
        let mut next_body = 0;
        // Per body (model order), the point of its own link.
        let mut body_points: Vec<usize> = Vec::with_capacity(model.dof());
        // Depth-first in the order of Model::from_tree, so the bodies come in the model's order.
        let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
        while let Some(k) = stack.pop() {
            let j = &tree.joints[k];
            let Some((body, to_parent_link, above)) = place[j.parent] else {
                return Err(mismatch(format!("joint `{}` is reached before its parent link", j.name)));
            };
            let to_joint = j.origin.after(&to_parent_link);
            let lock = locked.iter().find(|(name, _)| *name == j.name).map(|&(_, v)| v);
            let (body, offset, actuated) = if j.kind == JointKind::Fixed || lock.is_some() {
                (body, motion(j.kind, &j.axis, lock.unwrap_or(0.0)).after(&to_joint), false)
            } else {
                let b = next_body;
                next_body += 1;
                match model.bodies.get(b) {
                    Some(mb) if mb.name == j.name => {}
                    Some(mb) => {
                        return Err(mismatch(format!(
                            "body {b} is joint `{}`, the description's is `{}`",
                            mb.name, j.name
                        )));
                    }
                    None => return Err(mismatch(format!("joint `{}` has no body in the model", j.name))),
                }
                (Some(b), Transform::IDENTITY, true)
            };
            let link = j.child;
            let is_point = actuated || children[link].len() != 1;
            let above = if is_point {
                points.push(Point { name: tree.links[link].name.clone(), body, offset, parent: Some(above) });
                if actuated {
                    body_points.push(points.len() - 1);
                }
                points.len() - 1
            } else {
                above
            };
            place[link] = Some((body, offset, above));
            stack.extend(children[link].iter().rev().copied());
        }
        if next_body != model.dof() {
            return Err(mismatch(format!(
                "{next_body} actuated joints in the description, {} in the model",
                model.dof()
            )));
        }
        // A body with no point below it: its centre of mass, so that its link is drawn.
        for (b, &p) in body_points.iter().enumerate() {
            let below = points.iter().any(|o| o.parent == Some(p));
            let inertia = &model.bodies[b].inertia;
            if !below && inertia.m > 0.0 && inertia.h != Vector3::zeros() {
                points.push(Point {
                    name: format!("{} (centre of mass)", points[p].name),
                    body: Some(b),
                    offset: Transform { e: Matrix3::identity(), r: inertia.h / inertia.m },
                    parent: Some(p),
                });
            }
        }
        Ok(Self { points })
    }

    /// The segments as (parent point, child point), in point order.
    pub fn segments(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.points.iter().enumerate().filter_map(|(i, p)| p.parent.map(|parent| (parent, i)))
    }

    /// The world position of point `k` from placements computed by [`Kinematics::forward`].
    pub fn position(&self, fk: &Kinematics, k: usize) -> Vector3<f64> {
        let p = &self.points[k];
        match p.body {
            Some(b) => {
                let x = fk.placement(b);
                x.r + x.e.tr_mul(&p.offset.r)
            }
            None => p.offset.r,
        }
    }

    /// The rotation of point `k`'s frame (its coordinates → world coordinates).
    pub fn rotation(&self, fk: &Kinematics, k: usize) -> Matrix3<f64> {
        let p = &self.points[k];
        match p.body {
            Some(b) => (p.offset.e * fk.placement(b).e).transpose(),
            None => p.offset.e.transpose(),
        }
    }

    /// Every point's world position into `out` (its length is the point count).
    ///
    /// # Panics
    /// If `out` does not have one entry per point.
    pub fn positions(&self, fk: &Kinematics, out: &mut [Vector3<f64>]) {
        assert_eq!(out.len(), self.points.len(), "one position per point");
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.position(fk, k);
        }
    }

    /// Adds a point fixed to body `body` at `at` (body coordinates), joined to point `parent`; returns its index.
    pub fn add_point(
        &mut self,
        name: impl Into<String>,
        body: Option<usize>,
        at: Vector3<f64>,
        parent: usize,
    ) -> usize {
        self.points.push(Point {
            name: name.into(),
            body,
            offset: Transform { e: Matrix3::identity(), r: at },
            parent: Some(parent),
        });
        self.points.len() - 1
    }
}

/// The paper's planar two-link arm in closed form (the x–z plane of `models/paper_arm.urdf`: q = 0 along x, a
/// positive q lifts the arm): the base, the elbow at l₁(cos q₁, 0, sin q₁) and the tip at the elbow plus
/// l₂(cos(q₁ + q₂), 0, sin(q₁ + q₂)), in m.
pub fn two_link_points(l1: f64, l2: f64, q1: f64, q2: f64) -> [Vector3<f64>; 3] {
    let (s1, c1) = libm::sincos(q1);
    let (s12, c12) = libm::sincos(q1 + q2);
    let elbow = Vector3::new(l1 * c1, 0.0, l1 * s1);
    [Vector3::zeros(), elbow, elbow + Vector3::new(l2 * c12, 0.0, l2 * s12)]
}

#[cfg(test)]
mod tests {
    use super::super::model::{JointDesc, Limits, LinkDesc};
    use super::super::spatial::{Inertia, rpy};
    use super::*;

    fn inertia() -> Option<Inertia> {
        Some(Inertia::from_com(1.0, Vector3::new(0.1, 0.0, 0.0), Matrix3::identity() * 0.01))
    }

    fn joint(name: &str, kind: JointKind, parent: usize, child: usize, origin: Transform) -> JointDesc {
        JointDesc { name: name.into(), kind, parent, child, origin, axis: Vector3::z(), limits: Limits::default() }
    }

    /// base → (j1 revolute) a → (f fixed) b → (j2 prismatic) c, and a → (g fixed) tip: a branch at `a`.
    fn tree() -> TreeDesc {
        let link = |n: &str, i| LinkDesc { name: n.into(), inertia: i };
        let at = |x, y, z| Transform::from_origin(Vector3::new(x, y, z), rpy(0.1, 0.2, 0.3));
        TreeDesc {
            links: vec![
                link("base", None),
                link("a", inertia()),
                link("b", None),
                link("c", inertia()),
                link("tip", None),
            ],
            joints: vec![
                joint("j1", JointKind::Revolute, 0, 1, at(0.0, 0.0, 0.5)),
                joint("f", JointKind::Fixed, 1, 2, at(1.0, 0.0, 0.0)),
                joint("j2", JointKind::Prismatic, 2, 3, at(0.0, 0.3, 0.0)),
                joint("g", JointKind::Fixed, 1, 4, at(0.0, 0.0, 0.2)),
            ],
        }
    }

    #[test]
    fn points_are_root_bodies_leaves_and_branches() {
        let t = tree();
        let model = Model::from_tree(&t, &[]).expect("model");
        let s = Skeleton::from_tree(&t, &model, &[]).expect("skeleton");
        let names: Vec<&str> = s.points.iter().map(|p| p.name.as_str()).collect();
        // `b` has one child: not a point; `c` has nothing below it: its centre of mass is added.
        assert_eq!(names, ["base", "a", "c", "tip", "c (centre of mass)"]);
        assert_eq!(s.segments().collect::<Vec<_>>(), [(0, 1), (1, 2), (1, 3), (2, 4)]);
        // Locking j2 merges c into a: c is then a leaf fixed to body 0, with no centre-of-mass point.
        let locked = Model::from_tree(&t, &[("j2", 0.25)]).expect("model");
        let s = Skeleton::from_tree(&t, &locked, &[("j2", 0.25)]).expect("skeleton");
        let names: Vec<&str> = s.points.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["base", "a", "c", "tip"]);
        assert_eq!(s.points[2].body, Some(0));
        // A model of another description is refused.
        assert!(Skeleton::from_tree(&t, &locked, &[]).is_err());
    }

    #[test]
    fn positions_compose_the_origins_by_hand() {
        let t = tree();
        let model = Model::from_tree(&t, &[]).expect("model");
        let s = Skeleton::from_tree(&t, &model, &[]).expect("skeleton");
        let mut fk = Kinematics::new(&model);
        let (q1, q2) = (0.7, 0.15);
        fk.forward(&model, &[q1, q2]);
        // By hand, with 4×4-style rotations and translations: p_parent = R p_child + xyz.
        let o = |k: usize| {
            let tr = &t.joints[k].origin;
            (tr.e.transpose(), tr.r)
        };
        let rz = |q: f64| axis_angle(&Vector3::z(), q);
        let (r1, p1) = o(0);
        let (world_a_r, world_a_p) = (r1 * rz(q1), p1);
        let (rf, pf) = o(1);
        let (world_b_r, world_b_p) = (world_a_r * rf, world_a_p + world_a_r * pf);
        let (r2, p2) = o(2);
        let world_c_p = world_b_p + world_b_r * (p2 + r2 * Vector3::z() * q2);
        let world_c_r = world_b_r * r2;
        let (rg, pg) = o(3);
        let world_tip = world_a_p + world_a_r * pg;
        let mut out = vec![Vector3::zeros(); s.points.len()];
        s.positions(&fk, &mut out);
        for (got, want) in out.iter().zip([Vector3::zeros(), world_a_p, world_c_p, world_tip]) {
            assert!((got - want).amax() < 1e-15, "{got} vs {want}");
        }
        assert!((s.rotation(&fk, 3) - world_a_r * rg).amax() < 1e-15);
        assert!((fk.rotation(1) - world_c_r).amax() < 1e-15);
        let com = world_c_p + world_c_r * Vector3::new(0.1, 0.0, 0.0);
        assert!((out[4] - com).amax() < 1e-15);
    }

    #[test]
    fn of_model_joins_each_body_to_its_parent() {
        let model = Model::from_tree(&tree(), &[]).expect("model");
        let s = Skeleton::of_model(&model);
        assert_eq!(s.segments().collect::<Vec<_>>(), [(0, 1), (1, 2)]);
        let mut fk = Kinematics::new(&model);
        fk.forward(&model, &[0.3, 0.1]);
        assert_eq!(s.position(&fk, 2), fk.position(1));
    }

    #[test]
    fn two_link_closed_form() {
        let [base, elbow, tip] = two_link_points(1.0, 2.0, std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2);
        assert_eq!(base, Vector3::zeros());
        assert!((elbow - Vector3::new(0.0, 0.0, 1.0)).amax() < 1e-15);
        assert!((tip - Vector3::new(2.0, 0.0, 1.0)).amax() < 1e-15);
    }
}
