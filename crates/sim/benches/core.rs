//! Core benchmark: µs per step of the closed loop, with ratios to a plant-only baseline measured in the same run.
//!
//! `cargo bench --bench core` (add `-- --quick` for fewer repetitions). Each figure is the median of several runs,
//! measured on one thread. Targets (issue 2): FoFtNTSM fast ≤ 0.5 µs/step; 10× steps → ≤ 11× time; exact at
//! h = 1e-3 over 20 s ≤ 0.5 s.

use std::hint::black_box;
use std::time::{Duration, Instant};

use foftsim_sim as sim;
use foftsim_sim::control::{ControllerConfig, FtsmcParams};
use foftsim_sim::fractional::Method;
use foftsim_sim::run::{NoObserver, Scenario, rk4_step};
use foftsim_sim::signals::Sampler;
use nalgebra::SVector;

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn time_it(reps: usize, mut f: impl FnMut()) -> Duration {
    f(); // warm up
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed()
            })
            .collect(),
    )
}

fn scenario(dt: f64, method: Method, ftsmc: bool) -> Scenario {
    let mut sc = Scenario::paper();
    sc.dt = dt;
    sc.steps = (20.0 / dt).round() as usize;
    sc.method = method;
    if ftsmc {
        sc.controller = ControllerConfig::Ftsmc(FtsmcParams::default());
    }
    sc
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let reps = if quick { 3 } else { 11 };

    // Baseline: the plant alone under RK4 with the paper's disturbance and a constant torque, 20 000 steps.
    let base = Scenario::paper();
    let baseline = time_it(reps, || {
        let (mut q, mut dq) = (SVector::<f64, 2>::new(0.3, 0.1), SVector::<f64, 2>::zeros());
        let tau = SVector::<f64, 2>::new(30.0, 10.0);
        let h = 1e-3;
        let mut dist = Sampler::new(&base.disturbance, 0.5 * h);
        let mut d0 = dist.value();
        for _ in 0..20_000 {
            dist.advance();
            let d_mid = dist.value();
            dist.advance();
            let d1 = dist.value();
            (q, dq) = rk4_step(&base.actual, h, q, dq, &tau, &d0, &d_mid, &d1);
            d0 = d1;
        }
        black_box((q, dq));
    });
    let base_us = baseline.as_secs_f64() * 1e6 / 20_000.0;

    println!("{:<44} {:>10} {:>12} {:>12} {:>14}", "case", "steps", "run time", "µs/step", "× plant-only");
    println!(
        "{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2}",
        "baseline: plant-only RK4 (no controller)",
        20_000,
        baseline.as_secs_f64() * 1e3,
        base_us,
        1.0
    );
    let cases = [
        ("FoFtNTSM fast, h = 1e-3, 20 s", 1e-3, Method::Fast, false, reps),
        ("FoFtNTSM fast, h = 1e-4, 20 s", 1e-4, Method::Fast, false, reps.min(5)),
        ("FoFtNTSM exact, h = 1e-3, 20 s", 1e-3, Method::Exact, false, 3),
        ("FTSMC, h = 1e-3, 20 s", 1e-3, Method::Fast, true, reps),
    ];
    let only: Option<String> = std::env::var("BENCH_ONLY").ok();
    let mut fast = Vec::new();
    for (name, dt, method, ftsmc, r) in cases {
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let sc = scenario(dt, method, ftsmc);
        // A run that fails must stop the benchmark, never be timed as if it had succeeded.
        let d = time_it(r, || match sim::run(&sc, &mut NoObserver) {
            Ok(out) => {
                assert_eq!(out.metrics.steps as usize, sc.steps, "{name}: wrong number of steps");
                black_box(out.metrics.steps);
            }
            Err(e) => panic!("{name}: the timed run failed: {e}"),
        });
        let us = d.as_secs_f64() * 1e6 / sc.steps as f64;
        println!("{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2}", name, sc.steps, d.as_secs_f64() * 1e3, us, us / base_us);
        if method == Method::Fast && !ftsmc {
            fast.push(d);
        }
    }
    if fast.len() < 2 {
        return;
    }
    let ratio = fast[1].as_secs_f64() / fast[0].as_secs_f64();
    println!("linearity: time(200 000 steps) / time(20 000 steps) = {ratio:.2} (target ≤ 11)");
}
