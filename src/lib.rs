//! edge_servo: camera-guided edge following for industrial robots, with the impedance-based
//! path smoothing of Lange, Frommberger and Hirzinger. The cores (kinematics, robot model,
//! feedforward, ...) never touch the middleware or read a clock; `ros` and `src/bin` wrap them in
//! ROS 2 nodes.

pub mod bag;
pub mod cell;
pub mod feedforward;
pub mod impedance;
pub mod kinematics;
pub mod params;
pub mod reference;
pub mod robot;
pub mod ros;
pub mod training;
pub mod trajectory;
