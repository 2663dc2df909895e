//! URDF into foftsim's rigid-body [`Model`]: only what the dynamics need is read — `<link>` names and their
//! `<inertial>` (origin, mass, inertia), `<joint>` types, origins (xyz, rpy), axes, parents, children and
//! `<limit>`s. Visuals, collisions, meshes, `<dynamics>`, `<mimic>`, transmissions and Gazebo tags are ignored.
//! A bad URDF is an [`UrdfError`] naming the element (and its line), never a panic.
//!
//! The built-in models (`ur5`, `panda`, `double_pendulum`, `paper_arm`) are compiled in from the repository's
//! `models/` folder: [`builtin`].

use std::collections::HashMap;

use foftsim_sim::rigid::spatial::rpy;
use foftsim_sim::rigid::{Inertia, JointDesc, JointKind, Limits, LinkDesc, Model, ModelError, Transform, TreeDesc};
use nalgebra::{Matrix3, Vector3};
use roxmltree::{Document, Node};

/// Why a URDF cannot be used, with the element it concerns.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct UrdfError(pub String);

/// One joint as the URDF declares it (fixed joints included), in document order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    pub limits: Limits,
}

/// A parsed, checked URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct Urdf {
    /// The `<robot name>`.
    pub name: String,
    /// Every joint, fixed ones included, in document order.
    pub joints: Vec<JointInfo>,
    /// The sum of every link's mass (links fixed to the world included), kg.
    pub total_mass: f64,
    /// Links and joints as the core reads them.
    pub tree: TreeDesc,
    /// The model with no joint locked and the default gravity (0, 0, −9.81).
    pub model: Model,
}

impl Urdf {
    /// The model with the named joints locked at the given values (merged into their parents like fixed joints).
    pub fn model_locked(&self, locked: &[(&str, f64)]) -> Result<Model, UrdfError> {
        Model::from_tree(&self.tree, locked).map_err(|e| UrdfError(format!("robot `{}`: {e}", self.name)))
    }

    /// The actuated joints (revolute, continuous, prismatic) in the order of q.
    pub fn actuated(&self) -> Vec<&JointInfo> {
        self.model.bodies.iter().filter_map(|b| self.joints.iter().find(|j| j.name == b.name)).collect()
    }
}

/// The built-in models: name and URDF text (from `models/`).
pub const BUILTIN: &[(&str, &str)] = &[
    ("double_pendulum", include_str!("../../../models/double_pendulum.urdf")),
    ("ur5", include_str!("../../../models/ur5.urdf")),
    ("panda", include_str!("../../../models/panda.urdf")),
    ("paper_arm", include_str!("../../../models/paper_arm.urdf")),
];

/// The URDF text of a built-in model.
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, text)| *text)
}

/// `<tag name="…">` (line L)
fn describe(node: &Node) -> String {
    let pos = node.document().text_pos_at(node.range().start);
    match node.attribute("name") {
        Some(name) => format!("<{} name=\"{name}\"> (line {})", node.tag_name().name(), pos.row),
        None => format!("<{}> (line {})", node.tag_name().name(), pos.row),
    }
}

fn child<'a, 'input>(node: &Node<'a, 'input>, tag: &str) -> Option<Node<'a, 'input>> {
    node.children().find(|c| c.is_element() && c.tag_name().name() == tag)
}

fn number(node: &Node, attr: &str, context: &str) -> Result<Option<f64>, UrdfError> {
    match node.attribute(attr) {
        None => Ok(None),
        Some(text) => match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(UrdfError(format!(
                "{context}: {}: attribute `{attr}` must be a finite number, got {text:?}",
                describe(node)
            ))),
        },
    }
}

fn required(node: &Node, attr: &str, context: &str) -> Result<f64, UrdfError> {
    number(node, attr, context)?
        .ok_or_else(|| UrdfError(format!("{context}: {} lacks the attribute `{attr}`", describe(node))))
}

fn triple(node: &Node, attr: &str, context: &str) -> Result<Option<Vector3<f64>>, UrdfError> {
    let Some(text) = node.attribute(attr) else { return Ok(None) };
    let values: Vec<Option<f64>> =
        text.split_whitespace().map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    match values.as_slice() {
        [Some(a), Some(b), Some(c)] => Ok(Some(Vector3::new(*a, *b, *c))),
        _ => Err(UrdfError(format!(
            "{context}: {}: attribute `{attr}` must be three finite numbers separated by spaces, got {text:?}",
            describe(node)
        ))),
    }
}

