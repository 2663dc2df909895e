//! Validation of a study and its expansion into child specs.
//!
//! A child is identified by its index k in `0..total`, ordered variant fastest, then cell, then replicate
//! (k = (replicate · cells + cell) · variants + variant), so the first children to run cover every variant and cell
//! once before the second replicate starts, and a partial study is already paired. A child's spec is built from
//! its index alone: the normalised base with the variant's fields set (and normalised again, so that a variant
//! that sets `/controller` to `{"type": "ftsmc"}` gets FTSMC's defaults), then the cell's axis values, then the
//! replicate seed, then the same parse and validation as `POST /experiments`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde_json::Value;

use super::{Axis, DEFAULT_MAX_RUNS, Design, Distribution, MAX_AXES, MAX_REPLICATES, MAX_SAMPLES, MAX_VALUES};
use super::{MAX_VARIANTS, StudySpec};
use crate::spec::{self, ExperimentSpec, FieldError, Limits, MAX_REPORTED, SpecError};

/// Largest seed: below 2⁵³ (the spec's seed range).
const MAX_SEED: u64 = (1 << 53) - 1;

/// Where a child sits in its study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChildKey {
    pub cell: u64,
    pub variant: u32,
    pub replicate: u64,
}

/// One child: where it sits, its seed, its axis values and its checked, normalised spec.
#[derive(Debug, Clone)]
pub struct Child {
    pub index: u64,
    pub key: ChildKey,
    /// The replicate seed written at `replicates.pointer`, when one is.
    pub seed: Option<u64>,
    /// (axis pointer, value) in axis order.
    pub axes: Vec<(String, Value)>,
    pub spec: ExperimentSpec,
}

/// A checked study, ready to give its children.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The study spec with `base` normalised.
    pub spec: StudySpec,
    /// Per variant: the normalised base with the variant's fields set, normalised again.
    variant_bases: Vec<Value>,
    /// Per cell: one value per axis.
    pub cells: Vec<Vec<Value>>,
    pub total: u64,
    /// Whether replicate seeds are written (the seed pointer exists in every variant's spec).
    seeds: bool,
    /// Whether replicates differ only by `/noise/seed`, so that one replicate's validation stands for all.
    seed_fast_path: bool,
    limits: Limits,
    /// What a child's `model` is resolved among (the service: its registry, then the built-ins).
    models: Models,
}

/// The model source a plan checks its children with.
#[derive(Clone)]
struct Models(std::sync::Arc<dyn crate::models::ModelSource>);

impl std::fmt::Debug for Models {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Models")
    }
}

/// Collects study-level problems.
#[derive(Default)]
struct Errors(Vec<FieldError>);

