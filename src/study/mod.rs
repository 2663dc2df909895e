//! Studies: a base experiment spec varied along axes (a grid of values or samples of distributions), compared across
//! variants (paired: every variant runs on the same cells and the same replicate seeds), each combination repeated
//! over replicate seeds. No HTTP, no database: the wire type of a study ([`StudySpec`]), its validation and its
//! expansion into child experiment specs ([`plan::Plan`]), and the compact per-child summary the bands are built
//! from ([`buckets`]).
//!
//! The same study spec always gives the same children: random designs draw from a ChaCha20 stream seeded by the
//! design's `seed`, and a child is a pure function of its index.

pub mod buckets;
pub mod plan;
pub mod summary;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use utoipa::ToSchema;

pub use plan::{Child, ChildKey, Plan};

/// Largest `samples` of a random or Latin-hypercube design.
pub const MAX_SAMPLES: u64 = 100_000;
/// Largest number of values of a grid axis.
pub const MAX_VALUES: usize = 10_000;
/// Largest replicate count.
pub const MAX_REPLICATES: u64 = 100_000;
/// Most variants of a study.
pub const MAX_VARIANTS: usize = 16;
/// Most axes of a study.
pub const MAX_AXES: usize = 16;
/// Default cap on the runs of one study (`--max-study-runs`).
pub const DEFAULT_MAX_RUNS: u64 = 100_000;

/// A study: many runs of one base spec, varied along axes, compared across variants, repeated over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
#[schema(example = json!({
    "name": "Scenario 2, 100 seeds",
    "base": {"noise": {"seed": 1}},
    "variants": [
        {"name": "foftntsm", "set": {"/controller": {"type": "foftntsm"}}},
        {"name": "ftsmc", "set": {"/controller": {"type": "ftsmc"}}}
    ],
    "replicates": {"count": 100}
}))]
pub struct StudySpec {
    /// Free-form label (at most 200 characters).
    pub name: Option<String>,
    /// The base experiment spec every child starts from. Default `{}`: the paper's Scenario 1.
    #[schema(value_type = crate::spec::ExperimentSpec)]
    pub base: Value,
    /// The spec fields varied, each by JSON pointer into the normalised child spec. Default: none (one cell).
    #[schema(max_items = 16)]
    pub axes: Vec<Axis>,
    /// How the axes' values combine into cells. Default: `grid`.
    pub design: Design,
    /// The variants compared, paired. Default: one variant `base` that changes nothing.
    #[schema(max_items = 16)]
    pub variants: Vec<Variant>,
    /// How often each cell and variant is repeated, and which seed changes between repetitions.
    pub replicates: Replicates,
    /// Which children keep their full trajectory. Default `none`.
    pub keep_trajectories: KeepTrajectories,
    /// The metric (mean over the joints) that ranks runs for `keep_trajectories: representatives`. Default `iae`.
    pub representative_metric: MetricName,
}

impl Default for StudySpec {
    fn default() -> Self {
        Self {
            name: None,
            base: Value::Object(Map::new()),
            axes: Vec::new(),
            design: Design::Grid,
            variants: vec![Variant::default()],
            replicates: Replicates::default(),
            keep_trajectories: KeepTrajectories::None,
            representative_metric: MetricName::Iae,
        }
    }
}

/// One varied field: a list of values (`grid`) or a distribution (`random`, `latin_hypercube`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// JSON pointer of the field in the normalised child spec, e.g. `/controller/beta`, `/noise/position_std/0`.
    pub pointer: String,
    /// The values, for a `grid` design (1 to 10 000 JSON values).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<Value>>,
    /// The distribution, for a `random` or `latin_hypercube` design.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distribution: Option<Distribution>,
}

