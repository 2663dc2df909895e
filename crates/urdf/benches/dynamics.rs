//! Per-call cost of our rigid-body algorithms (RNEA, CRBA, nonlinear effects, ABA, Cholesky forward dynamics) on the
//! built-in models, and in the same run Pinocchio's own timing from Python (scripts/pinocchio_reference.py
//! --timeit, when FOFTSIM_PINOCCHIO_PYTHON names the venv's python; scripts/pinocchio-venv.sh installs it), with the
//! ratio ours / Pinocchio. Pinocchio's figure from Python includes the cost of a call from Python. Two estimates of
//! its C++ time: "C++ ≈ (−1 joint)", the figure minus the same call on a one-joint model (biased low by Pinocchio's
//! fixed cost per call and one joint's cost: at n = 2 that is most of the call), and "C++ ≈ (per copy)", the time per
//! call on the model's joints repeated twice minus once (the Python cost and the fixed cost cancel; low by the fixed
//! cost, and for CRBA and Cholesky high by the coupling of the two copies in M, and far off where the longer chain's
//! numbers slow Pinocchio down: the Panda's ABA). The target line uses the smaller of the two per call. Below the table, the integrator's plant (`RigidPlant<N>`, the fixed layout `FixedModel<N>`): its
//! M, C q̇ + G, G from one pass ("plant terms") and its forward dynamics (those and a Cholesky solve, "plant fd"), and
//! per RK4 step of the closed loop the combinations of calls a step can use (instructions: run under callgrind with
//! FOFTSIM_BENCH_FIXED).
//!
//! `cargo bench -p foftsim-urdf --bench dynamics`. Best of 40 windows of ~2 ms each; panics if a result is not finite.

use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use foftsim_sim::plant::Plant;
use foftsim_sim::rigid::{Model, RigidPlant, Workspace};
use foftsim_urdf::parse;
use nalgebra::{DMatrix, SVector};

/// ns per call: the best of 40 windows of ~2 ms (on a loaded machine some window runs undisturbed). With
/// FOFTSIM_BENCH_FIXED=N, exactly N calls once, for instruction counts under callgrind (`valgrind --tool=callgrind`,
/// then `callgrind_annotate --inclusive=yes`: each algorithm's Ir divided by its call count).
fn time(mut f: impl FnMut()) -> f64 {
    if let Some(n) = std::env::var("FOFTSIM_BENCH_FIXED").ok().and_then(|v| v.parse::<usize>().ok()) {
        let t = Instant::now();
        for _ in 0..n {
            f();
        }
        return t.elapsed().as_secs_f64() * 1e9 / n as f64;
    }
    let mut calls = 1usize;
    loop {
        let t = Instant::now();
        for _ in 0..calls {
            f();
        }
        if t.elapsed().as_secs_f64() > 0.002 {
            break;
        }
        calls *= 2;
    }
    (0..40)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                f();
            }
            t.elapsed().as_secs_f64() * 1e9 / calls as f64
        })
        .fold(f64::INFINITY, f64::min)
}

const CALLS: [&str; 5] = ["rnea", "crba", "nle", "aba", "cholesky_fd"];

fn ours(model: &Model) -> [f64; 5] {
    let n = model.dof();
    let mut ws = Workspace::new(model);
    let q: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
    let dq: Vec<f64> = (0..n).map(|i| 0.5 - 0.2 * i as f64).collect();
    let ddq: Vec<f64> = (0..n).map(|i| 1.0 - 0.3 * i as f64).collect();
    let tau: Vec<f64> = (0..n).map(|i| 2.0 + i as f64).collect();
    let mut out = vec![0.0; n];
    let mut m = DMatrix::zeros(n, n);
    let rnea = time(|| model.rnea(&mut ws, black_box(&q), black_box(&dq), black_box(&ddq), black_box(&mut out)));
    let crba = time(|| model.crba(&mut ws, black_box(&q), black_box(&mut m)));
    let nle = time(|| model.nonlinear_effects(&mut ws, black_box(&q), black_box(&dq), black_box(&mut out)));
    let aba = time(|| model.aba(&mut ws, black_box(&q), black_box(&dq), black_box(&tau), black_box(&mut out)));
    assert!(out.iter().all(|x| x.is_finite()), "ABA gave {out:?}");
    let chol = time(|| {
        model.forward_dynamics_cholesky(&mut ws, black_box(&q), black_box(&dq), black_box(&tau), black_box(&mut out))
    });
    assert!(out.iter().all(|x| x.is_finite()), "Cholesky FD gave {out:?}");
    [rnea, crba, nle, aba, chol]
}

/// ns per call of the integrator's plant: [terms (M, C q̇ + G, G), forward dynamics (terms + Cholesky)].
fn plant<const N: usize>(model: &Model) -> [f64; 2] {
    let plant = RigidPlant::<N>::new(model.clone()).expect("N joints");
    let q = SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.1 * i as f64);
    let dq = SVector::<f64, N>::from_fn(|i, _| 0.5 - 0.2 * i as f64);
    let tau = SVector::<f64, N>::from_fn(|i, _| 2.0 + i as f64);
    let terms = time(|| {
        black_box(plant.terms(black_box(&q), black_box(&dq)));
    });
    let fd = time(|| {
        let a = plant.acceleration(black_box(&q), black_box(&dq), black_box(&tau));
        assert!(a[0].is_finite());
    });
    [terms, fd]
}

