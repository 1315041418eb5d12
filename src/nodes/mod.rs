//! The nodes' behaviour as plain state machines: messages and times in, what to publish out.
//! They know no middleware and read no clock (times are the cell's, from the messages' stamps,
//! or come in as arguments), so the node binaries only wire them to DDS, and
//! `edge_servo simulate` drives the very same code.

pub mod edge_extractor;
pub mod impedance_trajectory;
pub mod joint_feedforward;
