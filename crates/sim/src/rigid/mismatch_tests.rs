//! Model mismatch ([`TreeDesc::changed`]) against closed forms: a payload at the end of the paper's arm changes
//! G(q) by m·g·(lever arm) and M(q) by the point mass's textbook terms; a mass scale f on every link scales M, C q̇
//! and G by f (bit for bit when f is a power of two); an inertia scale about the centres of mass leaves G's bits
//! alone and equals the arm with J₁, J₂ scaled; a factor of 1 changes no bit; a payload at a fixed child link is
//! the same payload moved by hand into its parent's frame.

use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::super::spatial::rpy;
use super::super::tests::paper_arm_tree;
use super::*;
use crate::plant::TwoLinkParams;
use crate::rigid::Workspace;

/// M, C q̇ (= nle − G) and G at one state.
fn terms(model: &Model, q: &[f64], dq: &[f64]) -> (DMatrix<f64>, Vec<f64>, Vec<f64>) {
    let n = model.dof();
    let mut ws = Workspace::new(model);
    let mut m = DMatrix::zeros(n, n);
    model.crba(&mut ws, q, &mut m);
    let (mut nle, mut g) = (vec![0.0; n], vec![0.0; n]);
    model.nonlinear_effects(&mut ws, q, dq, &mut nle);
    model.gravity(&mut ws, q, &mut g);
    let cq = nle.iter().zip(&g).map(|(a, b)| a - b).collect();
    (m, cq, g)
}

fn paper() -> (TwoLinkParams, TreeDesc) {
    let p = TwoLinkParams::default();
    (p, paper_arm_tree(&p))
}

fn paper_model(p: &TwoLinkParams, tree: &TreeDesc) -> Model {
    Model::from_tree(tree, &[]).expect("valid").with_gravity(Vector3::new(0.0, -p.g, 0.0))
}

/// A 3-D arm whose last link carries a fixed child (`tool`, offset and rotated): base ─rev z─ l1 ─rev y─ l2
/// ─fixed─ tool.
fn tool_arm() -> TreeDesc {
    let inertia = |m: f64, c: [f64; 3], d: [f64; 3], angles: [f64; 3]| {
        let r = rpy(angles[0], angles[1], angles[2]);
        Inertia::from_com(m, Vector3::from(c), r * Matrix3::from_diagonal(&Vector3::from(d)) * r.transpose())
    };
    let link = |name: &str, inertia: Option<Inertia>| LinkDesc { name: name.into(), inertia };
    let joint = |name: &str, kind, parent, child, origin, axis| JointDesc {
        name: String::from(name),
        kind,
        parent,
        child,
        origin,
        axis,
        limits: Limits::default(),
    };
    TreeDesc {
        links: vec![
            link("base", Some(inertia(4.0, [0.0, 0.0, 0.05], [0.02, 0.02, 0.03], [0.0; 3]))),
            link("l1", Some(inertia(2.0, [0.01, 0.02, 0.15], [0.03, 0.02, 0.01], [0.2, -0.1, 0.4]))),
            link("l2", Some(inertia(1.5, [0.2, -0.01, 0.0], [0.004, 0.02, 0.021], [0.3, 0.5, -0.7]))),
            link("tool", Some(inertia(0.3, [0.0, 0.01, 0.03], [0.001, 0.001, 0.0005], [0.0, 0.2, 0.0]))),
        ],
        joints: vec![
            joint(
                "j1",
                JointKind::Revolute,
                0,
                1,
                Transform::from_origin(Vector3::new(0.0, 0.0, 0.1), rpy(0.0, 0.0, 0.0)),
                Vector3::z(),
            ),
            joint(
                "j2",
                JointKind::Revolute,
                1,
                2,
                Transform::from_origin(Vector3::new(0.0, 0.05, 0.3), rpy(0.1, 0.0, 0.2)),
                Vector3::y(),
            ),
            joint(
                "tool_joint",
                JointKind::Fixed,
                2,
                3,
                Transform::from_origin(Vector3::new(0.4, 0.0, 0.02), rpy(0.5, -0.3, 1.1)),
                Vector3::x(),
            ),
        ],
    }
}

fn random_state(r: &mut impl Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    ((0..n).map(|_| r.random_range(-3.0..3.0)).collect(), (0..n).map(|_| r.random_range(-2.0..2.0)).collect())
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    d / b.iter().map(|y| y.abs()).fold(1e-300, f64::max)
}

fn bits(m: &Model) -> String {
    // Debug prints −0.0 and every digit: equal strings are equal bits.
    format!("{m:?}")
}

