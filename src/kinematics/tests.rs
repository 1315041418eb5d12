use super::*;
use approx::assert_relative_eq;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::FRAC_1_SQRT_2;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/kr6r900sixx.urdf");

fn model(tip: &str) -> ArmModel {
    ArmModel::from_urdf_file(URDF, "base_link", tip).unwrap()
}

fn solver(frame: &str) -> IkSolver {
    IkSolver::new(model("tool0"), OpwParameters::kr6r900sixx(), frame).unwrap()
}

fn assert_quat(q: &UnitQuaternion<f64>, xyzw: [f64; 4], eps: f64) {
    let c = q.coords; // x, y, z, w
    let same = (0..4).all(|i| (c[i] - xyzw[i]).abs() < eps);
    let opposite = (0..4).all(|i| (c[i] + xyzw[i]).abs() < eps);
    assert!(same || opposite, "quaternion {c:?} is not {xyzw:?}");
}

fn random_q(rng: &mut ChaCha8Rng, model: &ArmModel) -> JointVector {
    JointVector::from_fn(|i, _| {
        let j = &model.joints()[i];
        rng.random_range(j.lower..j.upper)
    })
}

#[test]
fn check_values_from_the_issue() {
    let m = model("tool0");
    let p = m.fk(&JointVector::zeros());
    assert_relative_eq!(
        p.translation.vector,
        Vector3::new(0.980, 0.0, 0.435),
        epsilon = 1e-9
    );
    assert_quat(&p.rotation, [0.0, FRAC_1_SQRT_2, 0.0, FRAC_1_SQRT_2], 1e-12);

    let p = m.fk(&JointVector::repeat(0.2));
    assert_relative_eq!(
        p.translation.vector,
        Vector3::new(0.9182398, -0.1893582, 0.1334073),
        epsilon = 1e-7
    );
    assert_quat(
        &p.rotation,
        [-0.0772877, 0.8800705, -0.1541612, 0.4424216],
        1e-7,
    );
}

#[test]
fn frames_of_the_chain() {
    let m = model("tool0");
    for name in [
        "base_link",
        "base",
        "link_3",
        "flange",
        "tool0",
        "tcp",
        "camera_optical_frame",
    ] {
        m.frame(name).unwrap();
    }
    assert_eq!(
        m.joint_names(),
        ["joint_a1", "joint_a2", "joint_a3", "joint_a4", "joint_a5", "joint_a6"]
    );
    let err = m.frame("nozzle").unwrap_err();
    assert!(
        err.to_string().contains("nozzle") && err.to_string().contains("tool0"),
        "{err}"
    );

    // The TCP is 0.25 m along tool0 z; the camera looks at the point below the TCP.
    let q = JointVector::repeat(0.3);
    let tool0 = m.fk(&q);
    let tcp = m.fk_to(m.frame("tcp").unwrap(), &q);
    assert_relative_eq!(
        tcp.translation.vector,
        tool0.translation.vector + tool0.rotation * Vector3::new(0.0, 0.0, 0.25),
        epsilon = 1e-12
    );
    let cam = m.fk_to(m.frame("camera_optical_frame").unwrap(), &q);
    let aim = tool0.translation.vector + tool0.rotation * Vector3::new(0.0, 0.0, 0.255);
    let to_aim = (aim - cam.translation.vector).normalize();
    let optical_z = cam.rotation * Vector3::z();
    assert!(
        to_aim.dot(&optical_z) > 1.0 - 1e-6,
        "camera does not look at the tool point"
    );
    assert_relative_eq!(
        (aim - cam.translation.vector).norm(),
        0.6033,
        epsilon = 1e-3
    );
}

