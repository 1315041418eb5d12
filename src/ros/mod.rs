//! The ROS 2 side of edge_servo: the wire structs of the messages the package speaks
//! ([`msg`]), their CDR encoding ([`cdr`]), their `.msg` definitions with the `ros2msg` schema
//! text and RIHS01 type hash ([`msgdef`], [`interfaces`]).
//!
//! Only this module and `src/bin/` touch `ros2_client`. Units and frames of each field are
//! those of the ROS message definition (SI, REP 103); the structs carry no computation.

pub mod cdr;
pub mod interfaces;
pub mod msg;
pub mod msgdef;

pub use cdr::CdrError;
pub use interfaces::{msg_text, RosMessage};

#[cfg(test)]
mod tests;