#[test]
fn a_payload_at_the_end_of_the_paper_arm_changes_g_and_m_by_the_closed_form() {
    let (p, tree) = paper();
    let mass = 2.0;
    // A point mass at the tip of link 2 (link 2's frame is at joint 2, its x axis along the link).
    let payload = Inertia::from_com(mass, Vector3::new(p.l2, 0.0, 0.0), Matrix3::zeros());
    let nominal = paper_model(&p, &tree);
    let actual = paper_model(&p, &tree.changed(&[(2, LinkChange::Payload(payload))]).expect("changed"));
    let mut r = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let (q, dq) = random_state(&mut r, 2);
        let (m0, _, g0) = terms(&nominal, &q, &dq);
        let (m1, _, g1) = terms(&actual, &q, &dq);
        let (c1, c12, c2) = (q[0].cos(), (q[0] + q[1]).cos(), q[1].cos());
        // The potential m g y with y = l1 sin q1 + l2 sin(q1 + q2): G grows by m g times the lever arm.
        let dg = [mass * p.g * (p.l1 * c1 + p.l2 * c12), mass * p.g * p.l2 * c12];
        let got = [g1[0] - g0[0], g1[1] - g0[1]];
        assert!(rel(&got, &dg) < 1e-12, "ΔG {got:?} vs {dg:?} at {q:?}");
        let (l1, l2) = (p.l1, p.l2);
        let dm = [
            mass * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2),
            mass * (l2 * l2 + l1 * l2 * c2),
            mass * (l2 * l2 + l1 * l2 * c2),
            mass * l2 * l2,
        ];
        let got = [m1[(0, 0)] - m0[(0, 0)], m1[(0, 1)] - m0[(0, 1)], m1[(1, 0)] - m0[(1, 0)], m1[(1, 1)] - m0[(1, 1)]];
        assert!(rel(&got, &dm) < 1e-12, "ΔM {got:?} vs {dm:?} at {q:?}");
    }
}

#[test]
fn a_mass_scale_on_every_link_scales_m_cq_and_g() {
    for tree in [paper().1, tool_arm()] {
        let g = Vector3::new(0.3, -1.0, -9.81);
        let nominal = Model::from_tree(&tree, &[]).expect("valid").with_gravity(g);
        let scaled = |f: f64| {
            let all: Vec<(usize, LinkChange)> = (0..tree.links.len())
                .filter(|&k| tree.links[k].inertia.is_some())
                .map(|k| (k, LinkChange::MassScale(f)))
                .collect();
            Model::from_tree(&tree.changed(&all).expect("changed"), &[]).expect("valid").with_gravity(g)
        };
        let (two, odd) = (scaled(2.0), scaled(1.37));
        let mut r = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..20 {
            let (q, dq) = random_state(&mut r, nominal.dof());
            let (m, cq, gq) = terms(&nominal, &q, &dq);
            // A power of two scales every product and sum exactly: the bits are 2× the nominal's.
            let (m2, cq2, g2) = terms(&two, &q, &dq);
            assert_eq!(m2, &m * 2.0);
            assert_eq!(cq2, cq.iter().map(|x| 2.0 * x).collect::<Vec<_>>());
            assert_eq!(g2, gq.iter().map(|x| 2.0 * x).collect::<Vec<_>>());
            let (m3, cq3, g3) = terms(&odd, &q, &dq);
            let f = |v: &[f64]| v.iter().map(|x| 1.37 * x).collect::<Vec<_>>();
            assert!(rel(m3.as_slice(), f(m.as_slice()).as_slice()) < 1e-14);
            // C q̇ sums terms of both signs (world-frame recursions since the faster dynamics): relative to its size,
            // its rounding is larger than M's and G's.
            assert!(rel(&cq3, &f(&cq)) < 1e-10, "{cq3:?} vs {cq:?}");
            assert!(rel(&g3, &f(&gq)) < 1e-14);
        }
    }
}

#[test]
fn an_inertia_scale_changes_the_rotational_inertia_about_the_com_only() {
    let (p, tree) = paper();
    let nominal = paper_model(&p, &tree);
    let f = 3.0;
    let changed = tree.changed(&[(1, LinkChange::InertiaScale(f)), (2, LinkChange::InertiaScale(f))]).expect("ok");
    let actual = paper_model(&p, &changed);
    // The paper arm's J₁, J₂ are about the centres of mass: the same as the arm with J scaled.
    let by_hand = paper_model(&p, &paper_arm_tree(&TwoLinkParams { j1: p.j1 * f, j2: p.j2 * f, ..p }));
    for (a, b) in actual.bodies.iter().zip(&nominal.bodies) {
        assert_eq!((a.inertia.m.to_bits(), a.inertia.h), (b.inertia.m.to_bits(), b.inertia.h), "mass, COM kept");
    }
    let mut r = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let (q, dq) = random_state(&mut r, 2);
        let (m0, _, g0) = terms(&nominal, &q, &dq);
        let (m1, _, g1) = terms(&actual, &q, &dq);
        let (m2, _, _) = terms(&by_hand, &q, &dq);
        assert_eq!(g1, g0, "gravity depends on mass and COM only");
        assert!(rel(m1.as_slice(), m2.as_slice()) < 1e-14, "{m1} vs {m2}");
        assert!((m1[(1, 1)] - m0[(1, 1)] - (f - 1.0) * p.j2).abs() < 1e-14, "ΔM₂₂ = (f − 1) J₂");
    }
    // On the 3-D arm, a full (non-diagonal) inertia about an offset COM: G unchanged, M changed.
    let tree = tool_arm();
    let nominal = Model::from_tree(&tree, &[]).expect("valid");
    let actual = Model::from_tree(&tree.changed(&[(2, LinkChange::InertiaScale(0.5))]).expect("ok"), &[]).expect("ok");
    let (q, dq) = random_state(&mut r, 2);
    let (m0, _, g0) = terms(&nominal, &q, &dq);
    let (m1, _, g1) = terms(&actual, &q, &dq);
    assert!(rel(&g1, &g0) < 1e-15, "{g1:?} vs {g0:?}");
    assert!(rel(m1.as_slice(), m0.as_slice()) > 1e-3);
}

