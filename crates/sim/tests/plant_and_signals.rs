//! The paper's data, pinned to numbers computed outside this code: the plant's M, C q̇, G (Table 1, Eq. 6) from the
//! printed formulas, the fixed-time bounds of Eqs. 25 and 35 as README publishes them, and the measurement noise
//! (its per-component standard deviations, and the first deviates of a seed as bit patterns, so that
//! bit-reproducibility across machines is a tested claim rather than a property of one build).

use foftsim_sim::control::FoftntsmParams;
use foftsim_sim::plant::{InertiaModel, Plant, TwoLink, TwoLinkParams};
use foftsim_sim::run;
use foftsim_sim::run::{NoObserver, NoiseConfig, Scenario, fixed_time_bounds};
use foftsim_sim::signals::Noise;
use nalgebra::SVector;

/// M₁₁, M₁₂, M₂₂, (C q̇)₁, (C q̇)₂, G₁, G₂ from the paper's printed formulas (Section 5) with Table 1's values
/// (m₁ = 0.4, m₂ = 1.2, r₁ = 0.5, r₂ = 0.85, l₁ = 1, J₁ = J₂ = 5, g = 9.8), evaluated in Python (`math`, double
/// precision) independently of this code. The textbook M₁₁ has m₂(l₁² + r₂²) in place of m₁(r₁² + l₁²).
const TABLE: [(InertiaModel, [f64; 4], [f64; 7]); 4] = [
    (
        InertiaModel::AsPrinted,
        [0.3, 0.1, 0.0, 0.0],
        [12.629808497167172, 6.881904248583586, 5.867, 0.0, 0.0, 22.314142326856153, 9.20692569605284],
    ),
    (
        InertiaModel::Textbook,
        [0.3, 0.1, 0.0, 0.0],
        [14.196808497167172, 6.881904248583586, 5.867, 0.0, 0.0, 22.314142326856153, 9.20692569605284],
    ),
    (
        InertiaModel::AsPrinted,
        [-1.2, 2.5, 0.7, -1.3],
        [
            8.965667024284254,
            5.049833512142127,
            5.867,
            0.0793574063081845,
            0.29911637762315746,
            7.645466682351337,
            2.673918290931375,
        ],
    ),
    (
        InertiaModel::Textbook,
        [-1.2, 2.5, 0.7, -1.3],
        [
            10.532667024284255,
            5.049833512142127,
            5.867,
            0.0793574063081845,
            0.29911637762315746,
            7.645466682351337,
            2.673918290931375,
        ],
    ),
];

#[test]
fn plant_terms_match_the_printed_formulas_evaluated_independently() {
    assert_eq!(TwoLink::paper().inertia_model, InertiaModel::AsPrinted, "the default M₁₁ is the printed one");
    assert_eq!(TwoLink::paper().params, TwoLinkParams::default());
    for (model, [q1, q2, dq1, dq2], want) in TABLE {
        let arm = TwoLink::new(TwoLinkParams::default(), model);
        let (m, cq, g) = arm.terms(&SVector::<f64, 2>::new(q1, q2), &SVector::<f64, 2>::new(dq1, dq2));
        let got = [m[(0, 0)], m[(0, 1)], m[(1, 1)], cq[0], cq[1], g[0], g[1]];
        assert_eq!(m[(0, 1)], m[(1, 0)], "M is symmetric");
        for (k, (a, b)) in got.iter().zip(want).enumerate() {
            assert!((a - b).abs() <= 1e-13 * b.abs().max(1.0), "{model:?} at {q1}, {q2}: term {k} is {a}, not {b}");
        }
    }
}

/// README: "T₁ = 1103.5 s (Eq. 25), T₂ = 20.13 s (Eq. 35), T₃ = 17.74 s, total 1141.4 s". Recomputed here from
/// Lemma 1 written out for n = 2 with Table 2's gains, and compared at the published precision.
#[test]
fn fixed_time_bounds_are_the_published_ones() {
    let p = FoftntsmParams::default();
    // T = 1/(2^((p+1)/2) k (1 − (p+1)/2)) + 1/(2^((r+1)/2) n^((1−r)/2) k' ((r+1)/2 − 1)), n = 2.
    let lemma = |k: f64, lo: f64, k2: f64, hi: f64| {
        let (a, b) = ((lo + 1.0) / 2.0, (hi + 1.0) / 2.0);
        1.0 / (2f64.powf(a) * k * (1.0 - a)) + 1.0 / (2f64.powf(b) * 2f64.powf((1.0 - hi) / 2.0) * k2 * (b - 1.0))
    };
    let b = fixed_time_bounds(&p);
    let by_hand = [
        lemma(p.big_k1, p.omega1, p.big_k2, p.omega2),
        lemma(p.k1, p.psi1, p.k2, p.psi2),
        lemma(p.kbar1, p.psi11, p.kbar2, p.psi22),
    ];
    for (got, want) in [b.t1, b.t2, b.t3].iter().zip(by_hand) {
        assert!((got - want).abs() <= 1e-12 * want, "{got} against {want}");
    }
    assert_eq!(format!("{:.1}", b.t1), "1103.5");
    assert_eq!(format!("{:.2}", b.t2), "20.13");
    assert_eq!(format!("{:.2}", b.t3), "17.74");
    assert_eq!(format!("{:.1}", b.total()), "1141.4");
    // A run reports the same bounds.
    let out = run(&Scenario { steps: 10, ..Scenario::paper() }, &mut NoObserver).expect("run");
    assert_eq!(out.metrics.fixed_time_bounds, Some(b));
}

