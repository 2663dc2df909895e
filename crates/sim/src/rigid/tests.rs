//! Checks of the rigid-body algorithms: the paper's arm in closed form (textbook M₁₁), and on a branched tree with
//! fixed, locked and prismatic joints the identities that tie RNEA, CRBA, ABA, the energies and G = ∂P/∂q together.

use nalgebra::{DMatrix, DVector, Matrix3, SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::spatial::rpy;
use super::*;
use crate::plant::{InertiaModel, Plant, TwoLink, TwoLinkParams};

fn link(name: &str, inertia: Option<Inertia>) -> LinkDesc {
    LinkDesc { name: name.into(), inertia }
}

fn joint(name: &str, kind: JointKind, parent: usize, child: usize, origin: Transform, axis: Vector3<f64>) -> JointDesc {
    JointDesc { name: name.into(), kind, parent, child, origin, axis, limits: Limits::default() }
}

fn at(x: f64, y: f64, z: f64) -> Transform {
    Transform { e: Matrix3::identity(), r: Vector3::new(x, y, z) }
}

/// The paper's arm (Table 1) as a tree: planar in x–y, joints about z, gravity −g ŷ, J₁ and J₂ about the centres.
pub(crate) fn paper_arm_tree(p: &TwoLinkParams) -> TreeDesc {
    let body = |m: f64, r: f64, j: f64| {
        Inertia::from_com(m, Vector3::new(r, 0.0, 0.0), Matrix3::from_diagonal(&Vector3::new(j, j, j)))
    };
    TreeDesc {
        links: vec![
            link("base", None),
            link("link1", Some(body(p.m1, p.r1, p.j1))),
            link("link2", Some(body(p.m2, p.r2, p.j2))),
        ],
        joints: vec![
            joint("joint1", JointKind::Revolute, 0, 1, Transform::IDENTITY, Vector3::z()),
            joint("joint2", JointKind::Revolute, 1, 2, at(p.l1, 0.0, 0.0), Vector3::z()),
        ],
    }
}

fn rigid(r: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    r.random_range(lo..hi)
}

fn random_inertia(r: &mut impl Rng) -> Inertia {
    let c = Vector3::new(rigid(r, -0.2, 0.2), rigid(r, -0.2, 0.2), rigid(r, -0.2, 0.2));
    let rot = rpy(rigid(r, -3.0, 3.0), rigid(r, -1.5, 1.5), rigid(r, -3.0, 3.0));
    let d = Vector3::new(rigid(r, 0.01, 0.1), rigid(r, 0.01, 0.1), rigid(r, 0.01, 0.1));
    Inertia::from_com(rigid(r, 0.2, 3.0), c, rot * Matrix3::from_diagonal(&d) * rot.transpose())
}

fn random_origin(r: &mut impl Rng) -> Transform {
    Transform::from_origin(
        Vector3::new(rigid(r, -0.3, 0.3), rigid(r, -0.3, 0.3), rigid(r, 0.0, 0.4)),
        rpy(rigid(r, -3.0, 3.0), rigid(r, -1.5, 1.5), rigid(r, -3.0, 3.0)),
    )
}

/// A branched tree: base ─fixed─ plate; plate ─rev─ a ─prism─ b ─rev─ c; plate ─cont─ d ─fixed─ e ─rev─ f;
/// a ─rev(locked)─ g; axes not along coordinate axes.
fn branched_tree(seed: u64) -> TreeDesc {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let names = ["base", "plate", "a", "b", "c", "d", "e", "f", "g"];
    let links = names.iter().enumerate().map(|(k, n)| link(n, (k > 0).then(|| random_inertia(&mut r)))).collect();
    let mut axis =
        || Vector3::new(rigid(&mut r, -1.0, 1.0), rigid(&mut r, -1.0, 1.0), rigid(&mut r, -1.0, 1.0)).normalize();
    let axes: Vec<Vector3<f64>> = (0..8).map(|_| axis()).collect();
    let mut r2 = ChaCha8Rng::seed_from_u64(seed + 1);
    let mut o = || random_origin(&mut r2);
    use JointKind::*;
    TreeDesc {
        links,
        joints: vec![
            joint("j_plate", Fixed, 0, 1, o(), axes[0]),
            joint("j_a", Revolute, 1, 2, o(), axes[1]),
            joint("j_b", Prismatic, 2, 3, o(), axes[2]),
            joint("j_c", Revolute, 3, 4, o(), axes[3]),
            joint("j_d", Continuous, 1, 5, o(), axes[4]),
            joint("j_e", Fixed, 5, 6, o(), axes[5]),
            joint("j_f", Revolute, 6, 7, o(), axes[6]),
            joint("j_g", Revolute, 2, 8, o(), axes[7]),
        ],
    }
}

fn random_vec(r: &mut impl Rng, n: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| rigid(r, -scale, scale))
}

