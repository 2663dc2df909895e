//! Studies in the job system: inserting children in batches, resuming that after a restart, and finalising a
//! study once its last child is final (representatives re-run with their trajectory, the summary computed from
//! stored metrics and stored).

use std::collections::BTreeMap;

use uuid::Uuid;

use super::Jobs;
use crate::result::Metrics;
use crate::runner;
use crate::sim::run::NoObserver;
use crate::spec::FieldError;
use crate::store::codec;
use crate::store::studies::{ChildRow, Counts, NewChild, StudyRow, StudyState};
use crate::store::{self as db, Status, StoreError};
use crate::study::summary::{self, CellInfo, RunMetrics, StatusCounts, StudySummary};
use crate::study::{KeepTrajectories, MetricName, Plan, StudySpec};

/// Children per insert transaction.
pub const BATCH: u64 = 500;

/// How often an API process on PostgreSQL looks for studies to finalise (their last child finished elsewhere).
pub const STUDY_SWEEP: std::time::Duration = std::time::Duration::from_millis(250);

impl From<Counts> for StatusCounts {
    fn from(c: Counts) -> Self {
        Self { queued: c.queued, running: c.running, succeeded: c.succeeded, failed: c.failed, cancelled: c.cancelled }
    }
}

/// Why a study could not be planned again from its stored spec.
fn replan_error(e: Vec<FieldError>) -> StoreError {
    StoreError::Corrupt(format!(
        "the stored study no longer plans: {}",
        e.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    ))
}

/// The plan of a stored study (the stored spec was checked at submission; the run cap is not applied again).
/// Runs on the blocking pool: a registry model is resolved from the database.
pub async fn plan_of(
    row: &StudyRow,
    limits: &crate::spec::Limits,
    models: std::sync::Arc<dyn crate::models::ModelSource>,
) -> Result<Plan, StoreError> {
    let spec: StudySpec = serde_json::from_str(&row.spec).map_err(|e| StoreError::Corrupt(e.to_string()))?;
    let limits = *limits;
    tokio::task::spawn_blocking(move || Plan::with_models(spec, &limits, u64::MAX, models))
        .await
        .map_err(|e| StoreError::Corrupt(format!("the study's plan task failed: {e}")))?
        .map_err(replan_error)
}

impl Jobs {
    /// Stores a checked study and its first batch of children; the rest are inserted in the background (a
    /// restart resumes them). Returns the study id.
    pub async fn submit_study(&self, plan: Plan) -> Result<Uuid, StoreError> {
        let id = Uuid::now_v7();
        let spec = serde_json::to_string(&plan.spec).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        self.inner.store.insert_study(id, plan.spec.name.as_deref(), &spec, plan.total, db::now()).await?;
        let plan = std::sync::Arc::new(plan);
        let next = self.insert_batch(id, &plan, 0).await?;
        if let Some(from) = next {
            let jobs = self.clone();
            self.inner.workers.spawn(async move { jobs.expand_from(id, plan, from).await });
        }
        Ok(id)
    }

    /// Inserts the batch starting at `from`; the next start, or `None` when done (or the study is gone).
    async fn insert_batch(&self, id: Uuid, plan: &std::sync::Arc<Plan>, from: u64) -> Result<Option<u64>, StoreError> {
        let to = (from + BATCH).min(plan.total);
        let p = std::sync::Arc::clone(plan);
        let children = tokio::task::spawn_blocking(move || build_children(&p, from, to))
            .await
            .map_err(|e| StoreError::Corrupt(format!("building children: {e}")))??;
        let inserted = self.inner.store.insert_children(id, from, &children, db::now()).await?;
        self.study_work();
        Ok((inserted && to < plan.total).then_some(to))
    }

    async fn expand_from(self, id: Uuid, plan: std::sync::Arc<Plan>, mut from: u64) {
        loop {
            if self.inner.stopping.is_cancelled() {
                return;
            }
            match self.insert_batch(id, &plan, from).await {
                Ok(Some(next)) => from = next,
                Ok(None) => return,
                Err(e) => {
                    tracing::warn!(study_id = %id, error = %e, from, "inserting study children failed; retrying");
                    tokio::time::sleep(std::time::Duration::from_millis(500)).await;
                }
            }
        }
    }

