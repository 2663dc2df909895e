//! The URDF reader: a table of bad URDFs → the message naming the element; the built-in models' joints, limits and
//! masses; the paper's arm as a URDF against the closed-form arm (textbook M₁₁) to 1e-12.

use foftsim_sim::plant::{InertiaModel, Plant, TwoLink, TwoLinkParams};
use foftsim_sim::rigid::{JointKind, Workspace};
use foftsim_urdf::{BUILTIN, builtin, parse};
use nalgebra::{DMatrix, SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const LINK: &str =
    r#"<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>"#;

/// A robot with a base and links a, b (good inertials) and the given joints.
fn robot(joints: &str) -> String {
    format!(
        r#"<robot name="r"><link name="base"/><link name="a">{LINK}</link><link name="b">{LINK}</link>{joints}</robot>"#
    )
}

fn rev(name: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/></joint>"#
    )
}

#[test]
fn bad_urdfs_get_messages_naming_the_element() {
    let good_chain = format!("{}{}", rev("j1", "base", "a"), rev("j2", "a", "b"));
    assert!(parse(&robot(&good_chain)).is_ok());
    let inertia = |attrs: &str| {
        format!(
            r#"<robot name="r"><link name="base"/><link name="a"><inertial><mass value="1"/><inertia {attrs}/></inertial></link>{}</robot>"#,
            rev("j1", "base", "a")
        )
    };
    let cases: Vec<(String, &str)> = vec![
        ("this is not xml <".into(), "not XML:"),
        ("<robot name=\"r\"><link name=\"a\"></robot>".into(), "not XML:"),
        ("<model/>".into(), "the root element is <model> (line 1), a URDF's is <robot>"),
        ("<robot name=\"r\"/>".into(), "<robot name=\"r\"> (line 1) has no <link>"),
        (
            format!(r#"<robot name="r"><link name="base"/><link name="a"/>{}</robot>"#, rev("j1", "base", "a")),
            "<joint name=\"j1\"> (line 1) moves <link name=\"a\"> (line 1), which has no <inertial>",
        ),
        (
            format!(
                r#"<robot name="r"><link name="base"/><link name="a"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>{}</robot>"#,
                rev("j1", "base", "a")
            ),
            "moves <link name=\"a\"> (line 1), which has zero mass",
        ),
        (
            inertia(r#"ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0""#),
            "<link name=\"a\"> (line 1): <inertial> (line 1): <inertia> is zero or not positive definite",
        ),
        (
            inertia(r#"ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1""#),
            "<inertia> is zero or not positive definite (ixx=1, ixy=2",
        ),
        (inertia(r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="-1""#), "<inertia> is zero or not positive definite"),
        (inertia(r#"ixx="1" ixy="0" ixz="0" iyy="1" iyz="0""#), "<inertia> (line 1) lacks the attribute `izz`"),
        (
            inertia(r#"ixx="1" ixy="0" ixz="0" iyy="x" iyz="0" izz="1""#),
            "attribute `iyy` must be a finite number, got \"x\"",
        ),
        (
            robot(&format!("{}{}", rev("j1", "base", "a"), rev("j2", "b", "a"))),
            "link `a` is the child of two joints, `j1` and `j2` (a loop",
        ),
        (robot(&rev("j1", "base", "a")), "several root links (links that are no joint's child): `base`, `b`"),
        (
            robot(&format!("{}{}", rev("j1", "a", "b"), rev("j2", "b", "a"))),
            "links `a`, `b` are not reachable from the root: their joints form a loop",
        ),
        (robot(&rev("j1", "a", "a")), "<joint name=\"j1\"> (line 1): parent and child are the same link `a` (a loop)"),
        (
            robot(&good_chain.replacen("revolute", "ball", 1)),
            "<joint name=\"j1\"> (line 1): unknown joint type \"ball\" (allowed: revolute, continuous, prismatic, fixed)",
        ),
        (robot(&good_chain.replacen("revolute", "floating", 1)), "joint type \"floating\" is not supported"),
        (robot(&good_chain.replacen("0 0 1", "0 0 0", 1)), "<joint name=\"j1\"> (line 1): <axis xyz> has zero length"),
        (robot(&good_chain.replacen("0 0 1", "0 1", 1)), "attribute `xyz` must be three finite numbers"),
        (
            robot(&good_chain.replacen("<child link=\"a\"/>", "<child link=\"nowhere\"/>", 1)),
            "<child link=\"nowhere\"> names no <link>",
        ),
        (
            robot(&good_chain.replacen(
                "<axis",
                "<limit lower=\"1\" upper=\"0\" effort=\"1\" velocity=\"1\"/><axis",
                1,
            )),
            "<joint name=\"j1\"> (line 1): <limit> has lower 1 > upper 0",
        ),
        (
            robot(&format!("{}{}", rev("j1", "base", "a"), rev("j1", "a", "b"))),
            "<joint name=\"j1\"> (line 1): a second joint of this name",
        ),
    ];
    for (text, message) in &cases {
        match parse(text) {
            Ok(_) => panic!("accepted a bad URDF that should fail with {message:?}:\n{text}"),
            Err(e) => {
                assert!(e.to_string().contains(message), "message {:?} should contain {message:?}", e.to_string())
            }
        }
    }
}

#[test]
fn errors_name_the_line() {
    let text = "<robot name=\"r\">\n<link name=\"base\"/>\n<link name=\"a\">\n<inertial><mass value=\"-1\"/>\
                <inertia ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1\"/></inertial></link>\n</robot>";
    let e = parse(text).expect_err("negative mass").to_string();
    assert_eq!(e, "<link name=\"a\"> (line 3): <inertial> (line 4): <mass value> must be ≥ 0, got -1");
}

#[test]
fn built_in_models_expose_joints_limits_and_mass() {
    let expect: [(&str, usize, &[&str], f64); 4] = [
        ("double_pendulum", 2, &["joint1", "joint2"], 0.10159 + 0.26703 + 0.33238),
        (
            "ur5",
            6,
            &[
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint",
            ],
            // Every link's mass in ur5_robot.urdf (base 4, shoulder 3.7, upper arm 8.393, forearm 2.275, wrists 1
            // and 2 1.219 each, wrist 3 0.1879; ee_link, base, tool0 and world are massless frames).
            4.0 + 3.7 + 8.393 + 2.275 + 1.219 * 2.0 + 0.1879,
        ),
        (
            "panda",
            9,
            &[
                "panda_joint1",
                "panda_joint2",
                "panda_joint3",
                "panda_joint4",
                "panda_joint5",
                "panda_joint6",
                "panda_joint7",
                "panda_finger_joint1",
                "panda_finger_joint2",
            ],
            0.629769 + 4.970684 + 0.646926 + 3.228604 + 3.587895 + 1.225946 + 1.666555 + 0.735522 + 0.73 + 0.015 * 2.0,
        ),
        ("paper_arm", 2, &["joint1", "joint2"], 1.6),
    ];
    assert_eq!(BUILTIN.len(), expect.len());
    for (name, n, joints, mass) in expect {
        let urdf = parse(builtin(name).expect("built in")).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(urdf.model.dof(), n, "{name}");
        assert_eq!(urdf.model.joint_names(), joints, "{name}");
        assert!((urdf.total_mass - mass).abs() < 1e-9, "{name}: total mass {} vs {mass}", urdf.total_mass);
        assert_eq!(urdf.actuated().len(), n);
    }
    let panda = parse(builtin("panda").expect("built in")).expect("valid");
    let finger = panda.actuated()[7];
    assert_eq!(
        (finger.kind, finger.limits.lower, finger.limits.upper, finger.limits.effort),
        (JointKind::Prismatic, Some(0.0), Some(0.04), Some(100.0))
    );
    let j4 = panda.actuated()[3];
    assert_eq!((j4.kind, j4.limits.lower, j4.limits.upper), (JointKind::Revolute, Some(-3.0718), Some(-0.0698)));
    // Fixed joints are listed too, in document order; the model merges them.
    assert!(panda.joints.iter().any(|j| j.name == "panda_hand_joint" && j.kind == JointKind::Fixed));
    let locked = panda.model_locked(&[("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.02)]).expect("lockable");
    assert_eq!(locked.dof(), 7);
    assert!(panda.model_locked(&[("panda_hand_joint", 0.0)]).is_err());
    assert!(builtin("nope").is_none());
}

/// The analytic check: the URDF of the paper's arm against the closed form (textbook M₁₁, g = 9.8).
#[test]
fn paper_arm_urdf_matches_the_closed_form_arm() {
    let urdf = parse(builtin("paper_arm").expect("built in")).expect("valid");
    let model = urdf.model.clone().with_gravity(Vector3::new(0.0, 0.0, -9.8));
    let arm = TwoLink::new(TwoLinkParams::default(), InertiaModel::Textbook);
    let mut ws = Workspace::new(&model);
    let mut r = ChaCha8Rng::seed_from_u64(11);
    let mut worst = [0.0f64; 3];
    for _ in 0..500 {
        let mut v = || SVector::<f64, 2>::new(r.random_range(-4.0..4.0), r.random_range(-4.0..4.0));
        let (q, dq, ddq) = (v(), v(), v());
        let (m, cq, g) = arm.terms(&q, &dq);
        let mut mm = DMatrix::zeros(2, 2);
        model.crba(&mut ws, q.as_slice(), &mut mm);
        let mut tau = [0.0; 2];
        model.rnea(&mut ws, q.as_slice(), dq.as_slice(), ddq.as_slice(), &mut tau);
        let mut grav = [0.0; 2];
        model.gravity(&mut ws, q.as_slice(), &mut grav);
        let expected = m * ddq + cq + g;
        worst[0] = worst[0].max((mm - DMatrix::from_column_slice(2, 2, m.as_slice())).amax() / m.amax());
        worst[1] = worst[1].max((SVector::<f64, 2>::from(tau) - expected).amax() / expected.amax());
        worst[2] = worst[2].max((SVector::<f64, 2>::from(grav) - g).amax() / g.amax().max(1e-300));
    }
    println!(
        "paper arm URDF vs closed form, worst relative: M {:.1e}, tau {:.1e}, G {:.1e}",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&w| w < 1e-12), "{worst:?}");
}

/// Never a panic: every prefix of a real URDF, and every one with a byte replaced, is parsed or refused.
#[test]
fn truncated_and_mangled_urdfs_never_panic() {
    let text = builtin("panda").expect("built in");
    let mut refused = 0;
    for k in (0..text.len()).step_by(3).filter(|&k| text.is_char_boundary(k)) {
        refused += usize::from(parse(&text[..k]).is_err());
        let mut bytes = text.as_bytes().to_vec();
        if bytes[k].is_ascii() {
            bytes[k] = b"0-<\" x"[k % 6];
            if let Ok(s) = std::str::from_utf8(&bytes) {
                let _ = parse(s);
            }
        }
    }
    assert!(refused > 1000, "{refused}");
}