fn plant_of(model: &Model) -> [f64; 2] {
    match model.dof() {
        2 => plant::<2>(model),
        6 => plant::<6>(model),
        7 => plant::<7>(model),
        9 => plant::<9>(model),
        n => panic!("no plant instance for {n} joints"),
    }
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fingers = ["panda_finger_joint1", "panda_finger_joint2"];
    // (label, file, locked joints)
    let cases: [(&str, &str, &[&str]); 4] = [
        ("double_pendulum", "double_pendulum", &[]),
        ("ur5", "ur5", &[]),
        ("panda (fingers locked)", "panda", &fingers),
        ("panda", "panda", &[]),
    ];
    // FOFTSIM_BENCH_ONLY=LABEL: that model alone (for callgrind).
    let only = std::env::var("FOFTSIM_BENCH_ONLY").ok();
    let mut rows = Vec::new();
    for (label, file, locked) in cases.into_iter().filter(|c| only.as_deref().is_none_or(|o| o == c.0)) {
        let path = root.join(format!("models/{file}.urdf"));
        let urdf = parse(&std::fs::read_to_string(&path).expect("model file")).expect("valid URDF");
        let locks: Vec<(&str, f64)> = locked.iter().map(|n| (*n, 0.0)).collect();
        let model = urdf.model_locked(&locks).expect("lockable");
        let arg = if locked.is_empty() {
            path.display().to_string()
        } else {
            format!("{}@{}", path.display(), locked.join(","))
        };
        rows.push((label, model.dof(), ours(&model), arg, plant_of(&model)));
    }
    let pin: Option<serde_json::Value> = std::env::var_os("FOFTSIM_PINOCCHIO_PYTHON").and_then(|python| {
        let out = Command::new(python)
            .arg(root.join("scripts/pinocchio_reference.py"))
            .args(["--states", "1", "--timeit"])
            .args(rows.iter().map(|r| r.3.clone()))
            .output()
            .ok()?;
        if !out.status.success() {
            eprintln!("pinocchio_reference.py failed: {}", String::from_utf8_lossy(&out.stderr));
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    });
    match &pin {
        Some(p) => {
            println!("rigid-body dynamics, ns per call; Pinocchio {} from Python in the same run", p["pinocchio"])
        }
        None => println!("rigid-body dynamics, ns per call (set FOFTSIM_PINOCCHIO_PYTHON for Pinocchio's timing)"),
    }
    // The target: RNEA, CRBA and forward dynamics (ABA) within 2× of Pinocchio's C++ per call for n ≤ 7.
    let mut worst: Option<(f64, &str, &str)> = None;
    for (k, (label, n, t, _, pl)) in rows.iter().enumerate() {
        println!("{label} ({n} joints)");
        for (c, call) in CALLS.iter().enumerate() {
            let mut line = format!("  {call:12} ours {:8.0} ns", t[c]);
            if let Some(p) = &pin {
                let m = &p["models"][k];
                let py = m["timing_us"][call].as_f64().unwrap_or(f64::NAN) * 1e3;
                let overhead = m["overhead_us"][call].as_f64().unwrap_or(f64::NAN) * 1e3;
                let one_joint = py - overhead;
                let cpp = m["per_copy_us"][call].as_f64().unwrap_or(f64::NAN) * 1e3;
                line += &format!(
                    "   pin from Python {py:7.0} ns (ours/pin {:5.2})   C++ ≈ (−1 joint) {one_joint:6.0} ns ({:5.2})   C++ ≈ (per copy) {cpp:6.0} ns ({:5.2})",
                    t[c] / py,
                    t[c] / one_joint,
                    t[c] / cpp
                );
                // The smaller estimate (the larger ratio, the conservative verdict); a non-positive estimate (the call
                // overhead measured above the call) counts as not met.
                let low = cpp.min(one_joint);
                let ratio = if low > 0.0 { t[c] / low } else { f64::INFINITY };
                if *n <= 7 && ["rnea", "crba", "aba"].contains(call) && worst.is_none_or(|w| ratio > w.0) {
                    worst = Some((ratio, label, call));
                }
            }
            println!("{line}");
        }
        println!("  ABA / Cholesky forward dynamics: {:.2}", t[3] / t[4]);
        println!("  plant terms  ours {:8.0} ns   (M, C q̇ + G, G in one pass of the fixed layout)", pl[0]);
        let mut line = format!("  plant fd     ours {:8.0} ns   (terms + Cholesky)", pl[1]);
        if let Some(p) = &pin {
            let cpp = p["models"][k]["per_copy_us"]["aba"].as_f64().unwrap_or(f64::NAN) * 1e3;
            line += &format!("   ours / Pinocchio's ABA C++ ≈ (per copy) {:5.2}", pl[1] / cpp);
        }
        println!("{line}");
        // What a closed-loop step evaluates: the controller's terms and RK4's 4 accelerations.
        println!(
            "  dynamics per closed-loop step: now 4 plant fd (the controller's terms, stage 1 solved from them, 3 stages) {:.0} ns; 1 RNEA + 4 ABA {:.0} ns; before: slice terms + Cholesky + 3 ABA {:.0} ns",
            4.0 * pl[1],
            t[0] + 4.0 * t[3],
            t[4] + 3.0 * t[3]
        );
    }
    if let Some((ratio, label, call)) = worst {
        let verdict = if ratio <= 2.0 { "met" } else { "not met" };
        println!(
            "target: RNEA, CRBA, ABA within 2× of Pinocchio's C++ estimate per call (the smaller of the two) for n ≤ 7: {verdict} (worst {ratio:.2}×: {call} on {label}; the estimates are noisy on a loaded machine)"
        );
    }
}