    /// Start-up: redoes interrupted finalisations, resumes expansions, finalises studies whose children are all
    /// final.
    pub async fn recover_studies(&self) -> Result<(), StoreError> {
        self.inner.store.reopen_finalizing().await?;
        for row in self.inner.store.open_studies().await? {
            if row.expanded < row.total {
                let plan = plan_of(&row, self.limits(), self.model_source()).await?;
                let jobs = self.clone();
                let from = u64::try_from(row.expanded).unwrap_or(0);
                self.inner
                    .workers
                    .spawn(async move { jobs.expand_from(row.id, std::sync::Arc::new(plan), from).await });
            } else {
                self.finalize_if_done(row.id).await?;
            }
        }
        self.study_work();
        Ok(())
    }

    /// On PostgreSQL, where the children run in other processes: every [`STUDY_SWEEP`], finalises the studies
    /// whose children are all inserted and final (the conditional `active → finalizing` lets one process through,
    /// so any number of API processes may sweep). Ends at shutdown.
    pub fn spawn_study_sweep(&self) {
        let jobs = self.clone();
        self.inner.workers.spawn(async move {
            loop {
                tokio::select! {
                    () = jobs.inner.stopping.cancelled() => return,
                    () = tokio::time::sleep(STUDY_SWEEP) => {}
                }
                match jobs.inner.store.open_studies().await {
                    Ok(rows) => {
                        for row in rows.iter().filter(|r| r.status == StudyState::Active && r.expanded == r.total) {
                            jobs.finalize_logged(row.id).await;
                        }
                    }
                    Err(e) => tracing::warn!(error = %e, "looking for studies to finalise failed; retrying"),
                }
            }
        });
    }

    /// Finalises the study if every child is inserted and final (one caller wins).
    pub(crate) async fn finalize_if_done(&self, id: Uuid) -> Result<(), StoreError> {
        if !self.inner.store.begin_finalize(id).await? {
            return Ok(());
        }
        self.complete_finalize(id).await
    }

    /// Finalises a study this caller moved to `finalizing`: representatives, summary, final status.
    pub(crate) async fn complete_finalize(&self, id: Uuid) -> Result<(), StoreError> {
        let store = &self.inner.store;
        let Some(row) = store.get_study(id).await? else { return Ok(()) };
        let plan = plan_of(&row, self.limits(), self.model_source()).await?;
        if plan.spec.keep_trajectories == KeepTrajectories::Representatives {
            self.store_representatives(id, &plan).await?;
        }
        let summary = self.summary(&row, &plan).await?;
        let status = if summary.counts.succeeded > 0 { StudyState::Succeeded } else { StudyState::Failed };
        let json = serde_json::to_string(&summary).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        if store.finish_study(id, status, &json, db::now()).await? {
            tracing::info!(study_id = %id, %status, total = plan.total, "study finished");
        }
        Ok(())
    }

    /// Per cell and variant: the best, median and worst succeeded run by the representative metric (mean over the
    /// joints; a run without a value ranks last) and replicate 0, re-run with their trajectory.
    async fn store_representatives(&self, id: Uuid, plan: &Plan) -> Result<(), StoreError> {
        let rows = self.inner.store.study_children(id, None, None).await?;
        let roles = representatives(&rows, plan.spec.representative_metric);
        for (child, roles) in roles {
            let Some(spec_text) = self.inner.store.experiment_spec(child).await? else { continue };
            let limits = *self.limits();
            let models = self.model_source();
            let encoded = tokio::task::spawn_blocking(move || {
                let spec = crate::spec::parse_json(&spec_text).ok()?;
                let out = runner::run_spec_with(&spec, &limits, models.as_ref(), &mut NoObserver).ok()?;
                codec::encode_chunks(&out.columns, codec::CHUNK_ROWS).ok()
            })
            .await
            .ok()
            .flatten();
            self.inner.store.store_representative(child, &roles.join(","), encoded.as_ref()).await?;
        }
        Ok(())
    }

