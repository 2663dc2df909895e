//! Core benchmark: µs per step of the closed loop, with ratios to a plant-only baseline measured in the same run.
//!
//! `cargo bench -p foftsim-sim --bench core` (add `-- --quick` for fewer repetitions; `BENCH_ONLY=<part of a case
//! name>` for one case; `BENCH_FIXED=N` for exactly N runs of the first selected case, or of the baseline with
//! `BENCH_ONLY=baseline`, untimed, for `valgrind --tool=callgrind`: the difference of two N is one run). Each time is the median of several runs on one thread; each ratio is the median over
//! back-to-back (baseline, case) pairs, and `best/best` the fastest case run over the fastest baseline run (the
//! least disturbed of each, when other processes load the machine). Targets: FoFtNTSM fast ≤ 2× the plant-only baseline (issue 7); 10× steps →
//! ≤ 11× time; exact at h = 1e-3 over 20 s ≤ 0.5 s (issue 2).

use std::hint::black_box;
use std::time::{Duration, Instant};

use foftsim_sim as sim;
use foftsim_sim::control::{ControllerConfig, FtsmcParams};
use foftsim_sim::fractional::Method;
use foftsim_sim::run::{NoObserver, RunBuffers, Scenario, rk4_step, run_with};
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

/// Minor and major page faults of this process so far (Linux: /proc/self/stat), or None elsewhere.
fn page_faults() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name's closing parenthesis: state is 0, minflt 7, majflt 9.
    let fields: Vec<&str> = stat.get(stat.rfind(')')? + 1..)?.split_whitespace().collect();
    Some(fields.get(7)?.parse::<u64>().ok()? + fields.get(9)?.parse::<u64>().ok()?)
}