#[test]
fn jacobian_matches_finite_differences() {
    let m = model("tool0");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for frame in ["tcp", "camera_optical_frame", "link_3"] {
        let f = m.frame(frame).unwrap();
        for _ in 0..50 {
            let q = random_q(&mut rng, &m);
            let jac = m.jacobian(f, &q);
            let h = 1e-6;
            for i in 0..6 {
                let mut qp = q;
                qp[i] += h;
                let mut qm = q;
                qm[i] -= h;
                let (pp, pm) = (m.fk_to(f, &qp), m.fk_to(f, &qm));
                let v = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
                let w = (pp.rotation * pm.rotation.inverse()).scaled_axis() / (2.0 * h);
                assert_relative_eq!(jac.fixed_view::<3, 1>(0, i).into_owned(), v, epsilon = 1e-6);
                assert_relative_eq!(jac.fixed_view::<3, 1>(3, i).into_owned(), w, epsilon = 1e-6);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]
    #[test]
    fn opw_forward_matches_urdf(q in prop::array::uniform6(-3.0f64..3.0)) {
        let ik = solver("tool0");
        let q = JointVector::from_row_slice(&q);
        let m = ik.model();
        let flange = m.fk(&q) * m.wrist_offset(m.tip()).unwrap().inverse();
        let err = pose_error(&(flange * ik.flange_to_end()), &ik.opw.forward(&q));
        prop_assert!(err.norm() < 1e-9, "error {}", err.norm());
    }
}

#[test]
fn fk_of_ik_is_the_pose_over_random_reachable_poses() {
    let ik = solver("tcp");
    let m = ik.model().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut solved = 0;
    for _ in 0..5000 {
        let q = random_q(&mut rng, &m);
        let target = ik.fk(&q);
        let seed = random_q(&mut rng, &m);
        let sol = ik.solve_nearest(&target, &seed).unwrap_or_else(|e| {
            panic!("no IK for a pose made from q = {q:?}: {e}");
        });
        assert!(m.within_limits(&sol));
        let err = pose_error(&target, &ik.fk(&sol));
        assert!(
            err.fixed_rows::<3>(0).norm() < 1e-6,
            "position error {err:?}"
        );
        assert!(err.fixed_rows::<3>(3).norm() < 1e-6, "angle error {err:?}");
        // Seeded with the generating configuration, the nearest solution is that one.
        let back = ik.solve_nearest(&target, &q).unwrap();
        if q[4].sin().abs() > 1e-3 {
            assert!((back - q).amax() < 1e-6, "q = {q:?} came back as {back:?}");
        }
        solved += 1;
    }
    assert_eq!(solved, 5000);
}

#[test]
fn solve_follows_a_smooth_path_without_jumps() {
    let ik = solver("tcp");
    let dt = 0.012;
    // A joint path crossing the wrist singularity (a5 through 0) with a4 and a6 moving.
    let path = |t: f64| {
        JointVector::new(
            0.3 * t,
            -1.2 + 0.2 * t,
            1.0,
            0.4 + 0.3 * t,
            0.3 - 0.6 * t,
            1.0 - 0.5 * t,
        )
    };
    let mut prev = path(0.0);
    for k in 1..=100 {
        let t = k as f64 / 100.0;
        let want = path(t);
        let q = ik
            .solve(&ik.fk(&want), &prev, dt)
            .unwrap_or_else(|e| panic!("step {k}: {e}"));
        if want[4].abs() < 1e-9 {
            // At the singular wrist only a4 + a6 is defined; a4 stays where it was.
            assert!(
                (q[3] - prev[3]).abs() < 1e-9,
                "step {k}: a4 moved at the singularity"
            );
            assert!(
                ((q[3] + q[5]) - (want[3] + want[5])).abs() < 1e-6,
                "step {k}: {q:?}"
            );
        } else {
            assert!(
                (q - want).amax() < 1e-6,
                "step {k}: {q:?} instead of {want:?}"
            );
        }
        prev = q;
    }
}

#[test]
fn a_cartesian_path_past_the_singular_wrist_stays_continuous() {
    // The tool direction sweeps past the forearm axis at 0.2 mrad: the exact answer flips a4 by
    // pi within a millisecond. The solver must stay within the velocity limits and near the path.
    let ik = solver("tool0");
    let m = ik.model();
    let dt = 0.012;
    let joints_at = |t: f64| {
        let dir = Vector3::new(2e-4, 0.4 * (t - 0.5), 1.0).normalize();
        let t4 = dir.y.atan2(dir.x);
        let t5 = dir.z.acos();
        ik.opw.joint_angles(&[0.0, 0.2, 0.3, t4, t5, -t4])
    };
    let pose_at = |t: f64| ik.fk(&joints_at(t));
    let mut prev = joints_at(0.0);
    let (mut worst_pos, mut worst_angle): (f64, f64) = (0.0, 0.0);
    let mut damped = 0;
    for k in 1..=200 {
        let target = pose_at(k as f64 / 200.0);
        let exact = ik.solve_nearest(&target, &prev).unwrap();
        if (exact[3] - prev[3]).abs() > m.joints()[3].max_velocity * dt {
            damped += 1;
        }
        let q = ik
            .solve(&target, &prev, dt)
            .unwrap_or_else(|e| panic!("step {k}: {e}"));
        for i in 0..6 {
            let step = (q[i] - prev[i]).abs();
            let max = m.joints()[i].max_velocity * dt * (1.0 + 1e-9);
            assert!(step <= max, "step {k} joint {i}: {step}");
        }
        let err = pose_error(&target, &ik.fk(&q));
        worst_pos = worst_pos.max(err.fixed_rows::<3>(0).norm());
        worst_angle = worst_angle.max(err.fixed_rows::<3>(3).norm());
        prev = q;
    }
    assert!(damped > 0, "the path never needed the damped step");
    assert!(
        worst_pos < 1e-4 && worst_angle < 2e-3,
        "errors {worst_pos} m, {worst_angle} rad"
    );
    // Away from the singularity the answer is exact again.
    assert!(pose_error(&pose_at(1.0), &ik.fk(&prev)).norm() < 1e-6);
}

#[test]
fn near_singular_fast_turn_is_damped_not_jumped() {
    // Close to a5 = 0 a small change of the tool direction across the forearm axis needs a4 to
    // turn by about pi. The exact answer is too fast; the damped step keeps within limits.
    let ik = solver("tool0");
    let m = ik.model();
    let dt = 0.012;
    let q0 = JointVector::new(0.0, -1.0, 1.0, 0.0, 1e-3, 0.0);
    let q1 = JointVector::new(0.0, -1.0, 1.0, PI / 2.0, 1e-3, -PI / 2.0);
    let target = ik.fk(&q1);
    let exact = ik.solve_nearest(&target, &q0).unwrap();
    assert!((exact[3] - q0[3]).abs() > m.joints()[3].max_velocity * dt);
    let q = ik.solve(&target, &q0, dt).unwrap();
    for i in 0..6 {
        assert!((q[i] - q0[i]).abs() <= m.joints()[i].max_velocity * dt * (1.0 + 1e-9));
    }
    let err = pose_error(&target, &ik.fk(&q));
    assert!(err.fixed_rows::<3>(0).norm() < 1e-4 && err.fixed_rows::<3>(3).norm() < 2e-3);
}

#[test]
fn ik_errors() {
    let ik = solver("tcp");
    let q = JointVector::new(0.0, -1.2, 1.2, 0.0, 1.0, 0.0);
    let good = ik.fk(&q);

    let far = Isometry3::from_parts(Translation3::new(3.0, 0.0, 0.5), good.rotation);
    assert!(matches!(
        ik.solve_nearest(&far, &q),
        Err(IkError::Unreachable { .. })
    ));

    let nan = Isometry3::from_parts(Translation3::new(f64::NAN, 0.0, 0.5), good.rotation);
    assert_eq!(ik.solve_nearest(&nan, &q), Err(IkError::NotFinite));

    // With a1 limited to +-0.5 rad, a pose made at a1 = 1.0 has no solution inside the limits.
    let xml = std::fs::read_to_string(URDF).unwrap().replace(
        r#"lower="-2.9671" upper="2.9671""#,
        r#"lower="-0.5" upper="0.5""#,
    );
    let narrow = ArmModel::from_urdf_str(&xml, "narrow.urdf", "base_link", "tool0").unwrap();
    let narrow = IkSolver::new(narrow, OpwParameters::kr6r900sixx(), "tcp").unwrap();
    let beyond = ik.fk(&JointVector::new(1.0, -1.2, 1.2, 0.0, 1.0, 0.0));
    match narrow.solve_nearest(&beyond, &q) {
        Err(IkError::OutOfLimit { joint, min, .. }) => {
            assert_eq!(joint, "joint_a1");
            assert_eq!(min, -0.5);
        }
        other => panic!("expected OutOfLimit, got {other:?}"),
    }

    // A 5 cm jump in one 12 ms cycle is far beyond the joint speeds.
    let jump = Isometry3::from_parts(
        Translation3::from(good.translation.vector + Vector3::new(0.0, 0.3, 0.0)),
        good.rotation,
    );
    match ik.solve(&jump, &q, 0.012) {
        Err(IkError::TooFast { step, max_step, .. }) => assert!(step > max_step),
        other => panic!("expected TooFast, got {other:?}"),
    }
    assert!(ik.solve(&jump, &q, 1.0).is_ok());
}

const GOOD_JOINT: &str = r#"<joint name="j1" type="revolute"><origin xyz="0 0 0.4" rpy="0 0 0"/>
 <parent link="base_link"/><child link="l1"/><axis xyz="0 0 1"/>
 <limit lower="-1" upper="1" effort="0" velocity="1"/></joint>"#;

fn urdf_with(joint: &str) -> String {
    format!(r#"<robot name="r"><link name="base_link"/><link name="l1"/>{joint}</robot>"#)
}

fn error_of(xml: &str, tip: &str) -> String {
    ArmModel::from_urdf_str(xml, "test.urdf", "base_link", tip)
        .map(|_| ())
        .unwrap_err()
        .to_string()
}

#[test]
fn urdf_errors_name_file_joint_and_field() {
    let e = error_of(
        &urdf_with(&GOOD_JOINT.replace("lower=\"-1\"", "lower=\"2\"")),
        "l1",
    );
    assert!(
        e.contains("test.urdf") && e.contains("j1") && e.contains("lower"),
        "{e}"
    );

    let e = error_of(
        &urdf_with(&GOOD_JOINT.replace("velocity=\"1\"", "velocity=\"0\"")),
        "l1",
    );
    assert!(e.contains("j1") && e.contains("limit.velocity"), "{e}");

    let e = error_of(
        &urdf_with(&GOOD_JOINT.replace("xyz=\"0 0 1\"", "xyz=\"0 0 0\"")),
        "l1",
    );
    assert!(e.contains("axis"), "{e}");

    let e = error_of(&urdf_with(&GOOD_JOINT.replace("0 0 0.4", "0 0 nan")), "l1");
    assert!(e.contains("origin.xyz[2]"), "{e}");

    for kind in ["floating", "planar", "spherical", "prismatic", "continuous"] {
        let e = error_of(&urdf_with(&GOOD_JOINT.replace("revolute", kind)), "l1");
        assert!(e.contains("j1") && e.contains(kind), "{kind}: {e}");
    }

    let mimic = GOOD_JOINT.replace("</joint>", r#"<mimic joint="j0"/></joint>"#);
    let e = error_of(&urdf_with(&mimic), "l1");
    assert!(e.contains("mimic") && e.contains("j1"), "{e}");

    // Only one revolute joint where six are expected.
    let e = error_of(&urdf_with(GOOD_JOINT), "l1");
    assert!(
        e.contains("1 revolute joints") && e.contains("6 expected"),
        "{e}"
    );

    let e = error_of(&urdf_with(GOOD_JOINT), "nowhere");
    assert!(e.contains("no chain") && e.contains("nowhere"), "{e}");

    let e = error_of(
        &urdf_with(&GOOD_JOINT.replace("child link=\"l1\"", "child link=\"l9\"")),
        "l1",
    );
    assert!(e.contains("child") && e.contains("l9"), "{e}");

    let two_roots =
        r#"<robot name="r"><link name="base_link"/><link name="l1"/><link name="x"/></robot>"#;
    let e = error_of(two_roots, "l1");
    assert!(e.contains("one tree"), "{e}");

    let two_parents = format!(
        "{GOOD_JOINT}{}",
        GOOD_JOINT.replace("name=\"j1\"", "name=\"j2\"")
    );
    let e = error_of(&urdf_with(&two_parents), "l1");
    assert!(
        e.contains("j1") && e.contains("j2") && e.contains("tree"),
        "{e}"
    );

    let cycle = r#"<robot name="r"><link name="base_link"/><link name="a"/><link name="b"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"#;
    let e = error_of(cycle, "a");
    assert!(e.contains("cycle"), "{e}");

    let e = error_of("<robot name=\"r\"><link name=", "l1");
    assert!(e.contains("cannot read"), "{e}");

    // urdf-rs's XML printer panics on a name with an empty prefix under a default namespace
    // (found by the `urdf` fuzz target): an error of this document, not a panic of the caller.
    let e = error_of(
        r#"<robot name="r" xmlns="http://www.ros.org" :extra="1"><link name="base_link"/></robot>"#,
        "l1",
    );
    assert!(
        e.contains("test.urdf: cannot read the URDF: the URDF parser (urdf-rs) failed on it: No namespace prefix bound"),
        "{e}"
    );

    let e = ArmModel::from_urdf_file("/nonexistent.urdf", "base_link", "tool0").unwrap_err();
    assert!(e.to_string().contains("/nonexistent.urdf"), "{e}");
}

#[test]
fn opw_parameters_that_do_not_match_the_urdf_are_refused() {
    let mut opw = OpwParameters::kr6r900sixx();
    opw.c2 = 0.5;
    let e = IkSolver::new(model("tool0"), opw, "tool0").unwrap_err();
    assert!(matches!(e, KinematicsError::OpwMismatch { .. }), "{e}");
    let e = IkSolver::new(model("tool0"), OpwParameters::kr6r900sixx(), "link_3").unwrap_err();
    assert!(matches!(e, KinematicsError::NotAfterWrist { .. }), "{e}");
}
