//! The plant of a spec: the nominal parameters the controller uses (paper Table 1), the simulated plant's values or
//! factors, the torque limit, and the conversion into the core's plants. Single-field ranges are in
//! [`super::ranges`].

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::check::Problems;
use super::{DOF, ranges};
use crate::sim;

/// Which inertia matrix M₁₁ to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, Default)]
#[serde(rename_all = "snake_case")]
pub enum InertiaModel {
    /// M₁₁ = m₁r₁² + m₁(r₁² + l₁²) + 2cos(q₂)m₂l₁r₂ + J₁ + J₂, exactly as printed in Section 5.
    #[default]
    AsPrinted,
    /// The textbook two-link form: m₂(l₁² + r₂²) in place of m₁(r₁² + l₁²).
    Textbook,
}

/// Physical parameters of the paper's 2-DOF manipulator (Table 1). SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {
    /// Mass of link 1 in kg (Table 1 calls it "mass of link 2": a typo).
    pub m1: f64,
    /// Mass of link 2 in kg.
    pub m2: f64,
    /// Centroid distance of link 1 in m.
    pub r1: f64,
    /// Centroid distance of link 2 in m.
    pub r2: f64,
    /// Length of link 1 in m.
    pub l1: f64,
    /// Length of link 2 in m. It does not enter the printed model.
    pub l2: f64,
    /// Moment of inertia 1 in kg·m².
    pub j1: f64,
    /// Moment of inertia 2 in kg·m².
    pub j2: f64,
    /// Gravitational acceleration in m/s².
    pub g: f64,
}

impl Default for PlantParams {
    /// Table 1, from the core's defaults.
    fn default() -> Self {
        let p = sim::plant::TwoLinkParams::default();
        Self { m1: p.m1, m2: p.m2, r1: p.r1, r2: p.r2, l1: p.l1, l2: p.l2, j1: p.j1, j2: p.j2, g: p.g }
    }
}

/// Values of the simulated ("true") plant's parameters that differ from the nominal ones. Every field optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantOverrides {
    /// m₁ of the simulated plant in kg. Default: `null`, the nominal `params.m1`.
    pub m1: Option<f64>,
    /// m₂ of the simulated plant in kg. Default: `null`, the nominal `params.m2`.
    pub m2: Option<f64>,
    /// r₁ of the simulated plant in m. Default: `null`, the nominal `params.r1`.
    pub r1: Option<f64>,
    /// r₂ of the simulated plant in m. Default: `null`, the nominal `params.r2`.
    pub r2: Option<f64>,
    /// l₁ of the simulated plant in m. Default: `null`, the nominal `params.l1`.
    pub l1: Option<f64>,
    /// l₂ of the simulated plant in m. Default: `null`, the nominal `params.l2`.
    pub l2: Option<f64>,
    /// J₁ of the simulated plant in kg·m². Default: `null`, the nominal `params.j1`.
    pub j1: Option<f64>,
    /// J₂ of the simulated plant in kg·m². Default: `null`, the nominal `params.j2`.
    pub j2: Option<f64>,
    /// g of the simulated plant in m/s². Default: `null`, the nominal `params.g`.
    pub g: Option<f64>,
}

/// Factors applied to nominal parameters for the simulated ("true") plant. Every field optional.
// The same JSON shape as `PlantOverrides`, a type of its own because its fields have other ranges in the schema.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantFactors {
    /// Factor on the nominal m₁. Default: `null`, the nominal value (a factor of 1).
    pub m1: Option<f64>,
    /// Factor on the nominal m₂. Default: `null`, the nominal value (a factor of 1).
    pub m2: Option<f64>,
    /// Factor on the nominal r₁. Default: `null`, the nominal value (a factor of 1).
    pub r1: Option<f64>,
    /// Factor on the nominal r₂. Default: `null`, the nominal value (a factor of 1).
    pub r2: Option<f64>,
    /// Factor on the nominal l₁. Default: `null`, the nominal value (a factor of 1).
    pub l1: Option<f64>,
    /// Factor on the nominal l₂. Default: `null`, the nominal value (a factor of 1).
    pub l2: Option<f64>,
    /// Factor on the nominal J₁. Default: `null`, the nominal value (a factor of 1).
    pub j1: Option<f64>,
    /// Factor on the nominal J₂. Default: `null`, the nominal value (a factor of 1).
    pub j2: Option<f64>,
    /// Factor on the nominal g. Default: `null`, the nominal value (a factor of 1).
    pub g: Option<f64>,
}

