//! The model registry: what the service knows of a model (built in or uploaded), its summary, and the parsed
//! models it hands to spec validation and to the workers.
//!
//! Built-in models (`foftsim_urdf::BUILTIN`) are compiled in; uploaded ones are rows of `models`
//! (`src/store/models.rs`), named by their UUID. [`summarize`] derives what `POST /models` answers (joints in the
//! order of q, with types, limits and the mass each joint moves; total mass; link count); it is stored with the
//! row, so listing models parses nothing.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use crate::models::{ModelError, ModelOrigin, ModelSource, ResolvedModel, builtin_names};
use crate::sim::rigid::JointKind;
use crate::store::backend::Backend;

/// Largest URDF text `POST /models` accepts, in bytes (512 KiB: the largest built-in model, the Panda, is 6.5 kB).
pub const MAX_URDF_BYTES: usize = 512 * 1024;

/// Most actuated joints of a model (the spec's per-joint vectors have at most this many entries).
pub const MAX_JOINTS: usize = 64;

/// Longest model name, in characters.
pub const MAX_NAME_CHARS: usize = 200;

/// A joint's type as the URDF names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JointType {
    /// A hinge with position limits (rad).
    Revolute,
    /// A hinge without position limits.
    Continuous,
    /// A slider along its axis (m).
    Prismatic,
}

/// One actuated joint of a model, in the order of q (the order of every per-joint vector of a spec).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelJoint {
    pub name: String,
    #[serde(rename = "type")]
    pub type_: JointType,
    /// Lower position limit, rad or m (`null`: none, e.g. a continuous joint).
    #[schema(required = true)]
    pub lower: Option<f64>,
    /// Upper position limit, rad or m.
    #[schema(required = true)]
    pub upper: Option<f64>,
    /// `<limit effort>`: largest |τ|, N·m or N (`null`: not given).
    #[schema(required = true)]
    pub effort: Option<f64>,
    /// `<limit velocity>`: largest |q̇|, rad/s or m/s (`null`: not given).
    #[schema(required = true)]
    pub velocity: Option<f64>,
    /// The parent link and the child link of the joint in the URDF.
    pub parent: String,
    pub child: String,
    /// Mass the joint moves on its own body: its child link and every link fixed to it, kg.
    #[schema(minimum = 0.0)]
    pub mass: f64,
}

/// What a model is, derived from its URDF once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ModelSummary {
    /// The URDF's `<robot name>`.
    pub robot: String,
    /// The actuated (revolute, continuous, prismatic) joints in q order; fixed joints are merged.
    pub joints: Vec<ModelJoint>,
    /// Fixed joints (merged into their parents).
    pub fixed_joints: u32,
    /// Links in the URDF.
    pub link_count: u32,
    /// The sum of every link's mass, kg (links fixed to the world included).
    #[schema(minimum = 0.0)]
    pub total_mass: f64,
    /// The joints a run on this model locks unless its spec's `robot.locked` says otherwise (the built-in Panda's
    /// fingers at 0.02 m; none for other models), in URDF order; `joints` lists them too. A run's joints are
    /// `joints` without these.
    // Summaries stored before this field existed (uploaded models, which lock nothing) read as none.
    #[serde(default)]
    pub locked: Vec<crate::spec::LockedJoint>,
}

/// Why a URDF cannot be registered.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidModel(pub String);

/// Parses and checks a URDF and derives its summary: every `crates/urdf` check (XML, inertials, loops, joint
/// types; the error names the element and its line), and at most [`MAX_JOINTS`] actuated joints.
pub fn summarize(text: &str) -> Result<(foftsim_urdf::Urdf, ModelSummary), InvalidModel> {
    let urdf = foftsim_urdf::parse(text).map_err(|e| InvalidModel(e.0))?;
    let summary = summary_of(&urdf)?;
    Ok((urdf, summary))
}