/// Each of the four noise components has its own standard deviation: with four different ones, a swap of position
/// and velocity (or of the joints) moves a sample deviation by a factor ≥ 1.5, far outside the 3 % allowed here.
#[test]
fn noise_has_the_standard_deviation_of_each_component() {
    let (pos, vel) = ([1e-3, 2e-3], [3e-2, 5e-2]);
    let mut noise = Noise::<2>::new(11, pos, vel);
    let n = 100_000;
    let mut sum = [0.0f64; 4];
    let mut sum2 = [0.0f64; 4];
    for _ in 0..n {
        let (x, y) = noise.sample();
        for (k, v) in [x[0], x[1], y[0], y[1]].into_iter().enumerate() {
            sum[k] += v;
            sum2[k] += v * v;
        }
    }
    let want = [pos[0], pos[1], vel[0], vel[1]];
    for k in 0..4 {
        let mean = sum[k] / n as f64;
        let std = (sum2[k] / n as f64 - mean * mean).sqrt();
        eprintln!("component {k}: mean {mean:.2e}, std {std:.4e} (want {:e})", want[k]);
        assert!(mean.abs() < 0.02 * want[k], "component {k}: mean {mean}");
        assert!((std / want[k] - 1.0).abs() < 0.03, "component {k}: std {std}, want {}", want[k]);
    }
}

/// Golden bits: the first deviates of seed 1 (ChaCha20, 53-bit uniforms, Box–Muller with `libm`), and the first
/// scaled samples (position of each joint, then velocity of each joint). A change of generator, of the transform,
/// of the draw order or of the platform's arithmetic changes these literals.
#[test]
fn noise_stream_is_pinned_to_golden_bits() {
    let mut unit = Noise::<2>::new(1, [1.0; 2], [1.0; 2]);
    let first: Vec<u64> = (0..4).map(|_| unit.standard_normal().to_bits()).collect();
    assert_eq!(first, GOLDEN_NORMALS);
    let mut scaled = Noise::<2>::new(1, [1e-3, 2e-3], [1e-2, 2e-2]);
    let (x, y) = scaled.sample();
    let got = [x[0], x[1], y[0], y[1]].map(f64::to_bits);
    assert_eq!(got, GOLDEN_SAMPLE);
}

const GOLDEN_NORMALS: [u64; 4] = [0x3fe1f30f02325485, 0x3fe9b657011ca104, 0xbfefe8eb70267720, 0x3fdd8e4f64291d7e];
/// 1e-3·n₀, 2e-3·n₁, 1e-2·n₂, 2e-2·n₃ of the deviates above (≈ 5.6e-4, 1.6e-3, −1.0e-2, 9.3e-3).
const GOLDEN_SAMPLE: [u64; 4] = [0x3f4261570c7d441e, 0x3f5a5450e683b750, 0xbf846c1bcce56af6, 0x3f82ea70401a5051];

/// A whole noisy closed loop (Scenario 2's noise, seed 1) is pinned too: the torque and state after 2000 steps, as
/// bit patterns. This is the published "bit-reproducible from `seed`" across machines, end to end (noise, `sigpow`,
/// the fast operators, RK4). An intended change of the arithmetic re-pins it, said in its commit (the table-driven
/// signed powers moved τ₂ and s₁ here by 4 ulp).
#[test]
fn a_noisy_run_is_pinned_to_golden_bits() {
    let mut sc = Scenario { steps: 2000, ..Scenario::paper() };
    sc.noise = Some(NoiseConfig { seed: 1, position_std: [1e-3; 2], velocity_std: [1e-2; 2] });
    let out = run(&sc, &mut NoObserver).expect("run");
    let tr = &out.trajectory;
    let got = [tr.tau[0][2000], tr.tau[1][2000], tr.q[0][2000], tr.q[1][2000], tr.s[0][2000]].map(f64::to_bits);
    assert_eq!(got, GOLDEN_RUN);
}

const GOLDEN_RUN: [u64; 5] =
    [0xc037810633e21a93, 0xc02f5bb07ccc6bdc, 0x3fde40e8abe1fd65, 0x3fd01b300f982109, 0x3ffca8ad8a1b2ff2];