/// The plant. `params` is the nominal model the controller uses; the simulated plant equals it unless
/// `actual` (values) or `actual_scale` (factors applied to the nominal values) say otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSpec {
    /// Nominal parameters (Table 1).
    pub params: PlantParams,
    /// M₁₁ as printed (default) or the textbook form. Used by both the nominal and the simulated plant.
    pub inertia_model: InertiaModel,
    /// Values of the simulated plant's parameters that differ from the nominal ones.
    pub actual: Option<PlantOverrides>,
    /// Factors applied to nominal parameters for the simulated plant. A parameter may not appear in both
    /// `actual` and `actual_scale`, and a scaled value must stay in the range of its nominal parameter.
    pub actual_scale: Option<PlantFactors>,
    /// Actuator torque limit in N·m per joint: τᵢ is clipped to [−limitᵢ, limitᵢ]. Default: `null`, no limit.
    pub torque_limit: Option<Vec<f64>>,
}

/// The parameter names in the order of the fields.
const NAMES: [&str; 9] = ["m1", "m2", "r1", "r2", "l1", "l2", "j1", "j2", "g"];

fn options(o: [Option<f64>; 9]) -> impl Iterator<Item = (&'static str, Option<f64>)> {
    NAMES.into_iter().zip(o)
}

impl PlantOverrides {
    fn values(&self) -> [Option<f64>; 9] {
        [self.m1, self.m2, self.r1, self.r2, self.l1, self.l2, self.j1, self.j2, self.g]
    }
}

impl PlantFactors {
    fn values(&self) -> [Option<f64>; 9] {
        [self.m1, self.m2, self.r1, self.r2, self.l1, self.l2, self.j1, self.j2, self.g]
    }
}

impl PlantParams {
    fn values_mut(&mut self) -> [&mut f64; 9] {
        [
            &mut self.m1,
            &mut self.m2,
            &mut self.r1,
            &mut self.r2,
            &mut self.l1,
            &mut self.l2,
            &mut self.j1,
            &mut self.j2,
            &mut self.g,
        ]
    }

    fn to_core(&self) -> sim::plant::TwoLinkParams {
        let p = self;
        sim::plant::TwoLinkParams {
            m1: p.m1,
            m2: p.m2,
            r1: p.r1,
            r2: p.r2,
            l1: p.l1,
            l2: p.l2,
            j1: p.j1,
            j2: p.j2,
            g: p.g,
        }
    }
}

impl PlantSpec {
    /// The simulated plant's parameters: nominal, then `actual_scale` factors, then `actual` values.
    pub(crate) fn actual_params(&self) -> PlantParams {
        let mut p = self.params.clone();
        let scale = self.actual_scale.clone().unwrap_or_default().values();
        let actual = self.actual.clone().unwrap_or_default().values();
        for ((field, f), v) in p.values_mut().into_iter().zip(scale).zip(actual) {
            if let Some(f) = f {
                *field *= f;
            }
            if let Some(v) = v {
                *field = v;
            }
        }
        p
    }

    /// The rules between fields: a parameter given twice, and a scaled value outside its nominal range (reported
    /// at the factor that produced it).
    pub(super) fn check(&self, c: &mut Problems) {
        let scale = self.actual_scale.as_ref().map(PlantFactors::values).unwrap_or_default();
        let actual = self.actual.as_ref().map(PlantOverrides::values).unwrap_or_default();
        for ((name, a), b) in options(scale).zip(actual) {
            if a.is_some() && b.is_some() {
                c.fail(
                    format!("/plant/actual/{name}"),
                    format!("`{name}` may appear in `actual` or in `actual_scale`, not both"),
                );
            }
        }
        let mut scaled = self.actual_params();
        for ((name, factor), value) in options(scale).zip(scaled.values_mut()) {
            let (pointer, nominal) = (format!("/plant/actual_scale/{name}"), format!("/plant/params/{name}"));
            let Some(range) = ranges::number("PlantParams", name) else { continue };
            if factor.is_some() && !c.has(&pointer) && !c.has(&nominal) && !range.contains(*value) {
                c.fail(pointer, format!("must be in {range} once applied, got {value} (nominal × factor)"));
            }
        }
    }

    /// The nominal and the simulated plant, and the torque limit, for a checked spec.
    pub(super) fn to_core(&self) -> (sim::plant::TwoLink, sim::plant::TwoLink, Option<[f64; DOF]>) {
        let model = match self.inertia_model {
            InertiaModel::AsPrinted => sim::plant::InertiaModel::AsPrinted,
            InertiaModel::Textbook => sim::plant::InertiaModel::Textbook,
        };
        let nominal = sim::plant::TwoLink::new(self.params.to_core(), model);
        let actual = sim::plant::TwoLink::new(self.actual_params().to_core(), model);
        let limit = self.torque_limit.as_deref().and_then(|v| <[f64; DOF]>::try_from(v).ok());
        (nominal, actual, limit)
    }
}
