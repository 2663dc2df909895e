//! Every allowed range of a spec field, written once, as data.
//!
//! [`FIELDS`] says which field of which schema component each range belongs to. From it,
//! [`super::schema::finish`] writes `minimum`/`maximum`/`exclusiveMinimum`/`exclusiveMaximum`, the array lengths
//! and a sentence of description into the OpenAPI document; the check of a spec ([`super::check`]) reads those
//! keywords back from the same document, so the service rejects exactly what the document rejects; and the
//! dashboard's form reads them from `GET /openapi.json`. Rules that relate two fields (ω₂·β < 1, γ₁ > γ₂, a whole
//! number of steps) are not ranges: they live with their types and are stated in the descriptions.

use std::fmt;

use super::DOF;

/// An interval of allowed values; `lo_open`/`hi_open` say whether an end is excluded. An infinite end is open.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub lo: f64,
    pub lo_open: bool,
    pub hi: f64,
    pub hi_open: bool,
}

impl Range {
    /// [lo, hi].
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: false, hi, hi_open: false }
    }
    /// (lo, hi).
    pub const fn open(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: true, hi, hi_open: true }
    }
    /// (lo, hi].
    pub const fn left_open(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: true, hi, hi_open: false }
    }
    /// [lo, hi).
    pub const fn right_open(lo: f64, hi: f64) -> Self {
        Self { lo, lo_open: false, hi, hi_open: true }
    }
    /// Everything: what a schema without bounds allows.
    pub const ANY: Self = Self::open(f64::NEG_INFINITY, f64::INFINITY);

    /// Whether `v` lies in the interval (NaN never does).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.lo_open { v > self.lo } else { v >= self.lo };
        let below = if self.hi_open { v < self.hi } else { v <= self.hi };
        above && below
    }
}

/// Interval notation, as the error messages and descriptions print it: `(0, 1)`, `[1e-5, 0.01]`, `(0, inf)`.
impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.lo == f64::NEG_INFINITY {
            f.write_str("(-inf")?;
        } else {
            write!(f, "{}{}", if self.lo_open { "(" } else { "[" }, self.lo)?;
        }
        if self.hi == f64::INFINITY {
            f.write_str(", inf)")
        } else {
            write!(f, ", {}{}", self.hi, if self.hi_open { ")" } else { "]" })
        }
    }
}

/// What a field allows, beyond its JSON type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rule {
    /// A number (or an integer, if its type says so) in the range.
    Number(Range),
    /// An array of exactly `len` numbers, each in the range.
    Each { range: Range, len: usize },
    /// An array of exactly `len` arrays of at most `max_each` items each.
    Lists { len: usize, max_each: usize },
    /// A string of at most this many characters (Unicode scalar values, as JSON Schema counts them).
    MaxChars(usize),
    /// An array of exactly `len` numbers, each in the range (not one per joint: e.g. a gravity vector).
    Exactly { range: Range, len: usize },
    /// An array of one number per joint of the spec's `model` (1 to [`MAX_JOINTS`] entries in the schema; the
    /// model's count is a rule between fields), each in the range.
    Joints(Range),
    /// One number for every joint, or an array of one per joint, each in the range (published as a `oneOf` of a
    /// number and an array).
    PerJoint(Range),
    /// `"urdf"` (the URDF's effort limits), one number for every joint, or one per joint, each in the range.
    UrdfOrPerJoint(Range),
    /// An array of one list per joint of the spec's `model`, each of at most `max_each` items.
    JointLists { max_each: usize },
}

/// The most joints an n-joint run may have (the schema's array bound; the model's count is checked against the
/// spec).
pub const MAX_JOINTS: usize = crate::sim::ndof::MAX_JOINTS;

/// One row of the table: the field `field` of the schema component `schema` (as named in the OpenAPI document).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    pub schema: &'static str,
    pub field: &'static str,
    pub rule: Rule,
}

const fn num(schema: &'static str, field: &'static str, range: Range) -> Field {
    Field { schema, field, rule: Rule::Number(range) }
}

const fn each(schema: &'static str, field: &'static str, range: Range) -> Field {
    Field { schema, field, rule: Rule::Each { range, len: DOF } }
}

const fn joints(schema: &'static str, field: &'static str, range: Range) -> Field {
    Field { schema, field, rule: Rule::Joints(range) }
}

const fn per_joint(schema: &'static str, field: &'static str, range: Range) -> Field {
    Field { schema, field, rule: Rule::PerJoint(range) }
}

