//! The ROS 2 side: command-line arguments, message structs, parameters and the node helper.
//! Only this module and `src/bin` touch `ros2_client`.

pub mod args;
pub mod parameters;
