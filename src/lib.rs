//! edge_servo

pub mod camera;
pub mod edge;
pub mod image;
pub mod joint_history;
pub mod layout;
pub mod render;
