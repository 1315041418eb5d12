//! Faults to inject into the cell, deterministically in `edge_servo simulate --faults SPEC` and
//! (stalls only) live in `edge_servo launch --faults SPEC`: stalls of a node, lost and late
//! messages.
//!
//! A spec is a comma-separated list of:
//!
//! - `stall:NODE@T+D`: NODE handles nothing from T to T + D after the cell's first joint state
//!   (`simulate`'s time 0), as a SIGSTOP would do it; what arrives meanwhile queues up to its
//!   topic's DDS history depth. T and D take `s` or `ms` (`stall:impedance_trajectory@2s+150ms`).
//!   `sim_joint_state` stalled is the world paused (the cell's clock stops with it).
//! - `loss:TOPIC=P%`: each message of TOPIC is lost on its way to a subscriber with probability P.
//! - `late:TOPIC=D` or `late:TOPIC=D/P%`: messages of TOPIC arrive D later (each with probability
//!   P, default all).
//! - `seed=N`: the seed of the random choices (default 1).
//!
//! TOPIC is a cell topic's name or its last part: `joint_states`, `image_raw` (or `image`),
//! `camera_info`, `edge`, `desired_trajectory` (or `trajectory`), `commands`.
//!
//! ```
//! use edge_servo::faults::{FaultPlan, Topic};
//! let plan: FaultPlan = "stall:impedance_trajectory@2s+150ms,loss:image=10%".parse().unwrap();
//! assert_eq!(plan.stalls[0].node, "impedance_trajectory");
//! assert!((plan.stalls[0].duration - 0.15).abs() < 1e-12);
//! assert_eq!(plan.loss_of(Topic::Image), 0.1);
//! assert!("stall:camera@1s+1s".parse::<FaultPlan>().unwrap_err().to_string().contains("camera"));
//! ```

use std::str::FromStr;

use serde::Serialize;

/// The nodes of the cell, which a stall can name.
pub use crate::nodes::NODES;

/// A malformed fault spec.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fault `{item}`: {reason} (see `edge_servo simulate --help`)")]
pub struct FaultError {
    /// The comma-separated item of the spec at fault (its first 80 characters).
    pub item: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The topics faults can act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Topic {
    /// `/joint_states`: the robot's joint states.
    JointStates,
    /// `/camera/image_raw`: the camera's images.
    Image,
    /// `/camera/camera_info`: the camera's calibration.
    CameraInfo,
    /// `/edge_servo/edge`: the edge observed in each image.
    Edge,
    /// `/edge_servo/desired_trajectory`: the desired trajectory along the edge.
    Trajectory,
    /// `/forward_position_controller/commands`: the joint position commands.
    Commands,
}

impl Topic {
    /// Every topic faults can act on.
    pub const ALL: [Topic; 6] = [
        Topic::JointStates,
        Topic::Image,
        Topic::CameraInfo,
        Topic::Edge,
        Topic::Trajectory,
        Topic::Commands,
    ];

    /// The ROS topic.
    pub fn name(self) -> &'static str {
        use crate::ros::topics;
        match self {
            Topic::JointStates => topics::JOINT_STATES,
            Topic::Image => topics::IMAGE,
            Topic::CameraInfo => topics::CAMERA_INFO,
            Topic::Edge => topics::EDGE,
            Topic::Trajectory => topics::DESIRED_TRAJECTORY,
            Topic::Commands => topics::COMMANDS,
        }
    }

    /// Messages a subscriber keeps while it does not take them (the DDS history depth).
    pub fn depth(self) -> usize {
        match self {
            Topic::Image | Topic::CameraInfo => 5,
            _ => 10,
        }
    }

    fn parse(text: &str) -> Option<Topic> {
        let short = text.rsplit('/').next().unwrap_or(text);
        Some(match short {
            "joint_states" => Topic::JointStates,
            "image_raw" | "image" => Topic::Image,
            "camera_info" => Topic::CameraInfo,
            "edge" => Topic::Edge,
            "desired_trajectory" | "trajectory" => Topic::Trajectory,
            "commands" => Topic::Commands,
            _ => return None,
        })
    }
}

/// A node handling nothing for a while.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stall {
    /// The stalled node, one of [`NODES`].
    pub node: String,
    /// After the cell's first joint state [s].
    pub at: f64,
    /// How long the node handles nothing [s].
    pub duration: f64,
}

/// Late messages on a topic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Late {
    /// The topic whose messages arrive late.
    pub topic: Topic,
    /// How much later they arrive [s].
    pub delay: f64,
    /// Probability that a message is late, from 0 to 1.
    pub probability: f64,
}

/// What to inject.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultPlan {
    /// Stalls of nodes, in the order of the spec.
    pub stalls: Vec<Stall>,
    /// (topic, probability)
    pub losses: Vec<(Topic, f64)>,
    /// Late messages, in the order of the spec.
    pub late: Vec<Late>,
    /// Seed of the random choices of losses and late messages (default 1).
    pub seed: u64,
}

impl Default for FaultPlan {
    fn default() -> Self {
        FaultPlan {
            stalls: Vec::new(),
            losses: Vec::new(),
            late: Vec::new(),
            seed: 1,
        }
    }
}

impl FaultPlan {
    /// No fault at all.
    pub fn is_empty(&self) -> bool {
        self.stalls.is_empty() && self.losses.is_empty() && self.late.is_empty()
    }