impl Errors {
    fn fail(&mut self, pointer: impl Into<String>, message: impl Into<String>) {
        if self.0.len() < MAX_REPORTED {
            self.0.push(FieldError { pointer: pointer.into(), message: message.into() });
        }
    }
    fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// RFC 6901 escaping of one reference token.
pub fn escape(token: &str) -> String {
    token.replace('~', "~0").replace('/', "~1")
}

/// A normalised spec as a JSON value (every default filled in), or the parse problems.
fn normalise(value: &Value) -> Result<(ExperimentSpec, Value), Vec<FieldError>> {
    let bytes =
        serde_json::to_vec(value).map_err(|e| vec![FieldError { pointer: String::new(), message: e.to_string() }])?;
    let spec = spec::parse(&bytes).map_err(spec_errors)?;
    let value =
        serde_json::to_value(&spec).map_err(|e| vec![FieldError { pointer: String::new(), message: e.to_string() }])?;
    Ok((spec, value))
}

fn spec_errors(e: SpecError) -> Vec<FieldError> {
    match e {
        SpecError::NotJson(j) => vec![FieldError { pointer: String::new(), message: j.to_string() }],
        SpecError::Invalid(errors) => errors,
    }
}

fn show(pointer: &str) -> &str {
    if pointer.is_empty() { "/" } else { pointer }
}

fn number(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

impl Plan {
    /// Checks the study's own fields (each problem at its pointer in the study document) and computes its cells.
    /// The children are checked by [`Plan::check_children`].
    /// A child's `model` is resolved among the built-in models ([`Plan::with_models`] for others).
    pub fn new(spec: StudySpec, limits: &Limits, max_runs: u64) -> Result<Self, Vec<FieldError>> {
        Self::with_models(spec, limits, max_runs, std::sync::Arc::new(crate::models::Builtins))
    }

    /// [`Plan::new`] with the models of `models` (e.g. the registry, then the built-ins).
    pub fn with_models(
        mut spec: StudySpec,
        limits: &Limits,
        max_runs: u64,
        models: std::sync::Arc<dyn crate::models::ModelSource>,
    ) -> Result<Self, Vec<FieldError>> {
        let models = Models(models);
        let mut e = Errors::default();
        if let Some(name) = &spec.name
            && name.chars().count() > 200
        {
            e.fail("/name", format!("must be at most 200 characters, got {}", name.chars().count()));
        }
        // The base: its shape through the experiment parser and its ranges and rules through the experiment
        // checks, reported under /base. A base must be a valid experiment by itself (it is stored and shown as
        // one), even where every variant or axis later replaces a field.
        let base = match normalise(&spec.base) {
            Ok((base_spec, v)) => match base_spec.validate_with(limits, models.0.as_ref()) {
                Ok(()) => Some(v),
                Err(errors) => {
                    for err in errors {
                        e.fail(format!("/base{}", err.pointer), err.message);
                    }
                    None
                }
            },
            Err(errors) => {
                for err in errors {
                    e.fail(format!("/base{}", err.pointer), err.message);
                }
                None
            }
        };
        if spec.variants.is_empty() {
            e.fail("/variants", "must name at least one variant");
        }
        if spec.variants.len() > MAX_VARIANTS {
            e.fail("/variants", format!("must have at most {MAX_VARIANTS} variants, got {}", spec.variants.len()));
        }
        if spec.axes.len() > MAX_AXES {
            e.fail("/axes", format!("must have at most {MAX_AXES} axes, got {}", spec.axes.len()));
        }
        let mut seen = std::collections::HashSet::new();
        for (i, v) in spec.variants.iter().enumerate() {
            let ok = !v.name.is_empty()
                && v.name.len() <= 64
                && v.name.bytes().all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b));
            if !ok {
                e.fail(format!("/variants/{i}/name"), "must be 1 to 64 characters of A-Z a-z 0-9 _ - .");
            } else if !seen.insert(v.name.clone()) {
                e.fail(format!("/variants/{i}/name"), format!("`{}` names two variants; names must be unique", v.name));
            }
        }
        // Variant bases: set each pointer in the normalised base, then normalise again.
        let mut variant_bases = Vec::new();
        if let Some(base) = &base {
            for (i, v) in spec.variants.iter().enumerate() {
                let mut value = base.clone();
                let mut ok = true;
                for (ptr, val) in &v.set {
                    let at = format!("/variants/{i}/set/{}", escape(ptr));
                    if ptr.is_empty() || !ptr.starts_with('/') {
                        e.fail(at, "must be a JSON pointer into the spec, e.g. /controller/k1");
                        ok = false;
                    } else if let Some(slot) = value.pointer_mut(ptr) {
                        *slot = val.clone();
                    } else {
                        e.fail(
                            at,
                            format!("`{ptr}` does not exist in the normalised base spec{}", null_parent(base, ptr)),
                        );
                        ok = false;
                    }
                }
                if !ok {
                    continue;
                }
                match normalise(&value) {
                    Ok((_, v)) => variant_bases.push(v),
                    Err(errors) => {
                        for err in errors {
                            e.fail(
                                format!("/variants/{i}/set"),
                                format!("variant {}: {} {}", v.name, show(&err.pointer), err.message),
                            );
                        }
                    }
                }
            }
        }
        // Axes: pointers exist in every variant's spec; values or distribution as the design needs.
        let sampled = !matches!(spec.design, Design::Grid);
        for (i, axis) in spec.axes.iter().enumerate() {
            check_axis(i, axis, sampled, &spec, &variant_bases, &mut e);
        }
        let samples = match spec.design {
            Design::Grid => None,
            Design::Random { samples, seed } | Design::LatinHypercube { samples, seed } => {
                if !(1..=MAX_SAMPLES).contains(&samples) {
                    e.fail("/design/samples", format!("must be in [1, {MAX_SAMPLES}], got {samples}"));
                }
                if seed > MAX_SEED {
                    e.fail("/design/seed", format!("must be in [0, {MAX_SEED}], got {seed}"));
                }
                Some(samples)
            }
        };
        // Replicates.
        let r = &spec.replicates;
        if !(1..=MAX_REPLICATES).contains(&r.count) {
            e.fail("/replicates/count", format!("must be in [1, {MAX_REPLICATES}], got {}", r.count));
        }
        if r.base_seed.checked_add(r.count.saturating_sub(1)).is_none_or(|last| last > MAX_SEED) {
            e.fail(
                "/replicates/base_seed",
                format!("base_seed + count − 1 must be at most {MAX_SEED}, got base_seed {}", r.base_seed),
            );
        }
        let seed_exists =
            !variant_bases.is_empty() && variant_bases.iter().all(|v| v.pointer(&r.pointer).is_some_and(Value::is_u64));
        if r.count > 1 && !seed_exists && variant_bases.len() == spec.variants.len() {
            let why = if r.pointer == "/noise/seed" {
                "`/noise/seed` does not exist in the normalised base spec: set `base.noise` (e.g. `{}`: the paper's Scenario 2 noise) to vary the noise seed".to_owned()
            } else {
                format!("`{}` must name an integer field of every variant's spec", r.pointer)
            };
            e.fail("/replicates/pointer", why);
        }
        if spec.axes.iter().any(|a| a.pointer == r.pointer) && r.count > 1 {
            e.fail("/replicates/pointer", format!("`{}` is also an axis; vary it in one place", r.pointer));
        }
        if !e.is_empty() {
            return Err(e.0);
        }
        let cells = match samples {
            None => grid(&spec.axes),
            Some(n) => {
                let seed = match spec.design {
                    Design::Random { seed, .. } | Design::LatinHypercube { seed, .. } => seed,
                    Design::Grid => 0,
                };
                let dists: Vec<&Distribution> = spec.axes.iter().filter_map(|a| a.distribution.as_ref()).collect();
                if matches!(spec.design, Design::LatinHypercube { .. }) {
                    latin_hypercube(&dists, n as usize, seed)
                } else {
                    random(&dists, n as usize, seed)
                }
            }
        };
        let cells_n = cells.len() as u64;
        let total = (cells_n as u128) * (spec.variants.len() as u128) * (r.count as u128);
        let cap = max_runs;
        if total > cap as u128 {
            return Err(vec![FieldError {
                pointer: String::new(),
                message: format!(
                    "the study has {total} runs ({cells_n} cells × {} variants × {} replicates), more than the limit of {cap} runs per study",
                    spec.variants.len(),
                    r.count
                ),
            }]);
        }
        let seed_fast_path = seed_exists && r.pointer == "/noise/seed";
        spec.base = base.unwrap_or_default();
        Ok(Self {
            spec,
            variant_bases,
            cells,
            total: total as u64,
            seeds: seed_exists,
            seed_fast_path,
            limits: *limits,
            models,
        })
    }