    /// The summary of a study from what has finished (complete once every child is final).
    pub async fn summary(&self, row: &StudyRow, plan: &Plan) -> Result<StudySummary, StoreError> {
        let counts = self.inner.store.study_counts(row.id).await?;
        let rows = self.inner.store.study_children(row.id, None, None).await?;
        let variants = plan.variant_names();
        let cells = plan.cells.len() as u64;
        let replicates = plan.spec.replicates.count;
        let axes: Vec<String> = plan.spec.axes.iter().map(|a| a.pointer.clone()).collect();
        let cell_info: Vec<CellInfo> = plan
            .cells
            .iter()
            .enumerate()
            .map(|(i, vals)| CellInfo {
                index: i as u64,
                axes: axes.iter().cloned().zip(vals.iter().cloned()).collect(),
            })
            .collect();
        let id = row.id;
        let total = plan.total;
        let complete = counts.open() == 0 && row.expanded == row.total;
        tokio::task::spawn_blocking(move || {
            let runs = run_metrics(&rows)?;
            let (metrics, settled, comparisons) =
                summary::aggregate(&variants, cells, replicates, crate::spec::DOF, &runs);
            Ok(StudySummary {
                study_id: id,
                complete,
                total,
                counts: counts.into(),
                cells: cell_info,
                variants,
                metrics,
                settled,
                comparisons,
            })
        })
        .await
        .map_err(|e| StoreError::Corrupt(format!("summary: {e}")))?
    }
}

/// The metrics of the succeeded children.
pub fn run_metrics(rows: &[ChildRow]) -> Result<Vec<RunMetrics>, StoreError> {
    rows.iter()
        .filter(|r| r.status == Status::Succeeded)
        .filter_map(|r| r.metrics.as_ref().map(|m| (r, m)))
        .map(|(r, m)| {
            let metrics: Metrics = serde_json::from_str(m).map_err(|e| StoreError::Corrupt(e.to_string()))?;
            Ok(RunMetrics {
                cell: u64::try_from(r.cell).unwrap_or(0),
                variant: u32::try_from(r.variant).unwrap_or(0),
                replicate: u64::try_from(r.replicate).unwrap_or(0),
                metrics,
            })
        })
        .collect()
}

/// The mean over the joints of a metric (None when a joint has no value).
pub fn score(m: &Metrics, metric: MetricName) -> Option<f64> {
    let v = metric.values(m);
    let n = v.len() as f64;
    v.into_iter().sum::<Option<f64>>().map(|s| s / n)
}

/// (score, replicate, id) of a run, for ranking.
type Ranked = (f64, i64, Uuid);

/// Representative children and their roles, per cell and variant.
pub fn representatives(rows: &[ChildRow], metric: MetricName) -> BTreeMap<Uuid, Vec<&'static str>> {
    let mut groups: BTreeMap<(i64, i64), Vec<Ranked>> = BTreeMap::new();
    let mut out: BTreeMap<Uuid, Vec<&'static str>> = BTreeMap::new();
    for r in rows {
        if r.replicate == 0 {
            out.entry(r.id).or_default().push("nominal");
        }
        if r.status != Status::Succeeded {
            continue;
        }
        let s = r
            .metrics
            .as_deref()
            .and_then(|m| serde_json::from_str::<Metrics>(m).ok())
            .and_then(|m| score(&m, metric))
            .unwrap_or(f64::INFINITY);
        groups.entry((r.cell, r.variant)).or_default().push((s, r.replicate, r.id));
    }
    for runs in groups.values_mut() {
        runs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let n = runs.len();
        if n == 0 {
            continue;
        }
        for (role, k) in [("best", 0), ("median", (n - 1) / 2), ("worst", n - 1)] {
            out.entry(runs[k].2).or_default().push(role);
        }
    }
    out
}

/// Children `from..to` of a plan as rows to insert.
fn build_children(plan: &Plan, from: u64, to: u64) -> Result<Vec<NewChild>, StoreError> {
    let mut cache = std::collections::HashMap::new();
    let keep = plan.spec.keep_trajectories == KeepTrajectories::All;
    (from..to)
        .map(|k| {
            let c = plan.checked_child(k, &mut cache).map_err(replan_error)?;
            Ok(NewChild {
                id: Uuid::now_v7(),
                name: c.spec.name.clone(),
                controller: c.spec.controller.type_name().to_owned(),
                spec: serde_json::to_string(&c.spec).map_err(|e| StoreError::Corrupt(e.to_string()))?,
                cell: c.key.cell,
                variant: c.key.variant,
                replicate: c.key.replicate,
                keep_trajectory: keep,
            })
        })
        .collect()
}
