//! Models a spec can name: the resolver interface between a spec's `model` field and a parsed URDF.
//!
//! A spec stores only a name (a built-in model such as `ur5`, a registry id, or for the CLI a file path), never the
//! URDF text; a [`ModelSource`] turns the name into a shared, parsed and checked [`ResolvedModel`]. [`Builtins`]
//! knows the models compiled in from `models/`; [`FilesOrBuiltins`] (the CLI) also reads a URDF file; the model
//! registry of the service implements the trait on its table and is chained before the built-ins with [`Chain`].
//! `resolve` may block (file or database I/O): the service calls it on the blocking pool only.

use std::collections::HashMap;
use std::sync::{Arc, OnceLock};

use foftsim_urdf::{BUILTIN, Urdf, builtin, parse};
use nalgebra::Vector3;

use crate::sim::rigid::model::LinkChange;
use crate::sim::rigid::{JointKind, Limits, Model};

/// Where a model came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelOrigin {
    /// Compiled in from `models/`.
    Builtin,
    /// The service's model registry (`POST /models`).
    Registry,
    /// A URDF file named on the command line.
    File,
}

/// Why a name does not give a model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModelError {
    /// No model of this name; `known` lists the names a user may try (the built-ins at least).
    #[error("no model `{name}`: expected a built-in model ({}), a registered model id or a URDF file", .known.join(", "))]
    NotFound { name: String, known: Vec<String> },
    /// The model exists but its URDF (or a setting applied to it, such as a locked joint) cannot be used.
    #[error("model `{name}`: {message}")]
    Invalid { name: String, message: String },
    /// The source could not answer (e.g. the database is unavailable); not the user's fault.
    #[error("models unavailable: {0}")]
    Unavailable(String),
}

/// One actuated joint of a model, in q order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSummary {
    pub name: String,
    pub kind: JointKind,
    pub limits: Limits,
}

/// A parsed, checked URDF with what the spec needs to know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedModel {
    /// The name the spec uses: a built-in name, a registry id, or a file path.
    pub id: String,
    pub origin: ModelOrigin,
    pub urdf: Urdf,
    /// Joints locked unless the spec says otherwise (the Panda's fingers at 0.02 m), applied by
    /// [`ResolvedModel::default_locked`] users such as the spec's defaults.
    pub default_locked: Vec<(String, f64)>,
}