/// An `<origin xyz rpy>` (absent: identity) as the transform parent → child.
fn origin(parent: &Node, context: &str) -> Result<Transform, UrdfError> {
    let Some(o) = child(parent, "origin") else { return Ok(Transform::IDENTITY) };
    let xyz = triple(&o, "xyz", context)?.unwrap_or_else(Vector3::zeros);
    let r = triple(&o, "rpy", context)?.unwrap_or_else(Vector3::zeros);
    Ok(Transform::from_origin(xyz, rpy(r.x, r.y, r.z)))
}

/// What a link's `<inertial>` says.
enum Inertial {
    Missing,
    /// mass 0 and zero inertia: a massless frame, allowed on links fixed to others.
    Massless,
    Body(Inertia),
}

fn inertial(link: &Node) -> Result<Inertial, UrdfError> {
    let context = describe(link);
    let Some(inertial) = child(link, "inertial") else { return Ok(Inertial::Missing) };
    let here = format!("{context}: {}", describe(&inertial));
    let place = origin(&inertial, &context)?;
    let mass_node = child(&inertial, "mass").ok_or_else(|| UrdfError(format!("{here} has no <mass>")))?;
    let mass = required(&mass_node, "value", &context)?;
    let inertia_node = child(&inertial, "inertia").ok_or_else(|| UrdfError(format!("{here} has no <inertia>")))?;
    let mut v = [0.0; 6];
    for (k, attr) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"].iter().enumerate() {
        v[k] = required(&inertia_node, attr, &context)?;
    }
    let [ixx, ixy, ixz, iyy, iyz, izz] = v;
    let i = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    if mass < 0.0 {
        return Err(UrdfError(format!("{here}: <mass value> must be ≥ 0, got {mass}")));
    }
    if mass == 0.0 {
        if i.iter().all(|x| *x == 0.0) {
            return Ok(Inertial::Massless);
        }
        return Err(UrdfError(format!("{here}: zero mass with a non-zero <inertia>")));
    }
    // Positive definite: the leading principal minors are positive.
    let minors = [ixx, ixx * iyy - ixy * ixy, i.determinant()];
    if minors.iter().any(|m| *m <= 0.0) {
        return Err(UrdfError(format!(
            "{here}: <inertia> is zero or not positive definite (ixx={ixx}, ixy={ixy}, ixz={ixz}, iyy={iyy}, iyz={iyz}, izz={izz})"
        )));
    }
    // The inertial frame's axes, in the link frame: I_link = R I Rᵀ about the centre of mass place.r.
    let r = place.e.transpose();
    Ok(Inertial::Body(Inertia::from_com(mass, place.r, r * i * r.transpose())))
}