fn rel(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1e-300)
}

#[test]
fn paper_arm_tree_matches_the_closed_form_textbook_arm() {
    let p = TwoLinkParams::default();
    let arm = TwoLink::new(p, InertiaModel::Textbook);
    let model = Model::from_tree(&paper_arm_tree(&p), &[]).expect("valid").with_gravity(Vector3::new(0.0, -p.g, 0.0));
    let mut ws = Workspace::new(&model);
    let mut r = ChaCha8Rng::seed_from_u64(7);
    let mut worst = [0.0f64; 4];
    for _ in 0..200 {
        let q = SVector::<f64, 2>::new(rigid(&mut r, -4.0, 4.0), rigid(&mut r, -4.0, 4.0));
        let dq = SVector::<f64, 2>::new(rigid(&mut r, -3.0, 3.0), rigid(&mut r, -3.0, 3.0));
        let ddq = SVector::<f64, 2>::new(rigid(&mut r, -5.0, 5.0), rigid(&mut r, -5.0, 5.0));
        let (m, cq, g) = arm.terms(&q, &dq);
        let mut mm = DMatrix::zeros(2, 2);
        model.crba(&mut ws, q.as_slice(), &mut mm);
        let mut tau = [0.0; 2];
        model.rnea(&mut ws, q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut tau);
        let mut nle = [0.0; 2];
        model.nonlinear_effects(&mut ws, q.as_slice(), dq.as_slice(), &mut nle);
        let mut grav = [0.0; 2];
        model.gravity(&mut ws, q.as_slice(), &mut grav);
        let expected_tau = m * ddq + cq + g;
        let errs = [
            (mm.clone() - DMatrix::from_column_slice(2, 2, m.as_slice())).amax() / m.amax(),
            (SVector::<f64, 2>::from(tau) - expected_tau).amax() / expected_tau.amax(),
            (SVector::<f64, 2>::from(nle) - (cq + g)).amax() / (cq + g).amax(),
            (SVector::<f64, 2>::from(grav) - g).amax() / g.amax(),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
        // The potential energies differ by a constant only: the closed form's is zero at q = 0.
        let p0 = model.potential_energy(&mut ws, &[0.0, 0.0]);
        let pe = model.potential_energy(&mut ws, q.as_slice()) - p0;
        assert!(
            (pe - arm.potential_energy(&q)).abs() < 1e-12 * (1.0 + pe.abs()),
            "{pe} vs {}",
            arm.potential_energy(&q)
        );
    }
    assert!(worst.iter().all(|&w| w < 1e-12), "worst relative error of M, τ, C q̇ + G, G: {worst:?}");
}

#[test]
fn tree_identities_hold_on_a_branched_model() {
    for seed in 0..5 {
        let tree = branched_tree(seed);
        let model = Model::from_tree(&tree, &[("j_g", 0.4)]).expect("valid");
        assert_eq!(model.joint_names(), ["j_a", "j_b", "j_c", "j_d", "j_f"]);
        let n = model.dof();
        let mut ws = Workspace::new(&model);
        let mut r = ChaCha8Rng::seed_from_u64(100 + seed);
        for _ in 0..20 {
            let q = random_vec(&mut r, n, 2.0);
            let dq = random_vec(&mut r, n, 2.0);
            let tau = random_vec(&mut r, n, 10.0);
            let mut m = DMatrix::zeros(n, n);
            model.crba(&mut ws, q.as_slice(), &mut m);
            assert_eq!(m, m.transpose());
            assert!(m.clone().cholesky().is_some(), "M positive definite");
            // j_f's body is on another branch than j_a, j_b, j_c: those entries vanish.
            assert_eq!(m[(4, 0)], 0.0);
            // M's columns by RNEA: M e_k = RNEA(q, 0, e_k) − G.
            let mut g = vec![0.0; n];
            model.gravity(&mut ws, q.as_slice(), &mut g);
            for k in 0..n {
                let mut e = vec![0.0; n];
                e[k] = 1.0;
                let mut col = vec![0.0; n];
                model.rnea(&mut ws, q.as_slice(), &vec![0.0; n], &e, &mut col);
                let col = DVector::from_vec(col) - DVector::from_column_slice(&g);
                assert!(rel(&col, &m.column(k).into_owned()) < 1e-12, "column {k}");
            }
            // The controller's fused call gives what the separate ones give (its passes share the workspace).
            let (mut mf, mut bias, mut gf) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n]);
            model.mass_bias_gravity(&mut ws, q.as_slice(), dq.as_slice(), &mut mf, &mut bias, &mut gf);
            let mut nle = vec![0.0; n];
            model.nonlinear_effects(&mut ws, q.as_slice(), dq.as_slice(), &mut nle);
            assert_eq!((mf.as_slice(), &bias), (m.as_slice(), &nle));
            assert!(rel(&DVector::from_vec(gf), &DVector::from_column_slice(&g)) < 1e-13, "G from composites");
            // G is RNEA at rest to the bit (the CLI prints both).
            let mut g_rnea = vec![0.0; n];
            model.rnea(&mut ws, q.as_slice(), &vec![0.0; n], &vec![0.0; n], &mut g_rnea);
            assert_eq!(g_rnea, g);
            // ABA and Cholesky agree, and RNEA inverts both.
            let mut a1 = vec![0.0; n];
            let mut a2 = vec![0.0; n];
            model.aba(&mut ws, q.as_slice(), dq.as_slice(), tau.as_slice(), &mut a1);
            model.forward_dynamics_cholesky(&mut ws, q.as_slice(), dq.as_slice(), tau.as_slice(), &mut a2);
            let (a1, a2) = (DVector::from_vec(a1), DVector::from_vec(a2));
            assert!(rel(&a1, &a2) < 1e-10, "ABA {a1} vs Cholesky {a2}");
            let mut back = vec![0.0; n];
            model.rnea(&mut ws, q.as_slice(), dq.as_slice(), a1.as_slice(), &mut back);
            assert!(rel(&DVector::from_vec(back), &tau) < 1e-10);
            // Kinetic energy ½ q̇ᵀ M q̇.
            let t = model.kinetic_energy(&mut ws, q.as_slice(), dq.as_slice());
            assert!((t - 0.5 * dq.dot(&(&m * &dq))).abs() < 1e-12 * t);
            // G = ∂P/∂q, and the passivity identity ½ q̇ᵀ Ṁ q̇ = q̇ᵀ (C q̇), by central differences.
            let eps = 1e-6;
            for k in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[k] += eps;
                qm[k] -= eps;
                let num = (model.potential_energy(&mut ws, qp.as_slice())
                    - model.potential_energy(&mut ws, qm.as_slice()))
                    / (2.0 * eps);
                assert!((num - g[k]).abs() < 1e-6 * (1.0 + g[k].abs()), "∂P/∂q{k} {num} vs G {}", g[k]);
            }
            let (mut mp, mut mn) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
            model.crba(&mut ws, (&q + &dq * eps).as_slice(), &mut mp);
            model.crba(&mut ws, (&q - &dq * eps).as_slice(), &mut mn);
            let mdot = (mp - mn) / (2.0 * eps);
            let mut nle = vec![0.0; n];
            model.nonlinear_effects(&mut ws, q.as_slice(), dq.as_slice(), &mut nle);
            let cq = DVector::from_vec(nle) - DVector::from_column_slice(&g);
            let (lhs, rhs) = (0.5 * dq.dot(&(&mdot * &dq)), dq.dot(&cq));
            assert!((lhs - rhs).abs() < 1e-6 * (1.0 + rhs.abs()), "passivity {lhs} vs {rhs}");
        }
    }
}