    /// Checks with the service's default run cap.
    pub fn with_default_cap(spec: StudySpec, limits: &Limits) -> Result<Self, Vec<FieldError>> {
        Self::new(spec, limits, DEFAULT_MAX_RUNS)
    }

    pub fn variants(&self) -> usize {
        self.spec.variants.len()
    }

    pub fn variant_names(&self) -> Vec<String> {
        self.spec.variants.iter().map(|v| v.name.clone()).collect()
    }

    /// Where child `index` sits.
    pub fn key(&self, index: u64) -> ChildKey {
        let v = self.variants() as u64;
        let c = self.cells.len() as u64;
        ChildKey { variant: (index % v) as u32, cell: (index / v) % c, replicate: index / (v * c) }
    }

    /// The index of a child.
    pub fn index(&self, key: ChildKey) -> u64 {
        (key.replicate * self.cells.len() as u64 + key.cell) * self.variants() as u64 + u64::from(key.variant)
    }

    /// The seed of a replicate, when the study writes one.
    pub fn seed_of(&self, replicate: u64) -> Option<u64> {
        self.seeds.then(|| self.spec.replicates.base_seed + replicate)
    }

    fn label(&self, key: ChildKey) -> String {
        let v = &self.spec.variants[key.variant as usize].name;
        if self.spec.replicates.count > 1 && !self.seed_fast_path {
            format!("cell {}, variant {v}, replicate {}", key.cell, key.replicate)
        } else {
            format!("cell {}, variant {v}", key.cell)
        }
    }