/// The published schema of [`Axis::values`]: an array of any JSON values (absent when not given). Put in by
/// [`crate::api::doc::finish`] after the document is read back: utoipa reads an array schema whose items are any
/// value back as an object schema, losing `items` and the bounds, and client generators (openapi-python-client) then
/// drop every study type.
pub fn axis_values_schema() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{Array, Object, SchemaType};
    let mut any = Object::with_type(SchemaType::AnyValue);
    // With a description, so that the item schema is written (an empty one is left out as the default).
    any.description = Some("A JSON value for the field, of its type.".to_owned());
    let mut values = Array::new(any);
    values.description = Some("The values, for a `grid` design (1 to 10 000 JSON values).".to_owned());
    values.min_items = Some(1);
    values.max_items = Some(10_000);
    values
}

/// A distribution of a numeric axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Distribution {
    /// Uniform on [low, high).
    Uniform { low: f64, high: f64 },
    /// exp of a uniform on [ln low, ln high): 0 < low < high.
    LogUniform { low: f64, high: f64 },
    /// Normal(mean, std²), truncated to [low, high] when they are given.
    Normal {
        mean: f64,
        std: f64,
        /// Lower truncation bound. Default: `null`, none.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        low: Option<f64>,
        /// Upper truncation bound. Default: `null`, none.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        high: Option<f64>,
    },
}

/// How the cells are built from the axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Design {
    /// Cartesian product of the axes' value lists, the first axis varying slowest.
    #[default]
    Grid,
    /// `samples` independent draws of every axis.
    Random {
        /// Number of cells, 1 to 100 000.
        #[schema(minimum = 1, maximum = 100_000)]
        samples: u64,
        /// Seed of the ChaCha20 stream of the draws.
        #[schema(minimum = 0, maximum = 9_007_199_254_740_991_u64)]
        seed: u64,
    },
    /// Latin hypercube: each axis split into `samples` strata of equal probability, each stratum hit once, the
    /// strata of the axes paired by seeded random permutations.
    LatinHypercube {
        /// Number of cells, 1 to 100 000.
        #[schema(minimum = 1, maximum = 100_000)]
        samples: u64,
        /// Seed of the ChaCha20 stream of the draws.
        #[schema(minimum = 0, maximum = 9_007_199_254_740_991_u64)]
        seed: u64,
    },
}

/// One of the compared variants: a name and the fields it sets (JSON pointer → value), applied before the axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// 1 to 64 characters of `A-Z a-z 0-9 _ - .`, unique in the study.
    #[schema(min_length = 1, max_length = 64, pattern = "^[A-Za-z0-9_.-]{1,64}$")]
    pub name: String,
    /// JSON pointer → value, e.g. `{"/controller": {"type": "ftsmc"}}`. A pointer must exist in the normalised
    /// base spec; an object value replaces the field and its omitted members take their defaults.
    #[serde(default)]
    #[schema(value_type = Object)]
    pub set: Map<String, Value>,
}

impl Default for Variant {
    fn default() -> Self {
        Self { name: "base".into(), set: Map::new() }
    }
}

/// Replicates: each cell and variant is run `count` times with the seed at `pointer` = `base_seed + replicate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Replicates {
    /// Runs per cell and variant, 1 to 100 000. Default 1.
    #[schema(minimum = 1, maximum = 100_000)]
    pub count: u64,
    /// JSON pointer of the seed in the child spec. Default `/noise/seed` (the base needs `noise` then).
    pub pointer: String,
    /// Seed of replicate 0. Default 1.
    #[schema(minimum = 0, maximum = 9_007_199_254_740_991_u64)]
    pub base_seed: u64,
}

impl Default for Replicates {
    fn default() -> Self {
        Self { count: 1, pointer: "/noise/seed".into(), base_seed: 1 }
    }
}

/// Which children keep their full trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default, strum::Display)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum KeepTrajectories {
    /// None: metrics and the bucket summary only.
    #[default]
    None,
    /// Per cell and variant: the best, median and worst run by `representative_metric`, and replicate 0. They
    /// are re-run with their trajectory once every child has finished (deterministic: the same bits).
    Representatives,
    /// Every child.
    All,
}

