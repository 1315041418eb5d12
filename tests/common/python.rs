//! The venv's Python (ROS 2 Jazzy's rclpy, the bag readers), one way for every test:
//! `scripts/venv-python`, which `scripts/setup-python.sh` makes work.

use std::process::Command;

use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// `scripts/venv-python` on `domain` (loopback only) if given.
pub fn venv_command(domain: Option<u16>) -> Command {
    let mut c = Command::new(format!("{ROOT}/scripts/venv-python"));
    if let Some(d) = domain {
        c.env("ROS_DOMAIN_ID", d.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    }
    c
}

/// Runs `args` in the venv's Python; its stdout, or a panic with all of its output.
pub fn venv_output(domain: Option<u16>, args: &[&str]) -> String {
    let out = venv_command(domain)
        .args(args)
        .output()
        .expect("scripts/venv-python runs (scripts/setup-python.sh makes the venv)");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{args:?} failed:\n{stdout}\n{stderr}");
    stdout
}

/// Runs `tests/python/<script>` with `args`; the JSON of its last line of output.
pub fn venv_python(script: &str, args: &[&str], domain: Option<u16>) -> Value {
    let path = format!("{ROOT}/tests/python/{script}");
    let mut all = vec![path.as_str()];
    all.extend_from_slice(args);
    let stdout = venv_output(domain, &all);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{script} {args:?} printed {line:?}: {e}"))
}

/// `program args...` in a shell that has sourced `<install>/setup.bash` (a colcon install),
/// from `/` (outside the repository), without EDGE_SERVO_SHARE, on `domain` and the loopback
/// interface: as a user's terminal runs it.
pub fn sourced(install: &std::path::Path, domain: u16, program: &str) -> Command {
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg(r#"source "$0/setup.bash" && exec "$@""#)
        .arg(install)
        .arg(program);
    as_a_terminal(&mut cmd, domain);
    cmd
}

/// From `/` (outside the repository), without EDGE_SERVO_SHARE, on `domain` and the loopback
/// interface, stdin closed.
fn as_a_terminal(cmd: &mut Command, domain: u16) {
    cmd.current_dir("/")
        .env_remove("EDGE_SERVO_SHARE")
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(std::process::Stdio::null());
}

/// The real `ros2` command line (the venv's, from the vendored ros2cli and launch) in a shell
/// that has sourced `scripts/ros-env.sh` and then `<install>/setup.bash`, from `/`, on `domain`
/// and the loopback interface: what a user's terminal runs after
/// `source scripts/ros-env.sh && source install/setup.bash`.
pub fn ros2(install: &std::path::Path, domain: u16) -> Command {
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg(r#"source "$0/scripts/ros-env.sh" && source "$1/setup.bash" && shift && exec ros2 "$@""#)
        .arg(ROOT)
        .arg(install);
    as_a_terminal(&mut cmd, domain);
    cmd
}

/// Runs `tests/python/<script>` with `args` in the venv's Python with the colcon install
/// sourced ([`sourced`]); the JSON of its last line of output.
pub fn sourced_python(
    install: &std::path::Path,
    domain: u16,
    script: &str,
    args: &[&str],
) -> Value {
    let out = sourced(install, domain, &format!("{ROOT}/scripts/venv-python"))
        .arg(format!("{ROOT}/tests/python/{script}"))
        .args(args)
        .output()
        .expect("bash and scripts/venv-python run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{script} {args:?} failed:\n{stdout}\n{stderr}"
    );
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{script} output {line:?}: {e}\n{stderr}"))
}