    fn name_of(&self, key: ChildKey) -> String {
        let study: String = self.spec.name.as_deref().unwrap_or("study").chars().take(120).collect();
        let v = &self.spec.variants[key.variant as usize].name;
        format!("{study} c{} {v} r{}", key.cell, key.replicate)
    }

    /// Builds and checks child `index` (`index < total`). A problem names the child and its field.
    pub fn child(&self, index: u64) -> Result<Child, Vec<FieldError>> {
        let key = self.key(index);
        let seed = self.seed_of(key.replicate);
        let axes: Vec<(String, Value)> = self
            .spec
            .axes
            .iter()
            .zip(&self.cells[key.cell as usize])
            .map(|(a, v)| (a.pointer.clone(), v.clone()))
            .collect();
        let mut value = self.variant_bases[key.variant as usize].clone();
        for (ptr, v) in &axes {
            if let Some(slot) = value.pointer_mut(ptr) {
                *slot = v.clone();
            }
        }
        if let Some(seed) = seed
            && let Some(slot) = value.pointer_mut(&self.spec.replicates.pointer)
        {
            *slot = Value::from(seed);
        }
        let label = self.label(key);
        let prefix = |errors: Vec<FieldError>| -> Vec<FieldError> {
            errors
                .into_iter()
                .map(|err| FieldError {
                    message: format!("{label}: {} {}", show(&err.pointer), err.message),
                    pointer: err.pointer,
                })
                .collect()
        };
        let (mut spec, _) = normalise(&value).map_err(prefix)?;
        spec.name = Some(self.name_of(key));
        spec.validate_with(&self.limits, self.models.0.as_ref()).map_err(prefix)?;
        Ok(Child { index, key, seed, axes, spec })
    }

    /// Child `index`, which [`Plan::check_children`] has checked: with the seed fast path, a replicate is the
    /// checked replicate 0 of its cell and variant with another seed.
    pub fn checked_child(
        &self,
        index: u64,
        first_replicates: &mut std::collections::HashMap<(u64, u32), Child>,
    ) -> Result<Child, Vec<FieldError>> {
        let key = self.key(index);
        if !self.seed_fast_path {
            return self.child(index);
        }
        let proto = match first_replicates.get(&(key.cell, key.variant)) {
            Some(c) => c.clone(),
            None => {
                let c = self.child(self.index(ChildKey { replicate: 0, ..key }))?;
                first_replicates.insert((key.cell, key.variant), c.clone());
                c
            }
        };
        let seed = self.seed_of(key.replicate);
        let mut spec = proto.spec;
        if let (Some(noise), Some(seed)) = (spec.noise.as_mut(), seed) {
            noise.seed = seed;
        }
        spec.name = Some(self.name_of(key));
        Ok(Child { index, key, seed, axes: proto.axes, spec })
    }

    /// Checks every child (replicate 0 of each cell and variant stands for the others when replicates differ
    /// only by the noise seed, which [`Plan::new`] has checked). Identical problems are listed once, for the
    /// first child that has them; at most [`MAX_REPORTED`].
    pub fn check_children(&self) -> Result<(), Vec<FieldError>> {
        let mut out: Vec<FieldError> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        let reps = if self.seed_fast_path { 1 } else { self.spec.replicates.count };
        'outer: for r in 0..reps {
            for c in 0..self.cells.len() as u64 {
                for v in 0..self.variants() as u32 {
                    let index = self.index(ChildKey { cell: c, variant: v, replicate: r });
                    if let Err(errors) = self.child(index) {
                        for err in errors {
                            // The message without its child label, so that one problem of 1000 children is one line.
                            let bare = err.message.split_once(": ").map_or(err.message.clone(), |(_, m)| m.to_owned());
                            if seen.insert((err.pointer.clone(), bare)) {
                                out.push(err);
                                if out.len() >= MAX_REPORTED {
                                    break 'outer;
                                }
                            }
                        }
                    }
                }
            }
        }
        if out.is_empty() { Ok(()) } else { Err(out) }
    }
}