/// This thread's time on a CPU so far in ns (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, Linux x86-64), or None
/// elsewhere: unlike wall time, it leaves out the time other processes hold the CPU, so its ratios stay usable on a
/// loaded machine (not their cache and memory traffic, though).
fn cpu_ns() -> Option<u64> {
    #[cfg(all(target_os = "linux", target_arch = "x86_64"))]
    {
        #[repr(C)]
        struct Timespec {
            sec: i64,
            nsec: i64,
        }
        unsafe extern "C" {
            fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec { sec: 0, nsec: 0 };
        // SAFETY: `ts` is a valid timespec for the call to fill; glibc is linked by std.
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then(|| ts.sec as u64 * 1_000_000_000 + ts.nsec as u64)
    }
    #[cfg(not(all(target_os = "linux", target_arch = "x86_64")))]
    {
        None
    }
}

/// A benchmark case: name, h, method, FTSMC instead of FoFtNTSM, repetitions, and whether each run's storage is
/// kept for the next (the thread's [`RunBuffers`] with the trajectory given back by `recycle`, as a service worker
/// does) or made new (a fresh `RunBuffers`, so every run allocates and faults in its trajectory).
struct Case {
    name: &'static str,
    dt: f64,
    method: Method,
    ftsmc: bool,
    reps: usize,
    reuse: bool,
}

impl Case {
    /// One run; panics if it fails.
    fn run_once(&self, sc: &Scenario) {
        let name = self.name;
        // A run that fails must stop the benchmark, never be timed as if it had succeeded.
        let out = if self.reuse {
            sim::run(sc, &mut NoObserver)
        } else {
            run_with(sc, &mut NoObserver, &mut RunBuffers::new())
        };
        match out {
            Ok(out) => {
                assert_eq!(out.metrics.steps as usize, sc.steps, "{name}: wrong number of steps");
                black_box(out.metrics.steps);
                if self.reuse {
                    sim::run::recycle(out.trajectory);
                }
            }
            Err(e) => panic!("{name}: the timed run failed: {e}"),
        }
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let reps = if quick { 3 } else { 11 };
    let only: Option<String> = std::env::var("BENCH_ONLY").ok();
    let selected = |name: &str| only.as_ref().is_none_or(|o| name.contains(o.as_str()));
    let case = |name, dt, method, ftsmc, reps, reuse| Case { name, dt, method, ftsmc, reps, reuse };
    let cases = [
        case("FoFtNTSM fast, h = 1e-3, 20 s", 1e-3, Method::Fast, false, reps, true),
        case("FoFtNTSM fast, h = 1e-3, 20 s, new buffers", 1e-3, Method::Fast, false, reps, false),
        case("FoFtNTSM fast, h = 1e-4, 20 s", 1e-4, Method::Fast, false, reps.min(5), true),
        case("FoFtNTSM exact, h = 1e-3, 20 s", 1e-3, Method::Exact, false, 3, true),
        case("FTSMC, h = 1e-3, 20 s", 1e-3, Method::Fast, true, reps, true),
    ];

    let base = Scenario::paper();
    if let Some(n) = std::env::var("BENCH_FIXED").ok().and_then(|v| v.parse::<usize>().ok()) {
        if only.as_deref() == Some("baseline") {
            (0..n).for_each(|_| baseline(&base));
        } else if let Some(c) = cases.iter().find(|c| selected(c.name)) {
            let sc = scenario(c.dt, c.method, c.ftsmc);
            (0..n).for_each(|_| c.run_once(&sc));
        }
        return;
    }
    let base_time = time_it(reps, || baseline(&base));
    let base_us = base_time.as_secs_f64() * 1e6 / BASELINE_STEPS as f64;

    println!(
        "{:<44} {:>10} {:>12} {:>12} {:>14} {:>10} {:>12} {:>12}",
        "case", "steps", "run time", "µs/step", "× plant-only", "best/best", "faults/run", "CPU-time ×"
    );
    println!(
        "{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2}",
        "baseline: plant-only RK4 (no controller)",
        BASELINE_STEPS,
        base_time.as_secs_f64() * 1e3,
        base_us,
        1.0
    );
    let mut fast = Vec::new();
    for c in &cases {
        if !selected(c.name) {
            continue;
        }
        let d = measure(c, &scenario(c.dt, c.method, c.ftsmc), &base);
        if c.method == Method::Fast && !c.ftsmc && c.reuse {
            fast.push(d);
        }
    }
    if fast.len() < 2 {
        return;
    }
    let ratio = fast[1].as_secs_f64() / fast[0].as_secs_f64();
    println!("linearity: time(200 000 steps) / time(20 000 steps) = {ratio:.2} (target ≤ 11)");
}

/// Times the case's runs, each right after a baseline run, and prints the median time per step, the median ratio
/// to the baseline of its pair (so that load from other processes, which changes over seconds, affects both
/// members of a pair alike), the page faults per timed run and the median ratio of CPU times of the pairs. Returns the median run time.
fn measure(c: &Case, sc: &Scenario, base: &Scenario) -> Duration {
    c.run_once(sc);
    let mut times = Vec::new();
    let mut ratios = Vec::new();
    let mut best_base = f64::INFINITY;
    let mut faults = Some(0);
    let mut cpu_ratios = Some(Vec::new());
    for _ in 0..c.reps {
        let cpu0 = cpu_ns();
        let t = Instant::now();
        baseline(base);
        let b = t.elapsed().as_secs_f64() / BASELINE_STEPS as f64;
        let cpu1 = cpu_ns();
        best_base = best_base.min(b);
        let before = page_faults();
        let t = Instant::now();
        c.run_once(sc);
        let d = t.elapsed();
        let cpu2 = cpu_ns();
        faults = faults.zip(before.zip(page_faults())).map(|(f, (b, a))| f + a - b);
        if let (Some(r), Some(c0), Some(c1), Some(c2)) = (cpu_ratios.as_mut(), cpu0, cpu1, cpu2) {
            let per_step = |ns: u64, steps: usize| ns as f64 / steps as f64;
            r.push(per_step(c2 - c1, sc.steps) / per_step(c1 - c0, BASELINE_STEPS));
        } else {
            cpu_ratios = None;
        }
        times.push(d);
        ratios.push(d.as_secs_f64() / sc.steps as f64 / b);
    }
    ratios.sort_by(f64::total_cmp);
    let best = times.iter().min().map_or(f64::NAN, |t| t.as_secs_f64() / sc.steps as f64);
    let d = median(times);
    let us = d.as_secs_f64() * 1e6 / sc.steps as f64;
    let ratio = ratios[ratios.len() / 2];
    let faults = faults.map_or("n/a".to_string(), |f| format!("{:.0}", f as f64 / c.reps as f64));
    let cpu = cpu_ratios.filter(|r| !r.is_empty()).map_or("n/a".to_string(), |mut r| {
        r.sort_by(f64::total_cmp);
        format!("{:.2}", r[r.len() / 2])
    });
    println!(
        "{:<44} {:>10} {:>10.3}ms {:>12.4} {:>14.2} {:>10.2} {:>12} {:>12}",
        c.name,
        sc.steps,
        d.as_secs_f64() * 1e3,
        us,
        ratio,
        best / best_base,
        faults,
        cpu
    );
    d
}
