//! Speed of the study statistics: µs per call of each function at study sizes, and the whole summary of a
//! 2000-run study (1000 paired replicates × 2 variants × 10 metrics × 2 joints, plus the bands of 400 buckets ×
//! 2 signals × 2 joints × 2 variants over 1000 runs each). Target (issue 9): that summary ≤ 200 ms.
//!
//! `cargo bench -p foftsim-stats --bench stats` (`-- --quick` for fewer repetitions). Each figure is the median of
//! several timed repetitions on one thread; on a loaded machine, compare figures from the same run, or count
//! instructions: `valgrind --tool=callgrind target/release/deps/stats-* --quick`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use foftsim_stats::{Summary, paired, percentiles_into, proportion, wilcoxon};

/// Deterministic data in [0, 1) (a 64-bit LCG), like the tests'.
fn lcg(seed: u64, n: usize) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f64 / 16_777_216.0
        })
        .collect()
}

fn median_time(reps: usize, inner: usize, mut f: impl FnMut()) -> Duration {
    f();
    if reps == 0 {
        return Duration::ZERO;
    }
    let mut times: Vec<Duration> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..inner {
                f();
            }
            t.elapsed() / inner as u32
        })
        .collect();
    times.sort();
    times[times.len() / 2]
}

/// Runs `f` (a case named `name`) unless `BENCH_ONLY` names another, and prints its time per call.
fn case(name: &str, reps: usize, inner: usize, f: impl FnMut()) {
    if std::env::var("BENCH_ONLY").is_ok_and(|only| !name.contains(&only)) {
        return;
    }
    let t = median_time(reps, inner, f);
    if reps > 0 {
        println!("{name:<62} {:10.2} µs", t.as_secs_f64() * 1e6);
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    // `--once`: every case run once, untimed (for callgrind's instruction counts, with BENCH_ONLY=<case>).
    let once = std::env::args().any(|a| a == "--once");
    let reps = if once {
        0
    } else if quick {
        3
    } else {
        15
    };
    let a = lcg(1, 1000);
    let b: Vec<f64> = lcg(2, 1000).iter().map(|x| x + 0.01).collect();
    let ps = [5.0, 25.0, 50.0, 75.0, 95.0];

    case("Summary::of, 1000 values", reps, 200, || {
        black_box(Summary::of(black_box(&a)));
    });
    let mut scratch = a.clone();
    let mut out = [0.0; 5];
    case("percentiles_into, 5 of 1000 values (one band bucket)", reps, 200, || {
        scratch.copy_from_slice(&a);
        percentiles_into(black_box(&mut scratch), &ps, &mut out).ok();
        black_box(out);
    });
    case("paired, 1000 pairs (t interval + Wilcoxon, normal)", reps, 200, || {
        black_box(paired(black_box(&a), black_box(&b), true).ok());
    });
    let d50: Vec<f64> = a[..50].iter().zip(&b[..50]).map(|(x, y)| x - y).collect();
    case("wilcoxon, 50 pairs (exact distribution, the largest)", reps, 200, || {
        black_box(wilcoxon(black_box(&d50)));
    });
    let d13: Vec<f64> = (0..13).map(|i| f64::from(i % 4) - 1.0).collect();
    case("wilcoxon, 13 pairs with ties and zeros (permutation)", reps, 200, || {
        black_box(wilcoxon(black_box(&d13)));
    });
    case("proportion(973, 1000) (two Beta quantiles)", reps, 200, || {
        black_box(proportion(black_box(973), 1000).ok());
    });

    // The whole study: 2 variants × 1000 replicates, 10 metrics × 2 joints.
    let metrics: Vec<Vec<Vec<f64>>> =
        (0..2u64).map(|v| (0..20u64).map(|m| lcg(100 * v + m + 10, 1000)).collect()).collect();
    // Bands: per variant, signal and joint, 400 buckets × 1000 runs, gathered per bucket into one scratch column.
    let buckets: Vec<Vec<f64>> = (0..8u64).map(|k| lcg(1000 + k, 400 * 1000)).collect();
    let mut column = vec![0.0; 1000];
    let mut band = vec![[0.0; 5]; 400];
    let study_reps = if once {
        0
    } else if quick {
        3
    } else {
        7
    };
    case("study summary: 40 Summary, 20 paired, 4 proportions (2000 runs)", study_reps, 1, || {
        for variant in &metrics {
            for m in variant {
                black_box(Summary::of(m));
            }
        }
        for m in 0..20 {
            black_box(paired(&metrics[0][m], &metrics[1][m], true).ok());
        }
        for v in 0..2u64 {
            for j in 0..2u64 {
                black_box(proportion(900 + 10 * v + j, 1000).ok());
            }
        }
    });
    case("study bands: 8 series × 400 buckets × 1000 runs, p5..p95", study_reps, 1, || {
        for series in &buckets {
            for (bucket, out) in band.iter_mut().enumerate() {
                for (run, c) in column.iter_mut().enumerate() {
                    *c = series[run * 400 + bucket];
                }
                percentiles_into(&mut column, &ps, out).ok();
            }
            black_box(&band);
        }
    });
    println!("targets (issue 9): the study summary ≤ 200 ms; one band request (2 of the 8 series) ≤ 50 ms");
}
