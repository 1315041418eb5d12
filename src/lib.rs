//! edge_servo: camera-guided edge following for industrial robots, with the impedance-based
//! path smoothing of Lange, Frommberger and Hirzinger. The cores (kinematics, robot model,
//! camera, edge extraction, impedance filter, feedforward, ...) never touch the middleware or read
//! a clock; `ros` and `src/bin` wrap them in ROS 2 nodes.

pub mod bag;
pub mod camera;
pub mod cell;
pub mod config;
pub mod edge;
pub mod faults;
pub mod feedforward;
pub mod image;
pub mod impedance;
pub mod joint_history;
pub mod kinematics;
pub mod layout;
pub mod metrics;
pub mod nodes;
pub mod params;
pub mod plot;
pub mod reference;
pub mod render;
pub mod robot;
pub mod ros;
pub mod sim;
pub mod sweep;
pub mod training;
pub mod trajectory;