/// The per-joint metrics of a run, by name. Lower is better for every one.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    ToSchema,
    Default,
    strum::Display,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantArray,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum MetricName {
    #[default]
    Iae,
    Ise,
    Itae,
    RmsError,
    RmsErrorAfterTransient,
    MaxAbsErrorAfterTransient,
    SettlingTime,
    ControlEffort,
    ControlTvRate,
    ControlHfRms,
    MaxAbsTorque,
}

impl MetricName {
    /// The metric's per-joint values in `m` (null where the run has none).
    pub fn values(self, m: &crate::result::Metrics) -> Vec<Option<f64>> {
        let some = |v: &Vec<f64>| v.iter().map(|x| Some(*x)).collect();
        match self {
            Self::Iae => some(&m.iae),
            Self::Ise => some(&m.ise),
            Self::Itae => some(&m.itae),
            Self::RmsError => some(&m.rms_error),
            Self::RmsErrorAfterTransient => m.rms_error_after_transient.clone(),
            Self::MaxAbsErrorAfterTransient => m.max_abs_error_after_transient.clone(),
            Self::SettlingTime => m.settling_time.clone(),
            Self::ControlEffort => some(&m.control_effort),
            Self::ControlTvRate => some(&m.control_tv_rate),
            Self::ControlHfRms => m.control_hf_rms.clone(),
            Self::MaxAbsTorque => some(&m.max_abs_torque),
        }
    }
}

/// Why a text is not a study spec.
#[derive(Debug, Clone, PartialEq)]
pub enum ParseError {
    /// Not JSON (line, column, reason).
    NotJson(crate::spec::JsonError),
    /// JSON, but not a study spec: the field and why.
    Invalid(Vec<crate::spec::FieldError>),
}

/// The JSON type of `v`, as a message names it.
fn json_type(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Parses a study spec (shape only; [`Plan::new`] and [`Plan::check_children`] check the rest). Shared by
/// `POST /studies` and `foftsim study`.
pub fn parse(text: &[u8]) -> Result<StudySpec, ParseError> {
    let value: Value = serde_json::from_slice(text).map_err(|e| ParseError::NotJson(e.into()))?;
    // serde's derived structs also read arrays (fields by position): `[]` would be a study of every default.
    if !value.is_object() {
        return Err(ParseError::Invalid(vec![crate::spec::FieldError {
            pointer: String::new(),
            message: format!("a study spec must be a JSON object, got {}", json_type(&value)),
        }]));
    }
    serde_path_to_error::deserialize(value).map_err(|err| {
        let pointer: String = err
            .path()
            .iter()
            .filter_map(|seg| match seg {
                serde_path_to_error::Segment::Seq { index } => Some(format!("/{index}")),
                serde_path_to_error::Segment::Map { key } => Some(format!("/{}", plan::escape(key))),
                _ => None,
            })
            .collect();
        ParseError::Invalid(vec![crate::spec::FieldError { pointer, message: err.into_inner().to_string() }])
    })
}

#[cfg(test)]
mod parse_tests {
    use super::{ParseError, parse};

    /// serde's derived structs read arrays too: a study spec that is not an object is a 422 at the root, never a
    /// study of every default (schemathesis found `POST /studies` with `[]` accepted).
    #[test]
    fn a_study_spec_that_is_not_an_object_is_refused_at_the_root() {
        for (text, kind) in [("[]", "an array"), ("[{}]", "an array"), ("3", "a number"), ("null", "null")] {
            match parse(text.as_bytes()) {
                Err(ParseError::Invalid(errors)) => {
                    assert_eq!(errors.len(), 1, "{text}");
                    assert_eq!(errors[0].pointer, "", "{text}");
                    assert!(errors[0].message.contains(kind), "{text}: {}", errors[0].message);
                }
                other => panic!("{text}: {other:?}"),
            }
        }
        assert!(parse(b"{}").is_ok());
    }
}
