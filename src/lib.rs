//! edge_servo

pub mod camera;
pub mod joint_history;
pub mod layout;