fn check_axis(i: usize, axis: &Axis, random: bool, spec: &StudySpec, variant_bases: &[Value], e: &mut Errors) {
    let at = |f: &str| format!("/axes/{i}/{f}");
    if axis.pointer.is_empty() || !axis.pointer.starts_with('/') {
        e.fail(at("pointer"), "must be a JSON pointer into the spec, e.g. /controller/beta");
    } else if variant_bases.len() == spec.variants.len() {
        for (v, base) in spec.variants.iter().zip(variant_bases) {
            if base.pointer(&axis.pointer).is_none() {
                let whose = if spec.variants.len() == 1 && v.set.is_empty() {
                    "the normalised base spec".to_owned()
                } else {
                    format!("the normalised spec of variant {}", v.name)
                };
                e.fail(
                    at("pointer"),
                    format!("`{}` does not exist in {whose}{}", axis.pointer, null_parent(base, &axis.pointer)),
                );
                break;
            }
        }
        if spec.axes[..i].iter().any(|a| a.pointer == axis.pointer) {
            e.fail(at("pointer"), format!("`{}` is already an axis", axis.pointer));
        }
    }
    match (random, &axis.values, &axis.distribution) {
        (false, None, _) => e.fail(at("values"), "a grid design needs a list of values for every axis"),
        (false, Some(_), Some(_)) => e.fail(at("distribution"), "a grid design takes values, not a distribution"),
        (false, Some(vs), None) => {
            if vs.is_empty() || vs.len() > MAX_VALUES {
                e.fail(at("values"), format!("must have 1 to {MAX_VALUES} values, got {}", vs.len()));
            }
        }
        (true, _, None) => {
            e.fail(at("distribution"), "a random or latin_hypercube design needs a distribution for every axis")
        }
        (true, Some(_), Some(_)) => {
            e.fail(at("values"), "a random or latin_hypercube design takes a distribution, not values")
        }
        (true, None, Some(d)) => check_distribution(d, &at("distribution"), e),
    }
}

fn check_distribution(d: &Distribution, at: &str, e: &mut Errors) {
    let finite = |name: &str, x: f64, e: &mut Errors| {
        if !x.is_finite() {
            e.fail(format!("{at}/{name}"), format!("must be a finite number, got {x}"));
        }
    };
    match *d {
        Distribution::Uniform { low, high } => {
            finite("low", low, e);
            finite("high", high, e);
            if low.partial_cmp(&high) != Some(std::cmp::Ordering::Less) {
                e.fail(format!("{at}/high"), format!("must be greater than low = {low}, got {high}"));
            }
        }
        Distribution::LogUniform { low, high } => {
            if !(low > 0.0 && low.is_finite()) {
                e.fail(format!("{at}/low"), format!("must be in (0, inf), got {low}"));
            }
            if !(high > low && high.is_finite()) {
                e.fail(format!("{at}/high"), format!("must be greater than low = {low} and finite, got {high}"));
            }
        }
        Distribution::Normal { mean, std, low, high } => {
            finite("mean", mean, e);
            if !(std > 0.0 && std.is_finite()) {
                e.fail(format!("{at}/std"), format!("must be in (0, inf), got {std}"));
            }
            if let Some(l) = low {
                finite("low", l, e);
            }
            if let Some(h) = high {
                finite("high", h, e);
            }
            if let (Some(l), Some(h)) = (low, high)
                && l.partial_cmp(&h) != Some(std::cmp::Ordering::Less)
            {
                e.fail(format!("{at}/high"), format!("must be greater than low = {l}, got {h}"));
            } else if std > 0.0 && std.is_finite() && mean.is_finite() {
                let (a, b) = normal_bounds(mean, std, low, high);
                if (b - a).partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
                    e.fail(
                        at.to_owned(),
                        "the truncation [low, high] keeps almost none of the normal's mass (< 1e-12)",
                    );
                }
            }
        }
    }
}

