//! `GET /experiments/{id}/poses`: the arm's pose along a succeeded run, for the dashboard's robot view.
//!
//! The stored trajectory's `q` and `q_d` columns are read a block at a time and `max_points` evenly spaced rows
//! picked (the first and the last included); each row goes through forward kinematics
//! ([`crate::sim::rigid::kinematics`]) of the model the spec names (resolved as the workers resolve it: the
//! registry, then the built-ins; the spec's locked joints, or the model's default ones). The paper's arm (a spec
//! without `model`) is drawn in closed form with the simulated plant's l₁ and l₂ in the x–z plane of
//! `models/paper_arm.urdf` (q = 0 along x, a positive q lifts the arm). Positions in metres, world coordinates
//! (z up).

use axum::Json;
use axum::extract::State;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;
use uuid::Uuid;

use super::AppState;
use super::error::{ApiError, ExperimentNotFound, Problem};
use super::experiments::not_found;
use super::extract::{ApiPath, ApiQuery};
use crate::models::{ModelError, ModelSource};
use crate::sim::rigid::kinematics::{Kinematics, Skeleton, two_link_points};
use crate::spec::ExperimentSpec;
use crate::store::trajectories::{ResultRead, ResultReader, StoredTrajectory};

/// Fewest and most poses one request may ask for, and the default.
pub const POSES_MIN: u32 = 2;
pub const POSES_MAX: u32 = 5_000;
pub const POSES_DEFAULT: u32 = 300;

fn poses_default() -> u32 {
    POSES_DEFAULT
}

/// Query of `GET /experiments/{id}/poses`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PosesQuery {
    /// At most this many poses, at evenly spaced rows of the stored trajectory, the first and the last included.
    /// Not less than the number of rows: every row.
    #[param(minimum = 2, maximum = 5000, default = poses_default)]
    pub max_points: Option<u32>,
}

/// The arm's pose at a run's sampled times: the points a drawing joins, and their world positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Poses {
    /// The points' names: the model's root link, each moving body's link, the leaf links (such as `tool0`), the
    /// links where the tree branches, and `<link> (centre of mass)` below a body with nothing below it (a URDF gives
    /// no length for its last link). The paper's arm: `base`, `elbow`, `tip`.
    pub links: Vec<String>,
    /// The segments to draw, as pairs of indices into `links` (parent, child).
    pub segments: Vec<[usize; 2]>,
    /// Time of each pose in s.
    pub t: Vec<f64>,
    /// Per pose (time), per point, its world position (x, y, z) in m, at the run's q.
    pub q: Vec<Vec<[f64; 3]>>,
    /// The same at the reference q_d (the pose the controller tracks).
    pub q_d: Vec<Vec<[f64; 3]>>,
}

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(get_poses))
}

/// Get the arm's poses along a succeeded experiment, for drawing it.
///
/// Forward kinematics of the spec's model (or the paper's arm, in closed form) at `max_points` evenly spaced
/// samples of the stored trajectory: each point's world position at the run's q and at the reference q_d.
#[utoipa::path(
    get,
    path = "/experiments/{id}/poses",
    tag = "experiments",
    operation_id = "get_poses",
    params(("id" = Uuid, Path, description = "Experiment id."), PosesQuery),
    responses(
        (status = 200, description = "The poses.", body = Poses),
        (status = 400, description = "The id is not a UUID or `max_points` is not in [2, 5000].", body = Problem,
            content_type = "application/problem+json"),
        (status = 404, response = ExperimentNotFound),
        (status = 409, description = "The experiment has not succeeded (yet), or keeps no trajectory.",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The database or the model registry cannot serve now.", body = Problem,
            content_type = "application/problem+json"),
    ),
)]
async fn get_poses(
    State(st): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
    ApiQuery(query): ApiQuery<PosesQuery>,
) -> Result<Json<Poses>, ApiError> {
    let max_points = query.max_points.unwrap_or(POSES_DEFAULT);
    if !(POSES_MIN..=POSES_MAX).contains(&max_points) {
        return Err(ApiError::bad_request(
            "invalid-query",
            format!("max_points must be in [{POSES_MIN}, {POSES_MAX}]; got {max_points}"),
        ));
    }
    // The spec first (it never changes once stored), then the status and the trajectory in one snapshot: a DELETE
    // in between makes the second read a 404.
    let Some(row) = st.store.get_experiment(id).await? else { return Err(not_found(id)) };
    let spec: ExperimentSpec = serde_json::from_str(&row.spec)
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("the stored spec of {id} does not parse: {e}")))?;
    let (stored, reader) = match st.store.get_result(id).await? {
        ResultRead::NotFound => return Err(not_found(id)),
        ResultRead::NoResult(status) => {
            return Err(ApiError::conflict(
                "no-trajectory",
                format!("experiment {id} is {status}; its poses exist once it has succeeded"),
            ));
        }
        ResultRead::NotKept => {
            return Err(ApiError::conflict(
                "trajectory-not-kept",
                format!("experiment {id} is a study child that keeps no trajectory (keep_trajectories)"),
            ));
        }
        ResultRead::Found(stored, reader) => (stored, reader),
    };
    let models = st.jobs.model_source();
    let rt = tokio::runtime::Handle::current();
    // Resolving a registry model reads the database and the kinematics is CPU work: off the async threads.
    let poses = tokio::task::spawn_blocking(move || poses_of(&spec, models.as_ref(), stored, reader, &rt, max_points))
        .await
        .map_err(|e| ApiError::Internal(e.into()))??;
    Ok(Json(poses))
}

