//! A study's aggregates, from stored metrics and bucket summaries only (never trajectories): per cell × variant ×
//! metric × joint the `foftsim_stats::Summary`; per cell × variant × joint the settled fraction with its
//! Clopper–Pearson interval; per cell × pair of variants × metric × joint the paired comparison (paired by
//! replicate; lower is better for every metric); per cell × variant × signal the percentile bands over runs of each
//! time bucket. Only succeeded children enter the aggregates; the counts say how many failed or were cancelled.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use strum::VariantArray;
use utoipa::ToSchema;

use super::MetricName;
use super::buckets::{Buckets, Signal};
use crate::result::Metrics;

/// Children of a study per status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct StatusCounts {
    pub queued: u64,
    pub running: u64,
    pub succeeded: u64,
    pub failed: u64,
    pub cancelled: u64,
}

/// A cell: its index and its axis values (axis pointer → value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CellInfo {
    pub index: u64,
    #[schema(value_type = Object)]
    pub axes: serde_json::Map<String, Value>,
}

/// Descriptive statistics of one metric over runs (null values, e.g. a settling time never reached, are counted in
/// `n` and left out of the rest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SummaryStats {
    /// Runs.
    pub n: u64,
    /// Runs with a value.
    pub n_valid: u64,
    #[schema(required = true)]
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1); null when n_valid < 2.
    #[schema(required = true)]
    pub std: Option<f64>,
    /// Student t 95 % interval of the mean [low, high]; null when n_valid < 2.
    #[schema(required = true)]
    pub ci95: Option<[f64; 2]>,
    #[schema(required = true)]
    pub min: Option<f64>,
    #[schema(required = true)]
    pub p5: Option<f64>,
    #[schema(required = true)]
    pub p25: Option<f64>,
    #[schema(required = true)]
    pub median: Option<f64>,
    #[schema(required = true)]
    pub p75: Option<f64>,
    #[schema(required = true)]
    pub p95: Option<f64>,
    #[schema(required = true)]
    pub max: Option<f64>,
}

impl From<foftsim_stats::Summary> for SummaryStats {
    fn from(s: foftsim_stats::Summary) -> Self {
        Self {
            n: s.n as u64,
            n_valid: s.n_valid as u64,
            mean: s.mean,
            std: s.std,
            ci95: s.ci95_mean.map(|(a, b)| [a, b]),
            min: s.min,
            p5: s.p5,
            p25: s.p25,
            median: s.median,
            p75: s.p75,
            p95: s.p95,
            max: s.max,
        }
    }
}

/// One metric of one joint in one cell and variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MetricSummary {
    pub cell: u64,
    pub variant: String,
    pub metric: MetricName,
    /// 1-based joint.
    pub joint: u32,
    pub summary: SummaryStats,
}

/// The fraction of runs that settled (settling time not null), per cell, variant and joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SettledFraction {
    pub cell: u64,
    pub variant: String,
    pub joint: u32,
    pub n: u64,
    pub settled: u64,
    #[schema(required = true)]
    pub fraction: Option<f64>,
    /// Clopper–Pearson 95 % interval [low, high].
    #[schema(required = true)]
    pub ci95: Option<[f64; 2]>,
}

/// A paired comparison of variants `a` and `b` on one metric and joint in one cell: pairs share cell and replicate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Comparison {
    pub cell: u64,
    pub a: String,
    pub b: String,
    pub metric: MetricName,
    pub joint: u32,
    /// Pairs with both values present.
    pub n_pairs: u64,
    /// Mean of a − b.
    #[schema(required = true)]
    pub mean_difference: Option<f64>,
    /// Student t 95 % interval of the mean difference.
    #[schema(required = true)]
    pub ci95: Option<[f64; 2]>,
    /// Fraction of pairs where a is lower (better).
    #[schema(required = true)]
    pub a_better: Option<f64>,
    #[schema(required = true)]
    pub b_better: Option<f64>,
    #[schema(required = true)]
    pub ties: Option<f64>,
    /// Two-sided Wilcoxon signed-rank p-value (SciPy's defaults); null when no pair differs.
    #[schema(required = true)]
    pub wilcoxon_p: Option<f64>,
}

/// Aggregates of a study's succeeded children.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StudySummary {
    pub study_id: uuid::Uuid,
    /// Whether every child is final (otherwise a partial summary of what has finished).
    pub complete: bool,
    pub total: u64,
    pub counts: StatusCounts,
    pub cells: Vec<CellInfo>,
    pub variants: Vec<String>,
    pub metrics: Vec<MetricSummary>,
    pub settled: Vec<SettledFraction>,
    pub comparisons: Vec<Comparison>,
}

/// One succeeded child's place and metrics.
#[derive(Debug, Clone)]
pub struct RunMetrics {
    pub cell: u64,
    pub variant: u32,
    pub replicate: u64,
    pub metrics: Metrics,
}

/// The per-joint values of `metric` for every replicate 0..replicates of one cell and variant (NaN: missing).
fn column(runs: &BTreeMap<u64, &Metrics>, metric: MetricName, joint: usize, replicates: u64) -> Vec<f64> {
    (0..replicates)
        .map(|r| runs.get(&r).and_then(|m| metric.values(m).get(joint).copied().flatten()).unwrap_or(f64::NAN))
        .collect()
}

