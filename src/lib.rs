//! edge_servo: camera-guided edge following for industrial robots, with the impedance-based
//! path smoothing of Lange, Frommberger and Hirzinger.
//!
//! The modules, by layer:
//!
//! - **cores**, no middleware and no clock (times come in as arguments): [`kinematics`] (URDF
//!   chain, FK, Jacobian, IK), [`robot`] (the simulated robot), [`reference`] (the programmed
//!   motion x_r), [`metrics`];
//! - **sensing**: [`layout`] (the work piece and its edge), [`camera`], [`render`], [`image`],
//!   [`edge`] (sub-pixel extraction and the sensed path), [`joint_history`];
//! - **control**: [`impedance`] (sections 3.1 to 3.3 of the paper), [`trajectory`] (the
//!   desired path and joint trajectory every cycle), [`feedforward`] (eq. 1), [`training`]
//!   (learning its gains);
//! - **nodes**: [`nodes`], each node's behaviour as a plain state machine, and [`sim`], which
//!   drives the same state machines as a deterministic discrete-event cell, with [`faults`];
//!   [`sweep`] and [`tune`] run it over filter settings;
//! - **config**: [`params`] (ROS parameter files and overrides), [`config`] (each node's
//!   parameters), [`cell`] (the robot model, limits and reference built from them);
//! - **bag**: [`bag`], rosbag2 on MCAP (write, read, info, repair);
//! - **ros**: [`ros`], the ROS 2 runtime (node helper, `--ros-args`, parameter services, wire
//!   messages, CDR, topics and QoS);
//! - **tools**: [`tools`], record, play, launch, the simulation's bag and timing traces, as the
//!   `edge_servo` command line uses them; [`plot`], the figures.
//!
//! Features: `ros` (DDS, the wire messages, bags, the nodes' runtime and the tools), `cli`
//! (the command line's arguments, progress bars and plots) and `ruckig` (the peer the filter is
//! compared with, [`ruckig_tracking`]; a C++20 compiler at build time), all on by default. Without them
//! (`default-features = false`) the crate is the pure cores, nodes and simulation; `ros` keeps
//! only [`ros::topics`]' names.

#[cfg(feature = "ros")]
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
#[cfg(feature = "cli")]
pub mod plot;
pub mod reference;
pub mod render;
pub mod robot;
pub mod ros;
#[cfg(feature = "ruckig")]
pub mod ruckig_tracking;
pub mod sim;
pub mod sweep;
#[cfg(feature = "ros")]
pub mod tools;
pub mod training;
pub mod trajectory;
pub mod tune;
