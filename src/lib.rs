//! edge_servo

pub mod layout;
