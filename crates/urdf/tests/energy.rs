//! The unforced URDF arms conserve energy under RK4 with fourth-order drift: the observed order from two step sizes,
//! as `crates/sim/tests/closed_loop.rs` checks for the paper's arm. Through `RigidPlant<N>`, the bridge the
//! integrator uses.

use foftsim_sim::rigid::RigidPlant;
use foftsim_sim::run::{energy, rk4_step};
use foftsim_urdf::{builtin, parse};
use nalgebra::SVector;

fn observed_order<const N: usize>(
    name: &str,
    q0: [f64; N],
    dq0: [f64; N],
    hs: (f64, f64),
    duration: f64,
) -> (f64, f64, f64) {
    let urdf = parse(builtin(name).expect("built in")).expect("valid");
    let plant = RigidPlant::<N>::new(urdf.model).expect("joint count");
    let zero = SVector::<f64, N>::zeros();
    let drift = |h: f64| {
        let (mut q, mut dq) = (SVector::<f64, N>::from(q0), SVector::<f64, N>::from(dq0));
        let e0 = energy(&plant, &q, &dq);
        for _ in 0..(duration / h).round() as usize {
            (q, dq) = rk4_step(&plant, h, q, dq, &zero, &zero, &zero, &zero);
        }
        (energy(&plant, &q, &dq) - e0).abs() / e0.abs()
    };
    let (a, b) = (drift(hs.0), drift(hs.1));
    ((a / b).log2(), a, b)
}

#[test]
fn unforced_double_pendulum_conserves_energy_at_fourth_order() {
    let (order, a, b) = observed_order::<2>("double_pendulum", [0.8, -0.4], [2.0, -3.0], (0.001, 0.0005), 2.0);
    println!("double pendulum: relative energy drift {a:.2e} (h = 1 ms), {b:.2e} (h = 0.5 ms), order {order:.2}");
    assert!(b < 1e-6, "drift {b}");
    assert!(order > 3.5 && order < 5.5, "observed order {order} (drifts {a:e}, {b:e})");
}

#[test]
fn unforced_ur5_conserves_energy_at_fourth_order() {
    let (order, a, b) = observed_order::<6>(
        "ur5",
        [0.1, -1.2, 1.0, -0.5, 0.7, 0.2],
        [1.0, -0.8, 1.5, 2.0, -1.0, 0.5],
        (0.004, 0.002),
        2.0,
    );
    println!("UR5: relative energy drift {a:.2e} (h = 4 ms), {b:.2e} (h = 2 ms), order {order:.2}");
    assert!(b < 1e-6, "drift {b}");
    assert!(order > 3.5 && order < 5.5, "observed order {order} (drifts {a:e}, {b:e})");
}