fn summary_of(urdf: &foftsim_urdf::Urdf) -> Result<ModelSummary, InvalidModel> {
    let bodies = &urdf.model.bodies;
    if bodies.len() > MAX_JOINTS {
        return Err(InvalidModel(format!(
            "robot `{}` has {} actuated joints; at most {MAX_JOINTS} are allowed",
            urdf.name,
            bodies.len()
        )));
    }
    let mut joints = Vec::with_capacity(bodies.len());
    for body in bodies {
        let info = urdf.joints.iter().find(|j| j.name == body.name);
        let type_ = match body.kind {
            JointKind::Revolute => JointType::Revolute,
            JointKind::Continuous => JointType::Continuous,
            JointKind::Prismatic => JointType::Prismatic,
            JointKind::Fixed => continue,
        };
        joints.push(ModelJoint {
            name: body.name.clone(),
            type_,
            lower: body.limits.lower,
            upper: body.limits.upper,
            effort: body.limits.effort,
            velocity: body.limits.velocity,
            parent: info.map(|j| j.parent.clone()).unwrap_or_default(),
            child: info.map(|j| j.child.clone()).unwrap_or_default(),
            mass: body.inertia.m,
        });
    }
    let fixed = urdf.joints.iter().filter(|j| j.kind == JointKind::Fixed).count();
    Ok(ModelSummary {
        robot: urdf.name.clone(),
        joints,
        fixed_joints: u32::try_from(fixed).unwrap_or(u32::MAX),
        link_count: u32::try_from(urdf.tree.links.len()).unwrap_or(u32::MAX),
        total_mass: urdf.total_mass,
        locked: Vec::new(),
    })
}

/// The built-in models' summaries, in `BUILTIN` order, computed once.
pub fn builtin_summaries() -> &'static [(&'static str, ModelSummary)] {
    static SUMMARIES: std::sync::OnceLock<Vec<(&'static str, ModelSummary)>> = std::sync::OnceLock::new();
    SUMMARIES.get_or_init(|| {
        foftsim_urdf::BUILTIN
            .iter()
            .filter_map(|(name, text)| match summarize(text) {
                Ok((_, mut s)) => {
                    s.locked = crate::models::default_locked(name, ModelOrigin::Builtin)
                        .into_iter()
                        .map(|(joint, value)| crate::spec::LockedJoint { joint, value })
                        .collect();
                    Some((*name, s))
                }
                // A test parses every built-in model: this cannot happen in a tested build.
                Err(e) => {
                    tracing::error!(model = name, error = %e, "a built-in model does not parse");
                    None
                }
            })
            .collect()
    })
}

/// Parsed uploaded models kept in memory, at most this many (a study's children resolve their model once per run:
/// after the first, from here).
pub const CACHE_CAPACITY: usize = 64;

/// The service's [`ModelSource`] for uploaded models: a registry id (a UUID) is read from the `models` table once,
/// parsed once, and kept as a shared [`ResolvedModel`] ([`CACHE_CAPACITY`] at most). Any other name is
/// [`ModelError::NotFound`], so `Chain(registry, Builtins)` falls through to the built-ins. Cheap to clone.
///
/// `resolve` blocks on the database: call it on the blocking pool (spec validation and the workers do), never on
/// an async thread. A deleted model is [`ModelRegistry::forget`]-ed, so a later spec cannot name it.
#[derive(Clone)]
pub struct ModelRegistry {
    store: Backend,
    cache: Arc<Mutex<HashMap<Uuid, Arc<ResolvedModel>>>>,
    /// URDF parses done (cache misses that found a row): tests check that a model is parsed once.
    parses: Arc<std::sync::atomic::AtomicU64>,
}

impl std::fmt::Debug for ModelRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelRegistry").field("cached", &self.cached()).finish_non_exhaustive()
    }
}

