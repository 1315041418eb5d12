//! A robot description of any text (`robot_description`, as robot_state_publisher takes it,
//! or the URDF file it names): parsed by urdf-rs, the chain from `base_frame` to `tool0`
//! built and checked, the tool and camera frames and the joint limits read, and the start
//! pose solved, as every node builds its cell. What is accepted must give finite forward
//! kinematics and Jacobians at the start pose; anything else is an error, never a panic.
#![no_main]
use edge_servo::cell::CellConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let s = edge_servo_fuzz::shipped();
    let mut params = s.cell.params.clone();
    params.robot_description = text.to_string();
    let share = edge_servo::cell::source_share_dir();
    let Ok(cell) = CellConfig::from_params(&params, &share) else {
        return;
    };
    let q = cell.start;
    assert!(q.iter().all(|v| v.is_finite()), "start {q:?}");
    for name in [&params.tool_frame, &params.camera_frame] {
        let frame = cell.model.frame(name).expect("the frame was checked");
        let pose = cell.model.fk_to(frame, &q);
        assert!(
            pose.translation.vector.iter().all(|v| v.is_finite()),
            "{name} at {pose:?}"
        );
        let jac = cell.model.jacobian(frame, &q);
        assert!(
            jac.iter().all(|v| v.is_finite()),
            "Jacobian of {name}: {jac}"
        );
    }
});