/// Parses and checks a URDF document.
pub fn parse(text: &str) -> Result<Urdf, UrdfError> {
    let doc = Document::parse(text).map_err(|e| UrdfError(format!("not XML: {e}")))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(UrdfError(format!("the root element is {}, a URDF's is <robot>", describe(&robot))));
    }
    let name = robot.attribute("name").unwrap_or("").to_string();
    let mut links = Vec::new();
    let mut link_nodes = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut total_mass = 0.0;
    for node in robot.children().filter(|c| c.is_element() && c.tag_name().name() == "link") {
        let Some(link_name) = node.attribute("name") else {
            return Err(UrdfError(format!("{} has no `name`", describe(&node))));
        };
        if index.insert(link_name.to_string(), links.len()).is_some() {
            return Err(UrdfError(format!("{}: a second link of this name", describe(&node))));
        }
        let inertia = match inertial(&node)? {
            Inertial::Body(i) => {
                total_mass += i.m;
                Some(i)
            }
            Inertial::Missing | Inertial::Massless => None,
        };
        links.push(LinkDesc { name: link_name.to_string(), inertia });
        link_nodes.push(node);
    }
    if links.is_empty() {
        return Err(UrdfError(format!("{} has no <link>", describe(&robot))));
    }
    let mut joints = Vec::new();
    let mut infos = Vec::new();
    let mut joint_names = HashMap::new();
    for node in robot.children().filter(|c| c.is_element() && c.tag_name().name() == "joint") {
        let here = describe(&node);
        let Some(joint_name) = node.attribute("name") else {
            return Err(UrdfError(format!("{here} has no `name`")));
        };
        if joint_names.insert(joint_name.to_string(), ()).is_some() {
            return Err(UrdfError(format!("{here}: a second joint of this name")));
        }
        let kind = match node.attribute("type") {
            Some("revolute") => JointKind::Revolute,
            Some("continuous") => JointKind::Continuous,
            Some("prismatic") => JointKind::Prismatic,
            Some("fixed") => JointKind::Fixed,
            Some(t @ ("floating" | "planar")) => {
                return Err(UrdfError(format!(
                    "{here}: joint type \"{t}\" is not supported (allowed: revolute, continuous, prismatic, fixed)"
                )));
            }
            Some(t) => {
                return Err(UrdfError(format!(
                    "{here}: unknown joint type \"{t}\" (allowed: revolute, continuous, prismatic, fixed)"
                )));
            }
            None => return Err(UrdfError(format!("{here} has no `type`"))),
        };
        let end = |tag: &str| -> Result<(usize, String), UrdfError> {
            let n = child(&node, tag).ok_or_else(|| UrdfError(format!("{here} has no <{tag}>")))?;
            let l = n.attribute("link").ok_or_else(|| UrdfError(format!("{here}: <{tag}> has no `link`")))?;
            let k = *index.get(l).ok_or_else(|| UrdfError(format!("{here}: <{tag} link=\"{l}\"> names no <link>")))?;
            Ok((k, l.to_string()))
        };
        let (parent, parent_name) = end("parent")?;
        let (child_index, child_name) = end("child")?;
        if parent == child_index {
            return Err(UrdfError(format!("{here}: parent and child are the same link `{parent_name}` (a loop)")));
        }
        let axis = match child(&node, "axis") {
            None => Vector3::x(),
            Some(a) => {
                let v = triple(&a, "xyz", &here)?.unwrap_or_else(Vector3::x);
                let norm = v.norm();
                if kind != JointKind::Fixed && norm < 1e-12 {
                    return Err(UrdfError(format!("{here}: <axis xyz> has zero length")));
                }
                if norm > 0.0 { v / norm } else { Vector3::x() }
            }
        };
        let limits = match child(&node, "limit") {
            None => Limits::default(),
            Some(l) => {
                let lim = Limits {
                    lower: number(&l, "lower", &here)?,
                    upper: number(&l, "upper", &here)?,
                    effort: number(&l, "effort", &here)?,
                    velocity: number(&l, "velocity", &here)?,
                };
                if let (Some(lo), Some(hi)) = (lim.lower, lim.upper)
                    && lo > hi
                {
                    return Err(UrdfError(format!("{here}: <limit> has lower {lo} > upper {hi}")));
                }
                for (attr, v) in [("effort", lim.effort), ("velocity", lim.velocity)] {
                    if v.is_some_and(|v| v < 0.0) {
                        return Err(UrdfError(format!("{here}: <limit {attr}> must be ≥ 0")));
                    }
                }
                lim
            }
        };
        if kind != JointKind::Fixed && links[child_index].inertia.is_none() {
            let link_here = describe(&link_nodes[child_index]);
            let why = if child(&link_nodes[child_index], "inertial").is_some() {
                "has zero mass"
            } else {
                "has no <inertial>"
            };
            return Err(UrdfError(format!(
                "{here} moves {link_here}, which {why}: a moving link needs a positive mass and inertia"
            )));
        }
        let origin = origin(&node, &here)?;
        joints.push(JointDesc { name: joint_name.to_string(), kind, parent, child: child_index, origin, axis, limits });
        infos.push(JointInfo { name: joint_name.to_string(), kind, parent: parent_name, child: child_name, limits });
    }
    let tree = TreeDesc { links, joints };
    let model = Model::from_tree(&tree, &[]).map_err(|e| {
        let hint = match e {
            ModelError::SeveralRoots(_)
            | ModelError::NoRoot
            | ModelError::Unreachable(_)
            | ModelError::TwoParents { .. } => " (a URDF is a tree: one root link, one parent joint per other link)",
            _ => "",
        };
        UrdfError(format!("robot `{name}`: {e}{hint}"))
    })?;
    Ok(Urdf { name, joints: infos, total_mass, tree, model })
}