/// The aggregates (without id, counts and cells, which the caller fills in).
pub fn aggregate(
    variants: &[String],
    cells: u64,
    replicates: u64,
    joints: usize,
    runs: &[RunMetrics],
) -> (Vec<MetricSummary>, Vec<SettledFraction>, Vec<Comparison>) {
    // (cell, variant) → replicate → metrics.
    let mut by: BTreeMap<(u64, u32), BTreeMap<u64, &Metrics>> = BTreeMap::new();
    for r in runs {
        by.entry((r.cell, r.variant)).or_default().insert(r.replicate, &r.metrics);
    }
    let empty = BTreeMap::new();
    let mut metrics = Vec::new();
    let mut settled = Vec::new();
    let mut comparisons = Vec::new();
    for cell in 0..cells {
        for (v, vname) in variants.iter().enumerate() {
            let runs = by.get(&(cell, v as u32)).unwrap_or(&empty);
            for &metric in MetricName::VARIANTS {
                for j in 0..joints {
                    // Only the runs that succeeded: n counts them.
                    let vals: Vec<f64> =
                        runs.values().map(|m| metric.values(m).get(j).copied().flatten().unwrap_or(f64::NAN)).collect();
                    let summary = foftsim_stats::Summary::of(&vals);
                    if metric == MetricName::SettlingTime {
                        let p = foftsim_stats::proportion(summary.n_valid as u64, summary.n as u64).ok();
                        settled.push(SettledFraction {
                            cell,
                            variant: vname.clone(),
                            joint: j as u32 + 1,
                            n: summary.n as u64,
                            settled: summary.n_valid as u64,
                            fraction: p.as_ref().and_then(|p| p.fraction),
                            ci95: p.and_then(|p| p.ci95).map(|(a, b)| [a, b]),
                        });
                    }
                    metrics.push(MetricSummary {
                        cell,
                        variant: vname.clone(),
                        metric,
                        joint: j as u32 + 1,
                        summary: summary.into(),
                    });
                }
            }
        }
        for a in 0..variants.len() {
            for b in a + 1..variants.len() {
                let ra = by.get(&(cell, a as u32)).unwrap_or(&empty);
                let rb = by.get(&(cell, b as u32)).unwrap_or(&empty);
                for &metric in MetricName::VARIANTS {
                    for j in 0..joints {
                        let xa = column(ra, metric, j, replicates);
                        let xb = column(rb, metric, j, replicates);
                        let Ok(p) = foftsim_stats::paired(&xa, &xb, true) else { continue };
                        comparisons.push(Comparison {
                            cell,
                            a: variants[a].clone(),
                            b: variants[b].clone(),
                            metric,
                            joint: j as u32 + 1,
                            n_pairs: p.n_pairs as u64,
                            mean_difference: p.mean_diff,
                            ci95: p.ci95_diff.map(|(x, y)| [x, y]),
                            a_better: p.frac_a_better,
                            b_better: p.frac_b_better,
                            ties: p.frac_ties,
                            wilcoxon_p: p.wilcoxon.map(|w| w.p_value),
                        });
                    }
                }
            }
        }
    }
    (metrics, settled, comparisons)
}

/// Percentile bands of one signal over runs, per time bucket.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Bands {
    pub cell: u64,
    pub variant: String,
    pub signal: Signal,
    /// Runs the bands are computed over (the succeeded runs of the cell and variant).
    pub n: u64,
    /// Mean time of each bucket in s (of the first run).
    pub t: Vec<f64>,
    /// Per joint.
    pub joints: Vec<Band>,
}

/// p5, p25, p50, p75, p95 per bucket of one joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Band {
    pub p5: Vec<f64>,
    pub p25: Vec<f64>,
    pub p50: Vec<f64>,
    pub p75: Vec<f64>,
    pub p95: Vec<f64>,
}

/// The bands of `signal` over `runs` (bucket summaries of one cell and variant). Runs with fewer buckets than the
/// first (another duration) are left out.
pub fn bands(cell: u64, variant: &str, signal: Signal, runs: &[Buckets]) -> Bands {
    let Some(first) = runs.first() else {
        return Bands { cell, variant: variant.to_owned(), signal, n: 0, t: Vec::new(), joints: Vec::new() };
    };
    let b = first.t.len();
    let joints = first.signal(signal).len();
    let used: Vec<&Buckets> = runs.iter().filter(|r| r.t.len() == b && r.signal(signal).len() == joints).collect();
    let ps = [5.0, 25.0, 50.0, 75.0, 95.0];
    let mut scratch = vec![0.0; used.len()];
    let mut out = [0.0; 5];
    let mut bands_out = Vec::with_capacity(joints);
    for j in 0..joints {
        let mut band = Band { p5: vec![], p25: vec![], p50: vec![], p75: vec![], p95: vec![] };
        for k in 0..b {
            for (slot, r) in scratch.iter_mut().zip(&used) {
                *slot = f64::from(r.signal(signal)[j][k]);
            }
            if foftsim_stats::percentiles_into(&mut scratch, &ps, &mut out).is_err() {
                out = [f64::NAN; 5];
            }
            band.p5.push(out[0]);
            band.p25.push(out[1]);
            band.p50.push(out[2]);
            band.p75.push(out[3]);
            band.p95.push(out[4]);
        }
        bands_out.push(band);
    }
    Bands {
        cell,
        variant: variant.to_owned(),
        signal,
        n: used.len() as u64,
        t: first.t.iter().map(|&x| f64::from(x)).collect(),
        joints: bands_out,
    }
}
