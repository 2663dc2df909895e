//! Core benchmark: µs per step of the closed loop, with ratios to a plant-only baseline measured in the same run.
//!
//! `cargo bench -p foftsim-sim --bench core` (add `-- --quick` for fewer repetitions; `BENCH_ONLY=<part of a case
//! name>` for one case). Each time is the median of several runs on one thread; each ratio is the median over
//! back-to-back (baseline, case) pairs, and `best/best` the fastest case run over the fastest baseline run (the
//! least disturbed of each, when other processes load the machine). Targets: FoFtNTSM fast ≤ 2× the plant-only baseline (issue 7); 10× steps →
//! ≤ 11× time; exact at h = 1e-3 over 20 s ≤ 0.5 s (issue 2).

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

/// The plant-only baseline: the plant alone under RK4 with the paper's disturbance and a constant torque, through
/// the same generic `rk4_step` as the closed loop, for 20 000 steps.
fn baseline(base: &Scenario) {
    let (mut q, mut dq) = (SVector::<f64, 2>::new(0.3, 0.1), SVector::<f64, 2>::zeros());
    let tau = SVector::<f64, 2>::new(30.0, 10.0);
    let h = 1e-3;
    let mut dist = Sampler::new(&base.disturbance, 0.5 * h);
    let mut d0 = dist.value();
    for _ in 0..BASELINE_STEPS {
        dist.advance();
        let d_mid = dist.value();
        dist.advance();
        let d1 = dist.value();
        (q, dq) = rk4_step(&base.actual, h, q, dq, &tau, &d0, &d_mid, &d1);
        d0 = d1;
    }
    black_box((q, dq));
}

const BASELINE_STEPS: usize = 20_000;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let reps = if quick { 3 } else { 11 };

    let base = Scenario::paper();
    let base_time = time_it(reps, || baseline(&base));
    let base_us = base_time.as_secs_f64() * 1e6 / BASELINE_STEPS as f64;

    println!(
        "{:<44} {:>10} {:>12} {:>12} {:>14} {:>10}",
        "case", "steps", "run time", "µs/step", "× plant-only", "best/best"
    );
    println!(
        "{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2}",
        "baseline: plant-only RK4 (no controller)",
        BASELINE_STEPS,
        base_time.as_secs_f64() * 1e3,
        base_us,
        1.0
    );
    let only: Option<String> = std::env::var("BENCH_ONLY").ok();
    let selected = |name: &str| only.as_ref().is_none_or(|o| name.contains(o.as_str()));
    let cases = [
        ("FoFtNTSM fast, h = 1e-3, 20 s", 1e-3, Method::Fast, false, reps),
        ("FoFtNTSM fast, h = 1e-4, 20 s", 1e-4, Method::Fast, false, reps.min(5)),
        ("FoFtNTSM exact, h = 1e-3, 20 s", 1e-3, Method::Exact, false, 3),
        ("FTSMC, h = 1e-3, 20 s", 1e-3, Method::Fast, true, reps),
    ];
    let mut fast = Vec::new();
    for (name, dt, method, ftsmc, r) in cases {
        if !selected(name) {
            continue;
        }
        let d = measure(name, &scenario(dt, method, ftsmc), r, &base);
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

/// Times `r` runs of the case, each right after a baseline run, and prints the median time per step and the median
/// ratio to the baseline of its pair (so that load from other processes, which changes over seconds, affects both
/// members of a pair alike). Returns the median run time.
fn measure(name: &str, sc: &Scenario, r: usize, base: &Scenario) -> Duration {
    // A run that fails must stop the benchmark, never be timed as if it had succeeded.
    let run_once = || match sim::run(sc, &mut NoObserver) {
        Ok(out) => {
            assert_eq!(out.metrics.steps as usize, sc.steps, "{name}: wrong number of steps");
            black_box(out.metrics.steps);
        }
        Err(e) => panic!("{name}: the timed run failed: {e}"),
    };
    run_once();
    let mut times = Vec::new();
    let mut ratios = Vec::new();
    let mut best_base = f64::INFINITY;
    for _ in 0..r {
        let t = Instant::now();
        baseline(base);
        let b = t.elapsed().as_secs_f64() / BASELINE_STEPS as f64;
        best_base = best_base.min(b);
        let t = Instant::now();
        run_once();
        let d = t.elapsed();
        times.push(d);
        ratios.push(d.as_secs_f64() / sc.steps as f64 / b);
    }
    ratios.sort_by(f64::total_cmp);
    let best = times.iter().min().map_or(f64::NAN, |t| t.as_secs_f64() / sc.steps as f64);
    let d = median(times);
    let us = d.as_secs_f64() * 1e6 / sc.steps as f64;
    let ratio = ratios[ratios.len() / 2];
    println!(
        "{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2} {:>10.2}",
        name,
        sc.steps,
        d.as_secs_f64() * 1e3,
        us,
        ratio,
        best / best_base
    );
    d
}