/// How the points of a spec's arm are placed.
enum Arm {
    /// A URDF model: its skeleton and kinematics workspace.
    Model { model: Box<crate::sim::rigid::Model>, skeleton: Skeleton, fk: Kinematics },
    /// The paper's arm in closed form: l₁, l₂.
    Paper { l1: f64, l2: f64 },
}

impl Arm {
    fn of(spec: &ExperimentSpec, models: &dyn ModelSource) -> Result<Self, ApiError> {
        let Some(name) = &spec.model else {
            let p = spec.plant.actual_params();
            return Ok(Arm::Paper { l1: p.l1, l2: p.l2 });
        };
        let resolved = models.resolve(name).map_err(|e| match e {
            ModelError::Unavailable(why) => ApiError::Unavailable(why),
            // A model still named by a stored experiment cannot be deleted; this is not the client's doing.
            other => ApiError::Internal(anyhow::anyhow!("the model of a stored experiment: {other}")),
        })?;
        let locked: Vec<(String, f64)> = match spec.robot.as_ref().and_then(|r| r.locked.as_ref()) {
            None => resolved.default_locked.clone(),
            Some(l) => l.iter().map(|j| (j.joint.clone(), j.value)).collect(),
        };
        let model = resolved
            .model(&locked, crate::sim::rigid::Model::DEFAULT_GRAVITY)
            .map_err(|e| ApiError::Internal(anyhow::anyhow!("the model of a stored experiment: {e}")))?;
        let locked: Vec<(&str, f64)> = locked.iter().map(|(n, v)| (n.as_str(), *v)).collect();
        let skeleton = Skeleton::from_tree(&resolved.urdf.tree, &model, &locked)
            .map_err(|e| ApiError::Internal(anyhow::anyhow!("{e}")))?;
        let fk = Kinematics::new(&model);
        Ok(Arm::Model { model: Box::new(model), skeleton, fk })
    }

    fn dof(&self) -> usize {
        match self {
            Arm::Model { model, .. } => model.dof(),
            Arm::Paper { .. } => 2,
        }
    }

    fn links(&self) -> (Vec<String>, Vec<[usize; 2]>) {
        match self {
            Arm::Model { skeleton, .. } => (
                skeleton.points.iter().map(|p| p.name.clone()).collect(),
                skeleton.segments().map(|(a, b)| [a, b]).collect(),
            ),
            Arm::Paper { .. } => (vec!["base".into(), "elbow".into(), "tip".into()], vec![[0, 1], [1, 2]]),
        }
    }

    /// The points' positions at q.
    fn pose(&mut self, q: &[f64], out: &mut Vec<[f64; 3]>) {
        out.clear();
        let xyz = |v: Vector3<f64>| [v.x, v.y, v.z];
        match self {
            Arm::Model { model, skeleton, fk } => {
                fk.forward(model, q);
                out.extend((0..skeleton.points.len()).map(|k| xyz(skeleton.position(fk, k))));
            }
            Arm::Paper { l1, l2 } => out.extend(two_link_points(*l1, *l2, q[0], q[1]).map(xyz)),
        }
    }
}