/// Gains: positive, and bounded so that a typo (1e60) is caught rather than run.
pub const GAIN: Range = Range::left_open(0.0, 1e6);
/// Exponents and orders below one: ψ₁, ψ₁₁, ω₁ and the fractional order β.
pub const FRACTION: Range = Range::open(0.0, 1.0);
/// Exponents above one: ψ₂, ψ₂₂, ω₂.
pub const ABOVE_ONE: Range = Range::left_open(1.0, 10.0);
/// Disturbance bounds and margins in rad/s².
pub const BOUND: Range = Range::closed(0.0, 1e6);
/// γ₁ of the FTSMC; it must also exceed γ₂ (a cross-field rule), which is above 1.
pub const GAMMA1: Range = Range::left_open(1.0, 10.0);
/// γ₂ of the FTSMC.
pub const GAMMA2: Range = Range::open(1.0, 2.0);
/// Masses, lengths and inertias of the plant.
pub const PHYSICAL: Range = Range::left_open(0.0, 1e6);
/// Gravitational acceleration in m/s².
pub const GRAVITY: Range = Range::closed(0.0, 1e3);
/// Factors applied to nominal plant parameters.
pub const FACTOR: Range = Range::left_open(0.0, 1e3);
/// Actuator torque limits in N·m.
pub const TORQUE_LIMIT: Range = Range::open(0.0, f64::INFINITY);
/// Noise seeds: below 2⁵³ so that a seed survives a trip through a JSON double.
pub const SEED: Range = Range::right_open(0.0, 9_007_199_254_740_992.0);

/// The table. [`super::schema::finish`] fails a test if a row names a field that does not exist.
pub const FIELDS: &[Field] = &[
    Field { schema: "ExperimentSpec", field: "name", rule: Rule::MaxChars(200) },
    num("FoftntsmSpec", "k1", GAIN),
    num("FoftntsmSpec", "k2", GAIN),
    num("FoftntsmSpec", "kbar1", GAIN),
    num("FoftntsmSpec", "kbar2", GAIN),
    num("FoftntsmSpec", "psi1", FRACTION),
    num("FoftntsmSpec", "psi2", ABOVE_ONE),
    num("FoftntsmSpec", "psi11", FRACTION),
    num("FoftntsmSpec", "psi22", ABOVE_ONE),
    num("FoftntsmSpec", "beta", FRACTION),
    num("FoftntsmSpec", "big_k1", GAIN),
    num("FoftntsmSpec", "big_k2", GAIN),
    num("FoftntsmSpec", "omega1", FRACTION),
    num("FoftntsmSpec", "omega2", ABOVE_ONE),
    num("FoftntsmSpec", "zeta", BOUND),
    num("FtsmcSpec", "a", GAIN),
    num("FtsmcSpec", "b", GAIN),
    num("FtsmcSpec", "gamma1", GAMMA1),
    num("FtsmcSpec", "gamma2", GAMMA2),
    num("FtsmcSpec", "eta", BOUND),
    num("FtsmcSpec", "zeta", BOUND),
    num("PlantParams", "m1", PHYSICAL),
    num("PlantParams", "m2", PHYSICAL),
    num("PlantParams", "r1", PHYSICAL),
    num("PlantParams", "r2", PHYSICAL),
    num("PlantParams", "l1", PHYSICAL),
    num("PlantParams", "l2", PHYSICAL),
    num("PlantParams", "j1", PHYSICAL),
    num("PlantParams", "j2", PHYSICAL),
    num("PlantParams", "g", GRAVITY),
    // The simulated plant's values obey the nominal ranges.
    num("PlantOverrides", "m1", PHYSICAL),
    num("PlantOverrides", "m2", PHYSICAL),
    num("PlantOverrides", "r1", PHYSICAL),
    num("PlantOverrides", "r2", PHYSICAL),
    num("PlantOverrides", "l1", PHYSICAL),
    num("PlantOverrides", "l2", PHYSICAL),
    num("PlantOverrides", "j1", PHYSICAL),
    num("PlantOverrides", "j2", PHYSICAL),
    num("PlantOverrides", "g", GRAVITY),
    num("PlantFactors", "m1", FACTOR),
    num("PlantFactors", "m2", FACTOR),
    num("PlantFactors", "r1", FACTOR),
    num("PlantFactors", "r2", FACTOR),
    num("PlantFactors", "l1", FACTOR),
    num("PlantFactors", "l2", FACTOR),
    num("PlantFactors", "j1", FACTOR),
    num("PlantFactors", "j2", FACTOR),
    num("PlantFactors", "g", FACTOR),
    each("PlantSpec", "torque_limit", TORQUE_LIMIT),
    each("InitialState", "q", Range::closed(-100.0, 100.0)),
    each("InitialState", "dq", Range::closed(-1000.0, 1000.0)),
    num("Sinusoid", "amplitude", Range::closed(-1e6, 1e6)),
    num("Sinusoid", "omega", Range::closed(0.0, 1000.0)),
    num("Sinusoid", "phase", Range::closed(-1e3, 1e3)),
    num("Sinusoid", "offset", Range::closed(-1e6, 1e6)),
    Field { schema: "ReferenceSpecSinusoids", field: "joints", rule: Rule::Lists { len: DOF, max_each: 64 } },
    Field { schema: "DisturbanceSpecSinusoids", field: "joints", rule: Rule::Lists { len: DOF, max_each: 64 } },
    each("NoiseSpec", "position_std", Range::closed(0.0, 10.0)),
    each("NoiseSpec", "velocity_std", Range::closed(0.0, 100.0)),
    num("NoiseSpec", "seed", SEED),
    num("SolverSpec", "dt", Range::closed(1e-5, 1e-2)),
    num("SolverSpec", "duration", Range::left_open(0.0, 600.0)),
    num("OutputSpec", "every", Range::right_open(1.0, f64::INFINITY)),
    num("MetricsSpec", "transient_time", Range::closed(0.0, 3600.0)),
    num("MetricsSpec", "settling_tolerance", Range::open(0.0, f64::INFINITY)),
    num("MetricsSpec", "hf_window", Range::left_open(0.0, 10.0)),
    // n-joint runs (`model` and `robot`).
    Field { schema: "ExperimentSpec", field: "model", rule: Rule::MaxChars(200) },
    Field { schema: "RobotSpec", field: "gravity", rule: Rule::Exactly { range: GRAVITY_COMPONENT, len: 3 } },
    Field { schema: "RobotSpec", field: "torque_limit", rule: Rule::UrdfOrPerJoint(TORQUE_LIMIT) },
    num("LockedJoint", "value", Range::closed(-100.0, 100.0)),
    per_joint("JointGains", "k1", GAIN),
    per_joint("JointGains", "k2", GAIN),
    per_joint("JointGains", "kbar1", GAIN),
    per_joint("JointGains", "kbar2", GAIN),
    per_joint("JointGains", "big_k1", GAIN),
    per_joint("JointGains", "big_k2", GAIN),
    per_joint("JointGains", "zeta", BOUND),
    per_joint("JointGains", "a", GAIN),
    per_joint("JointGains", "b", GAIN),
    per_joint("JointGains", "eta", BOUND),
    joints("RobotInitialState", "q", Range::closed(-100.0, 100.0)),
    joints("RobotInitialState", "dq", Range::closed(-1000.0, 1000.0)),
    Field { schema: "RobotReferenceSinusoids", field: "joints", rule: Rule::JointLists { max_each: 64 } },
    Field { schema: "RobotDisturbanceSinusoids", field: "joints", rule: Rule::JointLists { max_each: 64 } },
    per_joint("RobotNoise", "position_std", Range::closed(0.0, 10.0)),
    per_joint("RobotNoise", "velocity_std", Range::closed(0.0, 100.0)),
    num("RobotNoise", "seed", SEED),
    // Model mismatch (`robot.mismatch`): the simulated plant's links and payload.
    num("MismatchFactor", "factor", FACTOR),
    num("MismatchPayload", "mass", PHYSICAL),
    Field { schema: "MismatchPayload", field: "com", rule: Rule::Exactly { range: PAYLOAD_COM, len: 3 } },
    Field { schema: "MismatchPayload", field: "inertia", rule: Rule::Exactly { range: PAYLOAD_INERTIA, len: 6 } },
];