    /// The probability that a message of `topic` is lost.
    pub fn loss_of(&self, topic: Topic) -> f64 {
        self.losses
            .iter()
            .filter(|(t, _)| *t == topic)
            .map(|(_, p)| *p)
            .fold(0.0, f64::max)
    }

    /// The stalls of `node`.
    pub fn stalls_of<'a>(&'a self, node: &'a str) -> impl Iterator<Item = &'a Stall> + 'a {
        self.stalls.iter().filter(move |s| s.node == node)
    }
}

/// Seconds from `2s`, `150ms`, `0.5s`.
fn duration(text: &str) -> Option<f64> {
    let (number, scale) = if let Some(n) = text.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = text.strip_suffix('s') {
        (n, 1.0)
    } else {
        return None;
    };
    let v: f64 = number.trim().parse().ok()?;
    (v.is_finite() && (0.0..=3600.0).contains(&v)).then_some(v * scale)
}

/// A probability from `10%`.
fn percent(text: &str) -> Option<f64> {
    let v: f64 = text.strip_suffix('%')?.trim().parse().ok()?;
    (v.is_finite() && (0.0..=100.0).contains(&v)).then_some(v / 100.0)
}

impl FromStr for FaultPlan {
    type Err = FaultError;

    fn from_str(spec: &str) -> Result<Self, FaultError> {
        let mut plan = FaultPlan::default();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let bad = |reason: &str| FaultError {
                item: item.chars().take(80).collect(),
                reason: reason.to_string(),
            };
            let topic = |name: &str| {
                Topic::parse(name).ok_or_else(|| {
                    bad(
                        "unknown topic; one of joint_states, image_raw, camera_info, edge, \
                         desired_trajectory, commands",
                    )
                })
            };
            if let Some(rest) = item.strip_prefix("stall:") {
                let (node, when) = rest
                    .split_once('@')
                    .ok_or_else(|| bad("expected NODE@T+D"))?;
                if !NODES.contains(&node) {
                    return Err(bad(&format!(
                        "unknown node `{node}`; one of {}",
                        NODES.join(", ")
                    )));
                }
                let (at, d) = when
                    .split_once('+')
                    .ok_or_else(|| bad("expected NODE@T+D"))?;
                let at = duration(at).ok_or_else(|| bad("T must be a time like 2s or 500ms"))?;
                let d = duration(d).ok_or_else(|| bad("D must be a time like 150ms or 1s"))?;
                plan.stalls.push(Stall {
                    node: node.to_string(),
                    at,
                    duration: d,
                });
            } else if let Some(rest) = item.strip_prefix("loss:") {
                let (t, p) = rest
                    .split_once('=')
                    .ok_or_else(|| bad("expected TOPIC=P%"))?;
                let p = percent(p).ok_or_else(|| bad("P must be a percentage like 10%"))?;
                plan.losses.push((topic(t)?, p));
            } else if let Some(rest) = item.strip_prefix("late:") {
                let (t, v) = rest
                    .split_once('=')
                    .ok_or_else(|| bad("expected TOPIC=D"))?;
                let (d, p) = match v.split_once('/') {
                    Some((d, p)) => (d, percent(p).ok_or_else(|| bad("P must be like 10%"))?),
                    None => (v, 1.0),
                };
                let delay = duration(d).ok_or_else(|| bad("D must be a time like 30ms"))?;
                plan.late.push(Late {
                    topic: topic(t)?,
                    delay,
                    probability: p,
                });
            } else if let Some(n) = item.strip_prefix("seed=") {
                plan.seed = n
                    .parse()
                    .map_err(|_| bad("the seed must be a whole number"))?;
            } else {
                return Err(bad("expected stall:, loss:, late: or seed="));
            }
        }
        Ok(plan)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_parses() {
        let p: FaultPlan = "stall:joint_feedforward@1.5s+60ms, loss:/camera/image_raw=2.5%, \
                            late:trajectory=30ms/50%, late:edge=1s, seed=7"
            .parse()
            .unwrap();
        assert_eq!(
            p.stalls,
            vec![Stall {
                node: "joint_feedforward".into(),
                at: 1.5,
                duration: 0.06
            }]
        );
        assert_eq!(p.loss_of(Topic::Image), 0.025);
        assert_eq!(p.loss_of(Topic::Edge), 0.0);
        assert_eq!(p.late.len(), 2);
        assert_eq!(
            (p.late[0].topic, p.late[0].probability),
            (Topic::Trajectory, 0.5)
        );
        assert_eq!((p.late[1].delay, p.late[1].probability), (1.0, 1.0));
        assert_eq!(p.seed, 7);
        assert!("".parse::<FaultPlan>().unwrap().is_empty());
    }

    #[test]
    fn errors_name_the_item_and_what_is_wrong() {
        for (spec, want) in [
            ("stall:robot@1s+1s", "unknown node `robot`"),
            ("stall:sim_camera@1+1s", "T must be"),
            ("stall:sim_camera@1s", "NODE@T+D"),
            ("loss:tf=1%", "unknown topic"),
            ("loss:edge=150%", "percentage"),
            ("late:edge=-3ms", "D must be"),
            ("jitter:edge=1ms", "expected stall:"),
            ("seed=x", "whole number"),
        ] {
            let e = spec.parse::<FaultPlan>().unwrap_err().to_string();
            assert!(e.contains(want) && e.contains(spec), "{spec}: {e}");
        }
    }
}