/// The Panda's fingers are locked half open by default: they are not part of the arm a controller tracks with.
const PANDA_FINGERS: [(&str, f64); 2] = [("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.02)];

/// The joints a model locks unless a spec's `robot.locked` says otherwise, (joint, value) in URDF order: the
/// built-in Panda's fingers; none for any other model. The one place this is decided: the resolver applies it and
/// the registry publishes it in the model's summary (`locked` of `GET /models`), which the dashboard shows.
pub fn default_locked(id: &str, origin: ModelOrigin) -> Vec<(String, f64)> {
    if origin == ModelOrigin::Builtin && id == "panda" {
        PANDA_FINGERS.iter().map(|(n, v)| (n.to_string(), *v)).collect()
    } else {
        Vec::new()
    }
}

impl ResolvedModel {
    /// Parses and checks `text` (a URDF document).
    pub fn from_urdf_text(id: &str, origin: ModelOrigin, text: &str) -> Result<Self, ModelError> {
        let urdf = parse(text).map_err(|e| ModelError::Invalid { name: id.to_string(), message: e.to_string() })?;
        Ok(Self { id: id.to_string(), origin, urdf, default_locked: default_locked(id, origin) })
    }

    /// The rigid-body model with the given joints locked and the given gravity (m/s², world frame).
    pub fn model(&self, locked: &[(String, f64)], gravity: Vector3<f64>) -> Result<Model, ModelError> {
        let locked: Vec<(&str, f64)> = locked.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let model = if locked.is_empty() {
            self.urdf.model.clone()
        } else {
            self.urdf.model_locked(&locked).map_err(|e| self.invalid(e.to_string()))?
        };
        Ok(model.with_gravity(gravity))
    }

    /// The simulated plant of a model mismatch: [`ResolvedModel::model`] with the named links' inertias changed
    /// (scales of the link's own inertial, payloads in the link's frame; a link merged into its parent body is
    /// carried into the body's frame exactly). Without changes, exactly [`ResolvedModel::model`].
    pub fn model_with(
        &self,
        locked: &[(String, f64)],
        gravity: Vector3<f64>,
        changes: &[(String, LinkChange)],
    ) -> Result<Model, ModelError> {
        if changes.is_empty() {
            return self.model(locked, gravity);
        }
        let links = self.links();
        let mut indexed = Vec::with_capacity(changes.len());
        for (link, change) in changes {
            let Some(k) = links.iter().position(|l| l == link) else {
                return Err(self.invalid(format!("no link `{link}` (links: {})", links.join(", "))));
            };
            indexed.push((k, *change));
        }
        let tree = self.urdf.tree.changed(&indexed).map_err(|e| self.invalid(e.to_string()))?;
        let locked: Vec<(&str, f64)> = locked.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let model = Model::from_tree(&tree, &locked).map_err(|e| self.invalid(e.to_string()))?;
        Ok(model.with_gravity(gravity))
    }

    /// Every joint that can move (revolute, continuous, prismatic), in URDF order, locked or not.
    pub fn movable_joints(&self) -> Vec<JointSummary> {
        self.urdf
            .joints
            .iter()
            .filter(|j| j.kind != JointKind::Fixed)
            .map(|j| JointSummary { name: j.name.clone(), kind: j.kind, limits: j.limits })
            .collect()
    }

    /// The actuated joints with `locked` removed, in q order (the model's body order).
    pub fn joints(&self, locked: &[(String, f64)]) -> Result<Vec<JointSummary>, ModelError> {
        let model = self.model(locked, Model::DEFAULT_GRAVITY)?;
        Ok(model.bodies.iter().map(|b| JointSummary { name: b.name.clone(), kind: b.kind, limits: b.limits }).collect())
    }

    /// Every link's name, in URDF order.
    pub fn links(&self) -> Vec<&str> {
        self.urdf.tree.links.iter().map(|l| l.name.as_str()).collect()
    }

    /// For every link (URDF order), the index of the body it belongs to once fixed and `locked` joints are merged:
    /// the body of the nearest unlocked actuated joint above it; `None` for links fixed to the world.
    pub fn link_body(&self, locked: &[(String, f64)]) -> Result<Vec<(String, Option<usize>)>, ModelError> {
        let model = self.model(locked, Model::DEFAULT_GRAVITY)?;
        let body_of_joint: HashMap<&str, usize> =
            model.bodies.iter().enumerate().map(|(i, b)| (b.name.as_str(), i)).collect();
        let tree = &self.urdf.tree;
        // The joint whose child each link is (the root has none).
        let mut parent_joint = vec![None; tree.links.len()];
        for (k, j) in tree.joints.iter().enumerate() {
            parent_joint[j.child] = Some(k);
        }
        let mut out = Vec::with_capacity(tree.links.len());
        for (i, link) in tree.links.iter().enumerate() {
            let mut at = i;
            let mut body = None;
            // A tree has at most links.len() joints on a path to the root; the bound guards a malformed tree.
            for _ in 0..tree.links.len() {
                let Some(k) = parent_joint[at] else { break };
                let j = &tree.joints[k];
                if let Some(b) = body_of_joint.get(j.name.as_str()) {
                    body = Some(*b);
                    break;
                }
                at = j.parent;
            }
            out.push((link.name.clone(), body));
        }
        Ok(out)
    }

    fn invalid(&self, message: String) -> ModelError {
        ModelError::Invalid { name: self.id.clone(), message }
    }
}

/// Resolves the name a spec gives to a model. Implementations: [`Builtins`], [`FilesOrBuiltins`], the service's
/// registry; combine with [`Chain`]. May block; call it off the async threads.
pub trait ModelSource: Send + Sync {
    fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError>;
}

/// The names of the built-in models.
pub fn builtin_names() -> Vec<String> {
    BUILTIN.iter().map(|(n, _)| n.to_string()).collect()
}

/// A built-in model once parsed (a built-in that does not parse is an error each time it is named).
type Parsed = Result<Arc<ResolvedModel>, ModelError>;

/// The models compiled in from `models/`, each parsed once per process.
#[derive(Debug, Clone, Copy, Default)]
pub struct Builtins;

impl ModelSource for Builtins {
    fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError> {
        static PARSED: OnceLock<Vec<(&'static str, Parsed)>> = OnceLock::new();
        let all = PARSED.get_or_init(|| {
            BUILTIN
                .iter()
                .map(|(n, _)| {
                    let text = builtin(n).unwrap_or_default();
                    (*n, ResolvedModel::from_urdf_text(n, ModelOrigin::Builtin, text).map(Arc::new))
                })
                .collect()
        });
        match all.iter().find(|(n, _)| *n == name) {
            Some((_, r)) => r.clone(),
            None => Err(ModelError::NotFound { name: name.to_string(), known: builtin_names() }),
        }
    }
}

/// The command line's source: an existing URDF file, else a built-in name. Files are read at every call.
#[derive(Debug, Clone, Copy, Default)]
pub struct FilesOrBuiltins;

impl ModelSource for FilesOrBuiltins {
    fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError> {
        let path = std::path::Path::new(name);
        if path.is_file() {
            let text = std::fs::read_to_string(path)
                .map_err(|e| ModelError::Invalid { name: name.to_string(), message: format!("cannot read: {e}") })?;
            return ResolvedModel::from_urdf_text(name, ModelOrigin::File, &text).map(Arc::new);
        }
        Builtins.resolve(name)
    }
}

/// Tries `.0`, and on [`ModelError::NotFound`] `.1` (e.g. the registry, then the built-ins).
#[derive(Debug, Clone, Copy, Default)]
pub struct Chain<A, B>(pub A, pub B);

impl<A: ModelSource, B: ModelSource> ModelSource for Chain<A, B> {
    fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError> {
        match self.0.resolve(name) {
            Err(ModelError::NotFound { .. }) => self.1.resolve(name),
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_resolve_with_their_joints() {
        let ur5 = Builtins.resolve("ur5").expect("ur5");
        let joints = ur5.joints(&[]).expect("joints");
        assert_eq!(joints.len(), 6);
        assert_eq!(joints[0].name, "shoulder_pan_joint");
        // The same Arc each time: parsed once.
        assert!(Arc::ptr_eq(&ur5, &Builtins.resolve("ur5").expect("ur5")));
        let panda = Builtins.resolve("panda").expect("panda");
        assert_eq!(panda.joints(&[]).expect("all").len(), 9);
        assert_eq!(panda.joints(&panda.default_locked).expect("locked").len(), 7);
    }

    #[test]
    fn unknown_names_list_the_builtins() {
        let e = Builtins.resolve("ur10").expect_err("unknown");
        let ModelError::NotFound { known, .. } = &e else { panic!("{e:?}") };
        assert!(known.iter().any(|k| k == "panda"));
        assert!(e.to_string().contains("ur5, panda") || e.to_string().contains("ur5"), "{e}");
    }

    #[test]
    fn links_map_to_the_bodies_they_are_merged_into() {
        let ur5 = Builtins.resolve("ur5").expect("ur5");
        let map: HashMap<String, Option<usize>> = ur5.link_body(&[]).expect("map").into_iter().collect();
        assert_eq!(map["base_link"], None);
        assert_eq!(map["shoulder_link"], Some(0));
        assert_eq!(map["wrist_3_link"], Some(5));
        // ee_link and tool0 hang from wrist_3_link by fixed joints.
        assert_eq!(map["tool0"], Some(5));
        let panda = Builtins.resolve("panda").expect("panda");
        let map: HashMap<String, Option<usize>> =
            panda.link_body(&panda.default_locked).expect("map").into_iter().collect();
        // With the fingers locked they belong to the last arm body (joint 7).
        assert_eq!(map["panda_leftfinger"], Some(6));
    }

    /// A point payload at the double pendulum's second link changes G(q) by m·g times its lever arm about each
    /// joint (joints about x, gravity −z: the potential m g z of the payload, z = 0.035 + 0.1 cos q₁ + c_y sin q₁₂ +
    /// c_z cos q₁₂ in the URDF's frames).
    #[test]
    fn a_payload_on_the_double_pendulum_adds_m_g_lever_arm_to_gravity() {
        let dp = Builtins.resolve("double_pendulum").expect("dp");
        let g = Model::DEFAULT_GRAVITY;
        let (m, c) = (1.5, Vector3::new(0.01, 0.02, 0.2));
        let payload = crate::sim::rigid::Inertia::from_com(m, c, nalgebra::Matrix3::zeros());
        let nominal = dp.model(&[], g).expect("nominal");
        let actual = dp.model_with(&[], g, &[("link2".into(), LinkChange::Payload(payload))]).expect("actual");
        let (mut ws0, mut ws1) =
            (crate::sim::rigid::Workspace::new(&nominal), crate::sim::rigid::Workspace::new(&actual));
        for q in [[0.0, 0.0], [0.3, -1.2], [2.0, 0.7], [-2.5, 3.0]] {
            let (mut g0, mut g1) = ([0.0; 2], [0.0; 2]);
            nominal.gravity(&mut ws0, &q, &mut g0);
            actual.gravity(&mut ws1, &q, &mut g1);
            let q12 = q[0] + q[1];
            let arm2 = c.y * q12.cos() - c.z * q12.sin();
            let expected = [m * 9.81 * (-0.1 * q[0].sin() + arm2), m * 9.81 * arm2];
            for j in 0..2 {
                assert!(
                    (g1[j] - g0[j] - expected[j]).abs() < 1e-12,
                    "q {q:?} joint {j}: {} vs {}",
                    g1[j] - g0[j],
                    expected[j]
                );
            }
        }
    }

    /// Without changes, or with factors of 1 only, the simulated plant has the nominal model's bits; a payload at
    /// `tool0` (fixed to `wrist_3_link`) adds its mass to the last body; an unknown link is named.
    #[test]
    fn model_with_changes_only_what_it_names() {
        let ur5 = Builtins.resolve("ur5").expect("ur5");
        let g = Vector3::new(0.0, 0.0, -9.81);
        let nominal = ur5.model(&[], g).expect("nominal");
        let bits = |m: &Model| format!("{m:?}");
        assert_eq!(bits(&ur5.model_with(&[], g, &[]).expect("same")), bits(&nominal));
        let ones: Vec<(String, LinkChange)> = ["shoulder_link", "forearm_link", "wrist_3_link"]
            .iter()
            .flat_map(|l| [(l.to_string(), LinkChange::MassScale(1.0)), (l.to_string(), LinkChange::InertiaScale(1.0))])
            .collect();
        assert_eq!(bits(&ur5.model_with(&[], g, &ones).expect("ones")), bits(&nominal));
        let payload = crate::sim::rigid::Inertia::from_com(2.0, Vector3::zeros(), nalgebra::Matrix3::zeros());
        let heavy = ur5.model_with(&[], g, &[("tool0".into(), LinkChange::Payload(payload))]).expect("payload");
        assert!((heavy.bodies[5].inertia.m - nominal.bodies[5].inertia.m - 2.0).abs() < 1e-15);
        assert_eq!(
            bits(&Model { bodies: heavy.bodies[..5].to_vec(), ..heavy.clone() }),
            bits(&Model { bodies: nominal.bodies[..5].to_vec(), ..nominal.clone() }),
            "bodies 1–5 untouched"
        );
        let e = ur5.model_with(&[], g, &[("hand".into(), LinkChange::MassScale(2.0))]).expect_err("unknown");
        assert!(e.to_string().contains("no link `hand` (links: base_link, shoulder_link"), "{e}");
    }

    #[test]
    fn files_and_chains() {
        let dir = std::env::temp_dir().join(format!("foftsim-models-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("dp.urdf");
        std::fs::write(&path, builtin("double_pendulum").expect("dp")).expect("write");
        let m = FilesOrBuiltins.resolve(path.to_str().expect("utf8")).expect("file");
        assert_eq!(m.origin, ModelOrigin::File);
        assert_eq!(m.joints(&[]).expect("joints").len(), 2);
        std::fs::write(&path, "<robot name='x'><link name='a'/>").expect("write");
        assert!(matches!(FilesOrBuiltins.resolve(path.to_str().expect("utf8")), Err(ModelError::Invalid { .. })));
        assert_eq!(FilesOrBuiltins.resolve("ur5").expect("builtin").origin, ModelOrigin::Builtin);
        struct Nothing;
        impl ModelSource for Nothing {
            fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError> {
                Err(ModelError::NotFound { name: name.into(), known: vec![] })
            }
        }
        assert_eq!(Chain(Nothing, Builtins).resolve("panda").expect("chained").id, "panda");
        std::fs::remove_dir_all(&dir).ok();
    }
}