impl ModelRegistry {
    pub fn new(store: Backend) -> Self {
        Self { store, cache: Arc::default(), parses: Arc::default() }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Uuid, Arc<ResolvedModel>>> {
        // A panic while holding the lock leaves a map that is still valid: keep using it.
        self.cache.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Models in memory.
    pub fn cached(&self) -> usize {
        self.lock().len()
    }

    /// URDF texts parsed so far.
    pub fn parses(&self) -> u64 {
        self.parses.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Drops a model from memory (after its row is deleted).
    pub fn forget(&self, id: Uuid) {
        self.lock().remove(&id);
    }

    fn not_found(name: &str) -> ModelError {
        ModelError::NotFound { name: name.to_owned(), known: builtin_names() }
    }
}

impl ModelSource for ModelRegistry {
    fn resolve(&self, name: &str) -> Result<Arc<ResolvedModel>, ModelError> {
        let Ok(id) = name.parse::<Uuid>() else { return Err(Self::not_found(name)) };
        if let Some(m) = self.lock().get(&id) {
            return Ok(Arc::clone(m));
        }
        let handle = tokio::runtime::Handle::try_current()
            .map_err(|_| ModelError::Unavailable("the model registry needs the service's runtime".into()))?;
        let row = handle
            .block_on(self.store.get_model(id))
            .map_err(|e| ModelError::Unavailable(e.unavailable().unwrap_or_else(|| e.to_string())))?
            .ok_or_else(|| Self::not_found(name))?;
        let model = Arc::new(ResolvedModel::from_urdf_text(name, ModelOrigin::Registry, &row.urdf)?);
        self.parses.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut cache = self.lock();
        if cache.len() >= CACHE_CAPACITY
            && let Some(evict) = cache.keys().next().copied()
        {
            cache.remove(&evict);
        }
        Ok(Arc::clone(cache.entry(id).or_insert(model)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_summaries_name_joints_in_q_order_with_limits_and_masses() {
        let all = builtin_summaries();
        assert_eq!(all.len(), foftsim_urdf::BUILTIN.len(), "every built-in model parses");
        let (_, ur5) = all.iter().find(|(n, _)| *n == "ur5").expect("ur5");
        let names: Vec<&str> = ur5.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint"
            ]
        );
        assert!(ur5.joints.iter().all(|j| j.type_ == JointType::Revolute && j.lower.is_some() && j.effort.is_some()));
        assert!(ur5.total_mass > 15.0 && ur5.total_mass < 25.0, "{}", ur5.total_mass);
        let moved: f64 = ur5.joints.iter().map(|j| j.mass).sum();
        assert!(moved <= ur5.total_mass && moved > 0.5 * ur5.total_mass);
        let (_, panda) = all.iter().find(|(n, _)| *n == "panda").expect("panda");
        assert_eq!(panda.joints.len(), 9);
        assert_eq!(panda.joints[8].type_, JointType::Prismatic);
    }

    #[test]
    fn the_registry_parses_a_model_once_and_forgets_a_deleted_one() {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().expect("runtime");
        let store = rt.block_on(Backend::connect("sqlite::memory:")).expect("store");
        let text = foftsim_urdf::builtin("double_pendulum").expect("dp").to_owned();
        let new = crate::store::models::NewModel {
            id: Uuid::now_v7(),
            name: "dp".into(),
            urdf: text,
            summary: "{}".into(),
            created_at: crate::store::now(),
        };
        rt.block_on(store.insert_model(&new)).expect("insert");
        let reg = ModelRegistry::new(store);
        let id = new.id.to_string();
        let resolve = |name: String| {
            let reg = reg.clone();
            rt.block_on(async move { tokio::task::spawn_blocking(move || reg.resolve(&name)).await }).expect("join")
        };
        let a = resolve(id.clone()).expect("resolves");
        assert_eq!(a.origin, ModelOrigin::Registry);
        assert_eq!(a.joints(&[]).expect("joints").len(), 2);
        for _ in 0..100 {
            assert!(Arc::ptr_eq(&a, &resolve(id.clone()).expect("resolves")));
        }
        assert_eq!(reg.parses(), 1, "a hundred resolutions, one parse");
        assert!(matches!(resolve("ur5".into()), Err(ModelError::NotFound { .. })), "names fall through");
        let other = Uuid::now_v7().to_string();
        assert!(matches!(resolve(other), Err(ModelError::NotFound { .. })));
        let chained = crate::models::Chain(reg.clone(), crate::models::Builtins);
        assert_eq!(chained.resolve("ur5").expect("builtin").origin, ModelOrigin::Builtin);
        reg.forget(new.id);
        assert_eq!(reg.cached(), 0);
        let pool = reg.store.sqlite().expect("SQLite").pool();
        rt.block_on(sqlx::query("DELETE FROM models").execute(pool)).expect("delete");
        assert!(matches!(resolve(id), Err(ModelError::NotFound { .. })), "a forgotten, deleted model is gone");
    }

    #[test]
    fn bad_urdf_names_the_element_and_line() {
        let text =
            "<robot name=\"r\">\n  <link name=\"a\"/>\n  <joint name=\"j\" type=\"spherical\">\n  </joint>\n</robot>";
        let e = summarize(text).expect_err("unknown joint type");
        assert!(e.0.contains("joint") && e.0.contains("line 3"), "{e}");
    }
}
