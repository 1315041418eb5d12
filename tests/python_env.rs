//! The Python side of the interop tests is there: rclpy (ROS 2 Jazzy, Fast DDS) imports from the
//! venv that `scripts/setup-python.sh` makes, with the package's Fast DDS profile loaded.

mod common;

use common::domains::PYTHON_ENV;
use common::python::venv_command;

#[test]
fn rclpy_from_the_venv_creates_a_node_with_the_profile() {
    let out = venv_command(Some(PYTHON_ENV))
        .args([
            "-c",
            "import os, rclpy\n\
             rclpy.init()\n\
             n = rclpy.create_node('edge_servo_env_check')\n\
             print(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])\n\
             n.destroy_node()\n\
             rclpy.shutdown()",
        ])
        .output()
        .expect("scripts/venv-python runs (run scripts/setup-python.sh first)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "rclpy failed:\n{stdout}\n{stderr}");
    assert!(
        stdout.trim_end().ends_with("params/fastdds_rclpy.xml"),
        "{stdout}"
    );
    // Fast DDS reports a bad profile on stdout and goes on with its defaults.
    assert!(!stdout.contains("XMLPARSER"), "{stdout}");
}
