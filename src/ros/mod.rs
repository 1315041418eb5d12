//! The ROS 2 side: command-line arguments ([`args`]), the wire structs of the messages the
//! package speaks ([`msg`]), their CDR encoding ([`cdr`]), their `.msg` definitions with the
//! `ros2msg` schema text and RIHS01 type hash ([`msgdef`], [`interfaces`]), parameters and the
//! node helper: the runtime every node uses. The tools built on it (record, play, launch, ...)
//! are in [`crate::tools`]. Only this module, `crate::tools` and `src/bin` touch `ros2_client`. Units and frames of each
//! message field are those of the ROS message definition (SI, REP 103).

pub mod args;
pub mod cdr;
pub mod convert;
pub mod interfaces;
pub mod msg;
pub mod msgdef;
pub mod parameters;
pub mod raw;
pub mod timing;
pub mod topics;

pub use cdr::CdrError;
pub use interfaces::{msg_text, RosMessage};

pub mod node;
#[cfg(test)]
mod tests;