/// Each coordinate of a payload's centre of mass in its link's frame, m.
pub const PAYLOAD_COM: Range = Range::closed(-10.0, 10.0);
/// Each entry of a payload's rotational inertia about its centre of mass, kg·m² (products of inertia may be
/// negative; the inertia as a whole must also be physically valid, a rule of the payload).
pub const PAYLOAD_INERTIA: Range = Range::closed(-1e6, 1e6);

/// Each component of a gravity vector in m/s².
pub const GRAVITY_COMPONENT: Range = Range::closed(-1e3, 1e3);

/// The numeric range of `schema.field`, if the table has one.
pub fn number(schema: &str, field: &str) -> Option<Range> {
    FIELDS.iter().find(|f| f.schema == schema && f.field == field).and_then(|f| match f.rule {
        Rule::Number(r) => Some(r),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_print_as_before() {
        assert_eq!(FRACTION.to_string(), "(0, 1)");
        assert_eq!(GAIN.to_string(), "(0, 1000000]");
        assert_eq!(Range::closed(1e-5, 1e-2).to_string(), "[0.00001, 0.01]");
        assert_eq!(TORQUE_LIMIT.to_string(), "(0, inf)");
        assert!(FRACTION.contains(0.5) && !FRACTION.contains(1.0) && !FRACTION.contains(f64::NAN));
        assert!(GAIN.contains(1e6) && !GAIN.contains(0.0));
    }

    #[test]
    fn each_field_appears_once() {
        for (i, a) in FIELDS.iter().enumerate() {
            assert!(!FIELDS[..i].iter().any(|b| a.schema == b.schema && a.field == b.field), "{a:?} twice");
        }
    }
}