/// `m` evenly spaced row indices of `rows` (every row when there are no more than `m`), first and last included.
pub fn picked_rows(rows: usize, m: usize) -> Vec<usize> {
    if rows <= m {
        return (0..rows).collect();
    }
    // Round to nearest: row k·(rows − 1)/(m − 1), exact in integers.
    (0..m).map(|k| (2 * k * (rows - 1) + (m - 1)) / (2 * (m - 1))).collect()
}

/// Column `name` of a stored trajectory at the rows `picked` (ascending), read one block at a time.
fn column_at(
    stored: &StoredTrajectory,
    decoded: Option<&crate::store::trajectories::Columns>,
    reader: &mut ResultReader,
    rt: &tokio::runtime::Handle,
    name: &str,
    picked: &[usize],
) -> Result<Vec<f64>, ApiError> {
    let k = stored
        .column_names
        .iter()
        .position(|c| c == name)
        .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("the stored trajectory has no column `{name}`")))?;
    if let Some(columns) = decoded {
        return Ok(picked.iter().map(|&r| columns[k].1[r]).collect());
    }
    let block_rows = stored.block_rows().unwrap_or(stored.row_count.max(1));
    let mut out = Vec::with_capacity(picked.len());
    let mut i = 0;
    while i < picked.len() {
        let b = picked[i] / block_rows;
        let lo = b * block_rows;
        let n = block_rows.min(stored.row_count - lo);
        let block = rt.block_on(reader.block(k, b, n))?.ok_or_else(|| {
            ApiError::Internal(anyhow::anyhow!("block {b} of column {k} of a stored trajectory is missing"))
        })?;
        while i < picked.len() && picked[i] < lo + n {
            out.push(block[picked[i] - lo]);
            i += 1;
        }
    }
    Ok(out)
}

fn poses_of(
    spec: &ExperimentSpec,
    models: &dyn ModelSource,
    stored: StoredTrajectory,
    mut reader: ResultReader,
    rt: &tokio::runtime::Handle,
    max_points: u32,
) -> Result<Poses, ApiError> {
    let mut arm = Arm::of(spec, models)?;
    let n = arm.dof();
    let picked = picked_rows(stored.row_count, max_points as usize);
    let decoded = match stored.block_rows() {
        Some(_) => None,
        None => Some(stored.clone().decode()?),
    };
    let mut read = |name: &str| column_at(&stored, decoded.as_ref(), &mut reader, rt, name, &picked);
    let t = read("t")?;
    let q: Vec<Vec<f64>> = (1..=n).map(|j| read(&format!("q{j}"))).collect::<Result<_, _>>()?;
    let q_d: Vec<Vec<f64>> = (1..=n).map(|j| read(&format!("q_d{j}"))).collect::<Result<_, _>>()?;
    drop(reader);
    let (links, segments) = arm.links();
    let mut frames = |cols: &[Vec<f64>]| {
        let mut row = vec![0.0; n];
        let mut out = Vec::with_capacity(picked.len());
        for r in 0..picked.len() {
            for (j, c) in cols.iter().enumerate() {
                row[j] = c[r];
            }
            let mut pose = Vec::with_capacity(links.len());
            arm.pose(&row, &mut pose);
            out.push(pose);
        }
        out
    };
    let q = frames(&q);
    let q_d = frames(&q_d);
    Ok(Poses { links, segments, t, q, q_d })
}

#[cfg(test)]
mod tests {
    use super::picked_rows;

    #[test]
    fn picked_rows_are_evenly_spaced_with_both_ends() {
        assert_eq!(picked_rows(5, 10), [0, 1, 2, 3, 4]);
        assert_eq!(picked_rows(11, 3), [0, 5, 10]);
        assert_eq!(picked_rows(10, 4), [0, 3, 6, 9]);
        assert_eq!(picked_rows(501, 2), [0, 500]);
        let p = picked_rows(20_001, 300);
        assert_eq!((p.len(), p[0], p[299]), (300, 0, 20_000));
        assert!(p.windows(2).all(|w| w[1] > w[0] && (w[1] - w[0]).abs_diff(20_000 / 299) <= 1));
    }
}