/// Locking a joint at v is the same as a fixed joint whose origin carries the joint's motion by v; fixed links
/// merge into their parent the same as writing the combined inertia by hand.
#[test]
fn locked_joint_equals_fixed_joint_at_its_value() {
    let tree = branched_tree(3);
    let locked = Model::from_tree(&tree, &[("j_g", 0.4), ("j_b", -0.1)]).expect("valid");
    let mut fixed = tree.clone();
    for (name, v) in [("j_g", 0.4), ("j_b", -0.1)] {
        let j = fixed.joints.iter_mut().find(|j| j.name == name).expect("joint");
        let motion = model::joint_transform(j.kind, &j.axis, v);
        j.origin = motion.after(&j.origin);
        j.kind = JointKind::Fixed;
    }
    let fixed = Model::from_tree(&fixed, &[]).expect("valid");
    assert_eq!(locked.joint_names(), ["j_a", "j_c", "j_d", "j_f"]);
    let (mut w1, mut w2) = (Workspace::new(&locked), Workspace::new(&fixed));
    let mut r = ChaCha8Rng::seed_from_u64(5);
    let n = locked.dof();
    let (q, dq, ddq) = (random_vec(&mut r, n, 2.0), random_vec(&mut r, n, 2.0), random_vec(&mut r, n, 2.0));
    let (mut t1, mut t2) = (vec![0.0; n], vec![0.0; n]);
    locked.rnea(&mut w1, q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut t1);
    fixed.rnea(&mut w2, q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut t2);
    assert!(rel(&DVector::from_vec(t1), &DVector::from_vec(t2)) < 1e-13);
    // And it differs from the model locked elsewhere: the lock value matters.
    let other = Model::from_tree(&tree, &[("j_g", 1.4), ("j_b", -0.1)]).expect("valid");
    let mut t3 = vec![0.0; n];
    other.rnea(&mut Workspace::new(&other), q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut t3);
    let mut t1 = vec![0.0; n];
    locked.rnea(&mut w1, q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut t1);
    assert!(rel(&DVector::from_vec(t3), &DVector::from_vec(t1)) > 1e-6);
}