#[test]
fn factors_of_one_change_no_bit() {
    for tree in [paper().1, tool_arm()] {
        let nominal = Model::from_tree(&tree, &[]).expect("valid");
        let ones: Vec<(usize, LinkChange)> = (1..tree.links.len())
            .flat_map(|k| [(k, LinkChange::MassScale(1.0)), (k, LinkChange::InertiaScale(1.0))])
            .collect();
        let same = Model::from_tree(&tree.changed(&ones).expect("changed"), &[]).expect("valid");
        assert_eq!(bits(&same), bits(&nominal));
        assert_eq!(bits(&Model::from_tree(&tree.changed(&[]).expect("no change"), &[]).expect("ok")), bits(&nominal));
    }
}

#[test]
fn a_payload_at_a_fixed_child_is_moved_into_its_body_exactly() {
    let tree = tool_arm();
    let tool_joint = &tree.joints[2];
    let (c, i_com) =
        (Vector3::new(0.05, -0.02, 0.1), Matrix3::new(0.01, 0.001, 0.0, 0.001, 0.02, 0.002, 0.0, 0.002, 0.015));
    let at_tool = tree.changed(&[(3, LinkChange::Payload(Inertia::from_com(2.0, c, i_com)))]).expect("ok");
    // By hand: the same body in l2's frame (p_l2 = Eᵀ p_tool + r, inertia rotated by Eᵀ · Eᵀᵀ).
    let x = tool_joint.origin;
    let moved = Inertia::from_com(2.0, x.e.tr_mul(&c) + x.r, x.e.transpose() * i_com * x.e);
    let at_l2 = tree.changed(&[(2, LinkChange::Payload(moved))]).expect("ok");
    let (a, b) = (Model::from_tree(&at_tool, &[]).expect("ok"), Model::from_tree(&at_l2, &[]).expect("ok"));
    let nominal = Model::from_tree(&tree, &[]).expect("ok");
    assert!((a.moving_mass() - nominal.moving_mass() - 2.0).abs() < 1e-14);
    let mut r = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..20 {
        let (q, dq) = random_state(&mut r, 2);
        let (ma, ca, ga) = terms(&a, &q, &dq);
        let (mb, cb, gb) = terms(&b, &q, &dq);
        assert!(rel(ma.as_slice(), mb.as_slice()) < 1e-13 && rel(&ca, &cb) < 1e-13 && rel(&ga, &gb) < 1e-13);
        let (m0, _, _) = terms(&nominal, &q, &dq);
        assert!(rel(ma.as_slice(), m0.as_slice()) > 1e-2, "the payload matters");
    }
}

#[test]
fn changes_name_existing_links_with_an_inertial() {
    let mut tree = tool_arm();
    tree.links[3].inertia = None;
    assert_eq!(tree.changed(&[(9, LinkChange::MassScale(2.0))]), Err(ModelError::BadChangeLink(9)));
    let err = tree.changed(&[(3, LinkChange::InertiaScale(2.0))]).expect_err("no inertial");
    assert_eq!(err.to_string(), "link `tool` has no inertial to scale");
    // A payload may go where there is no inertial; a scale listed after it scales the link, not the payload.
    let p = Inertia::from_com(1.0, Vector3::new(0.1, 0.0, 0.0), Matrix3::zeros());
    let both = tree.changed(&[(2, LinkChange::Payload(p)), (2, LinkChange::MassScale(2.0))]).expect("ok");
    let l2 = tree.links[2].inertia.expect("l2");
    assert_eq!(both.links[2].inertia, Some(Inertia { m: l2.m * 2.0, h: l2.h * 2.0, i: l2.i * 2.0 }.add(&p)));
    assert_eq!(tree.changed(&[(3, LinkChange::Payload(p))]).expect("ok").links[3].inertia, Some(p));
}
