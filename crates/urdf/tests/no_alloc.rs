//! After the model and its `Workspace` (or the integrator's `RigidPlant`) are built, no dynamics call allocates: counted by a global allocator in this
//! test binary (its only test, so no other test's allocations are counted).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use foftsim_sim::plant::Plant;
use foftsim_sim::rigid::{RigidPlant, Workspace};
use foftsim_urdf::{builtin, parse};
use nalgebra::{DMatrix, SVector};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn dynamics_calls_do_not_allocate() {
    let model = parse(builtin("panda").expect("built in")).expect("valid").model;
    let n = model.dof();
    let mut ws = Workspace::new(&model);
    let (q, dq, ddq, tau) = (vec![0.2; n], vec![0.5; n], vec![-1.0; n], vec![3.0; n]);
    let mut out = vec![0.0; n];
    let mut m = DMatrix::zeros(n, n);
    // The integrator's plant (the fixed layout, its workspace built with it).
    let plant = RigidPlant::<9>::new(model.clone()).expect("9 joints");
    let (qs, dqs, taus) =
        (SVector::<f64, 9>::repeat(0.2), SVector::<f64, 9>::repeat(0.5), SVector::<f64, 9>::repeat(3.0));
    let mut acc = 0.0;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..10 {
        model.rnea(&mut ws, &q, &dq, &ddq, &mut out);
        model.crba(&mut ws, &q, &mut m);
        model.nonlinear_effects(&mut ws, &q, &dq, &mut out);
        model.gravity(&mut ws, &q, &mut out);
        model.aba(&mut ws, &q, &dq, &tau, &mut out);
        model.forward_dynamics_cholesky(&mut ws, &q, &dq, &tau, &mut out);
        let _ = model.kinetic_energy(&mut ws, &q, &dq) + model.potential_energy(&mut ws, &q);
        let terms = plant.terms(&qs, &dqs);
        acc += plant.acceleration_from(&terms, &taus)[0] + plant.acceleration(&qs, &dqs, &taus)[0];
        acc += plant.potential_energy(&qs);
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(out.iter().all(|x| x.is_finite()) && acc.is_finite());
    assert_eq!(after - before, 0, "allocations during 10 rounds of every call");
}