#[test]
fn gravity_is_configurable() {
    let p = TwoLinkParams::default();
    let tree = paper_arm_tree(&p);
    let base = Model::from_tree(&tree, &[]).expect("valid");
    assert_eq!(base.gravity, Vector3::new(0.0, 0.0, -9.81));
    // Joints about z with gravity along z: no generalised gravity at all.
    let mut g = [1.0; 2];
    base.gravity(&mut Workspace::new(&base), &[0.3, 0.5], &mut g);
    assert!(g.iter().all(|x| x.abs() < 1e-15), "{g:?}");
    let sideways = base.with_gravity(Vector3::new(0.0, -2.0 * p.g, 0.0));
    sideways.gravity(&mut Workspace::new(&sideways), &[0.0, 0.0], &mut g);
    let expected = 2.0 * p.g * (p.m1 * p.r1 + p.m2 * (p.l1 + p.r2));
    assert!((g[0] - expected).abs() < 1e-12, "{} vs {expected}", g[0]);
}

#[test]
fn plant_bridge_gives_the_same_terms_and_checks_n() {
    let p = TwoLinkParams::default();
    let model = Model::from_tree(&paper_arm_tree(&p), &[]).expect("valid").with_gravity(Vector3::new(0.0, -p.g, 0.0));
    assert_eq!(RigidPlant::<3>::new(model.clone()).err(), Some(JointCountMismatch { model: 2, expected: 3 }));
    let plant = RigidPlant::<2>::new(model).expect("2 joints");
    let arm = TwoLink::new(p, InertiaModel::Textbook);
    let q = SVector::<f64, 2>::new(0.4, -1.2);
    let dq = SVector::<f64, 2>::new(1.5, 0.7);
    let f = SVector::<f64, 2>::new(3.0, -2.0);
    let (m1, c1, g1) = plant.terms(&q, &dq);
    let (m2, c2, g2) = arm.terms(&q, &dq);
    assert!((m1 - m2).amax() < 1e-12 && (c1 - c2).amax() < 1e-12 && (g1 - g2).amax() < 1e-12);
    let a_aba = plant.acceleration(&q, &dq, &f);
    let a_chol = plant.acceleration_from(&plant.terms(&q, &dq), &f);
    let a_ref = arm.acceleration(&q, &dq, &f);
    assert!((a_aba - a_ref).amax() < 1e-12 * a_ref.amax() && (a_chol - a_ref).amax() < 1e-12 * a_ref.amax());
}

