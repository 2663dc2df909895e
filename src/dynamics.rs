//! `foftsim dynamics MODEL --q Q [--dq DQ] [--ddq DDQ] [--tau TAU] [--gravity G]`: the rigid-body dynamics of a URDF
//! model at one state, as JSON, so that a user can check a model before simulating it.

use std::io::Write;

use foftsim_urdf::{BUILTIN, Urdf, builtin, parse};
use nalgebra::{DMatrix, Vector3};
use serde::Serialize;

use crate::config::DynamicsCmd;
use crate::sim::rigid::Workspace;

/// The printed document; the keys in this order, `ddq` only with `--tau`.
#[derive(Debug, Serialize)]
struct Output {
    joints: Vec<String>,
    tau: Vec<f64>,
    mass_matrix: Vec<Vec<f64>>,
    nonlinear_effects: Vec<f64>,
    gravity: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ddq: Option<Vec<f64>>,
}

/// Runs the command; returns the process exit code (0 success, 2 bad input).
pub fn dynamics(args: &DynamicsCmd) -> anyhow::Result<i32> {
    match evaluate(args) {
        Ok(out) => {
            let stdout = std::io::stdout();
            let mut lock = stdout.lock();
            serde_json::to_writer(&mut lock, &out)?;
            writeln!(lock)?;
            Ok(0)
        }
        Err(message) => {
            eprintln!("{message}");
            Ok(2)
        }
    }
}

/// The model named by MODEL: a URDF file, or else a built-in name.
fn load(model: &str) -> Result<Urdf, String> {
    let path = std::path::Path::new(model);
    if path.is_file() {
        let text = std::fs::read_to_string(path).map_err(|e| format!("MODEL: cannot read `{model}`: {e}"))?;
        return parse(&text).map_err(|e| format!("MODEL `{model}`: invalid URDF: {e}"));
    }
    match builtin(model) {
        Some(text) => parse(text).map_err(|e| format!("built-in model `{model}`: {e}")),
        None => {
            let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
            Err(format!("MODEL `{model}` is neither a URDF file nor a built-in model ({})", names.join(", ")))
        }
    }
}

/// A comma-separated list of finite numbers.
fn numbers(flag: &str, text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .enumerate()
        .map(|(k, item)| match item.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!(
                "{flag}: entry {} `{}` is not a finite number (values are comma-separated)",
                k + 1,
                item.trim()
            )),
        })
        .collect()
}

/// A per-joint vector of the model's length (absent: zeros).
fn joint_vector(flag: &str, text: Option<&str>, urdf: &Urdf) -> Result<Vec<f64>, String> {
    let n = urdf.model.dof();
    let Some(text) = text else { return Ok(vec![0.0; n]) };
    let v = numbers(flag, text)?;
    if v.len() != n {
        return Err(format!(
            "{flag} has {} value{}, the model `{}` has {n} joints: {}",
            v.len(),
            if v.len() == 1 { "" } else { "s" },
            urdf.name,
            urdf.model.joint_names().join(", ")
        ));
    }
    Ok(v)
}

fn evaluate(args: &DynamicsCmd) -> Result<Output, String> {
    let urdf = load(&args.model)?;
    let q = joint_vector("--q", Some(&args.q), &urdf)?;
    let dq = joint_vector("--dq", args.dq.as_deref(), &urdf)?;
    let ddq = joint_vector("--ddq", args.ddq.as_deref(), &urdf)?;
    let tau_in = args.tau.as_deref().map(|t| joint_vector("--tau", Some(t), &urdf)).transpose()?;
    let g = numbers("--gravity", &args.gravity)?;
    let [gx, gy, gz] = g[..] else {
        return Err(format!("--gravity has {} values, it takes three (x, y, z in m/s²)", g.len()));
    };
    let model = urdf.model.clone().with_gravity(Vector3::new(gx, gy, gz));
    let n = model.dof();
    let mut ws = Workspace::new(&model);
    let mut tau = vec![0.0; n];
    model.rnea(&mut ws, &q, &dq, &ddq, &mut tau);
    let mut m = DMatrix::zeros(n, n);
    model.crba(&mut ws, &q, &mut m);
    let mut nle = vec![0.0; n];
    model.nonlinear_effects(&mut ws, &q, &dq, &mut nle);
    let mut gravity = vec![0.0; n];
    model.gravity(&mut ws, &q, &mut gravity);
    let ddq_out = tau_in.map(|t| {
        let mut out = vec![0.0; n];
        model.aba(&mut ws, &q, &dq, &t, &mut out);
        out
    });
    Ok(Output {
        joints: model.joint_names().into_iter().map(str::to_owned).collect(),
        tau,
        mass_matrix: (0..n).map(|i| (0..n).map(|j| m[(i, j)]).collect()).collect(),
        nonlinear_effects: nle,
        gravity,
        ddq: ddq_out,
    })
}
