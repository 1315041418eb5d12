//! The tools of the `edge_servo` command line built on the ROS runtime ([`crate::ros`]):
//! [`record`] and [`play`] (rosbag2 bags over DDS, as `ros2 bag`), [`launch`] (the cell as five
//! processes, recorded and measured), [`sim_bag`] (the bag `simulate` writes) and [`trace`] (the
//! nodes' timing traces and their analysis).

pub mod launch;
pub mod play;
pub mod record;
pub mod sim_bag;
pub mod trace;