/// Why a pointer is missing, when a parent of it is `null` (an optional part the base leaves out, e.g.
/// `/plant/actual_scale`): a hint to set it in `base`.
fn null_parent(value: &Value, ptr: &str) -> String {
    let mut at = ptr;
    while let Some((parent, _)) = at.rsplit_once('/') {
        if parent.is_empty() {
            break;
        }
        if value.pointer(parent).is_some_and(Value::is_null) {
            return format!(" (`{parent}` is null there: set it in `base`, e.g. to {{}} for its defaults)");
        }
        at = parent;
    }
    String::new()
}

/// Φ((low − mean)/std), Φ((high − mean)/std).
fn normal_bounds(mean: f64, std: f64, low: Option<f64>, high: Option<f64>) -> (f64, f64) {
    (low.map_or(0.0, |l| norm_cdf((l - mean) / std)), high.map_or(1.0, |h| norm_cdf((h - mean) / std)))
}

/// The standard normal CDF.
pub fn norm_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// The standard normal quantile: Acklam's rational approximation (relative error 1.15e-9) refined by one Halley
/// step on `erfc`, which brings it to about machine precision.
pub fn norm_quantile(p: f64) -> f64 {
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let lo = 0.02425;
    let x = if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let err = norm_cdf(x) - p;
    let u = err * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

/// The value of `d` at probability `u` in [0, 1) (inverse CDF; the truncated normal's is that of the normal on
/// [Φ(a), Φ(b)]), kept inside the bounds.
pub fn quantile(d: &Distribution, u: f64) -> f64 {
    match *d {
        Distribution::Uniform { low, high } => (low + u * (high - low)).clamp(low, high),
        Distribution::LogUniform { low, high } => (low.ln() + u * (high.ln() - low.ln())).exp().clamp(low, high),
        Distribution::Normal { mean, std, low, high } => {
            let (a, b) = normal_bounds(mean, std, low, high);
            // Keep p strictly inside (0, 1): u = 0 of an untruncated normal would be −inf.
            let p = (a + u * (b - a)).clamp(f64::MIN_POSITIVE, 1.0 - f64::EPSILON / 2.0);
            let x = mean + std * norm_quantile(p);
            x.clamp(low.unwrap_or(f64::MIN), high.unwrap_or(f64::MAX))
        }
    }
}

/// The cumulative probability of `x` under `d` (the inverse of [`quantile`]), for tests of stratification.
pub fn cdf(d: &Distribution, x: f64) -> f64 {
    match *d {
        Distribution::Uniform { low, high } => (x - low) / (high - low),
        Distribution::LogUniform { low, high } => (x.ln() - low.ln()) / (high.ln() - low.ln()),
        Distribution::Normal { mean, std, low, high } => {
            let (a, b) = normal_bounds(mean, std, low, high);
            (norm_cdf((x - mean) / std) - a) / (b - a)
        }
    }
}

/// The Cartesian product of the axes' values, the first axis varying slowest; one empty cell without axes.
fn grid(axes: &[Axis]) -> Vec<Vec<Value>> {
    let mut cells: Vec<Vec<Value>> = vec![Vec::new()];
    for axis in axes {
        let values = axis.values.as_deref().unwrap_or_default();
        cells = cells
            .into_iter()
            .flat_map(|cell| {
                values.iter().map(move |v| {
                    let mut c = cell.clone();
                    c.push(v.clone());
                    c
                })
            })
            .collect();
    }
    cells
}

/// `n` independent draws: cell by cell, axis by axis, one uniform each from ChaCha20 seeded with `seed`.
fn random(dists: &[&Distribution], n: usize, seed: u64) -> Vec<Vec<Value>> {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    (0..n).map(|_| dists.iter().map(|d| number(quantile(d, rng.random::<f64>()))).collect()).collect()
}

/// Latin hypercube of `n` cells: for each axis a seeded random permutation of the strata 0..n (Fisher–Yates), and
/// within a stratum a uniform offset; cell i of axis a lies in stratum perm_a[i].
fn latin_hypercube(dists: &[&Distribution], n: usize, seed: u64) -> Vec<Vec<Value>> {
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let mut cells = vec![Vec::with_capacity(dists.len()); n];
    for d in dists {
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            perm.swap(i, j);
        }
        for (cell, stratum) in cells.iter_mut().zip(&perm) {
            let u = (*stratum as f64 + rng.random::<f64>()) / n as f64;
            cell.push(number(quantile(d, u.min(1.0 - f64::EPSILON / 2.0))));
        }
    }
    cells
}