#[test]
fn bad_trees_are_refused_with_names() {
    let p = TwoLinkParams::default();
    let good = paper_arm_tree(&p);
    let mut two_roots = good.clone();
    two_roots.links.push(link("stray", None));
    let mut two_parents = good.clone();
    two_parents.joints.push(joint("again", JointKind::Revolute, 0, 2, Transform::IDENTITY, Vector3::z()));
    let mut cycle = good.clone();
    cycle.links.push(link("x", Some(Inertia::from_com(1.0, Vector3::zeros(), Matrix3::identity()))));
    cycle.links.push(link("y", Some(Inertia::from_com(1.0, Vector3::zeros(), Matrix3::identity()))));
    cycle.joints.push(joint("xy", JointKind::Revolute, 3, 4, Transform::IDENTITY, Vector3::z()));
    cycle.joints.push(joint("yx", JointKind::Revolute, 4, 3, Transform::IDENTITY, Vector3::z()));
    let mut massless = good.clone();
    massless.links[2].inertia = None;
    let mut all_fixed = good.clone();
    all_fixed.joints.iter_mut().for_each(|j| j.kind = JointKind::Fixed);
    type Locks<'a> = &'a [(&'a str, f64)];
    let cases: [(&TreeDesc, Locks, &str); 6] = [
        (&two_roots, &[], "several root links (links that are no joint's child): `base`, `stray`"),
        (&two_parents, &[], "link `link2` is the child of two joints, `joint2` and `again`"),
        (&cycle, &[], "links `x`, `y` are not reachable from the root"),
        (&massless, &[], "joint `joint2`: its child link `link2` has no inertial"),
        (&all_fixed, &[], "the model has no actuated joints"),
        (&good, &[("nope", 0.0)], "locked joint `nope` is not a revolute"),
    ];
    for (tree, locked, message) in cases {
        let err = Model::from_tree(tree, locked).expect_err(message).to_string();
        assert!(err.contains(message), "{err:?} should contain {message:?}");
    }
}

/// The branched tree with its joint axes along signed coordinate axes (the URDF common case, re-framed by signed
/// permutations in [`FixedModel`]) instead of general ones.
fn coordinate_axes(mut tree: TreeDesc) -> TreeDesc {
    let axes = [Vector3::z(), -Vector3::y(), Vector3::x(), -Vector3::z(), Vector3::y(), -Vector3::x()];
    for (k, j) in tree.joints.iter_mut().enumerate() {
        j.axis = axes[k % axes.len()];
    }
    tree
}

fn fixed_layout_case<const N: usize>(model: &Model, seed: u64) -> [f64; 4] {
    let fixed = FixedModel::<N>::new(model).expect("N joints");
    let mut fws = FixedWorkspace::<N>::new();
    let mut ws = Workspace::new(model);
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let mut worst = [0.0f64; 4];
    for _ in 0..20 {
        let q = SVector::<f64, N>::from_fn(|_, _| rigid(&mut r, -3.0, 3.0));
        let dq = SVector::<f64, N>::from_fn(|_, _| rigid(&mut r, -2.0, 2.0));
        let tau = SVector::<f64, N>::from_fn(|_, _| rigid(&mut r, -10.0, 10.0));
        let (m, bias, g) = fixed.terms(&mut fws, &q, &dq);
        let mut m_ref = DMatrix::zeros(N, N);
        model.crba(&mut ws, q.as_slice(), &mut m_ref);
        let mut bias_ref = vec![0.0; N];
        model.nonlinear_effects(&mut ws, q.as_slice(), dq.as_slice(), &mut bias_ref);
        let mut g_ref = vec![0.0; N];
        model.gravity(&mut ws, q.as_slice(), &mut g_ref);
        let mut ddq_ref = vec![0.0; N];
        model.aba(&mut ws, q.as_slice(), dq.as_slice(), tau.as_slice(), &mut ddq_ref);
        let ddq = fixed.forward_dynamics(&mut fws, &q, &dq, &tau);
        let v = |x: &[f64]| DVector::from_column_slice(x);
        let errs = [
            rel(&v(m.as_slice()), &v(m_ref.as_slice())),
            rel(&v(bias.as_slice()), &v(&bias_ref)),
            rel(&v(g.as_slice()), &v(&g_ref)),
            rel(&v(ddq.as_slice()), &v(&ddq_ref)),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
        assert_eq!(m, m.transpose(), "M symmetric");
        let pe = fixed.potential_energy(&mut fws, &q);
        let pe_ref = model.potential_energy(&mut ws, q.as_slice());
        assert!((pe - pe_ref).abs() <= 1e-13 * (1.0 + pe_ref.abs()), "P {pe} vs {pe_ref}");
    }
    worst
}

/// The fixed layout of the hot loop (`FixedModel`: joints re-framed about z, arrays of N) gives the slice
/// algorithms' M, C q̇ + G, G and q̈ (ABA) to rounding, on the branched tree with revolute, prismatic and continuous
/// joints about general axes and about signed coordinate axes, and on the paper arm's tree.
#[test]
fn the_fixed_layout_agrees_with_the_slice_algorithms() {
    for seed in 0..4 {
        for tree in [branched_tree(seed), coordinate_axes(branched_tree(seed))] {
            let model = Model::from_tree(&tree, &[("j_g", 0.4)]).expect("valid");
            let worst = fixed_layout_case::<5>(&model, 200 + seed);
            assert!(worst.iter().all(|&w| w < 1e-11), "seed {seed}: M, C q̇ + G, G, q̈: {worst:?}");
        }
    }
    let p = TwoLinkParams::default();
    let model = Model::from_tree(&paper_arm_tree(&p), &[]).expect("valid").with_gravity(Vector3::new(0.0, -p.g, 0.0));
    let worst = fixed_layout_case::<2>(&model, 300);
    assert!(worst.iter().all(|&w| w < 1e-13), "paper arm: {worst:?}");
    assert!(FixedModel::<3>::new(&model).is_none(), "a layout of another joint count");
}
