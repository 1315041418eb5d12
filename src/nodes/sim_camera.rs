//! `sim_camera`'s report on `/diagnostics`. The camera model and the renderer are
//! [`crate::camera`] and [`crate::render`]; the node's loop (expose a field every period at the
//! pose interpolated from the joint states, render, publish) is in `src/bin/sim_camera.rs`.

use serde::{Deserialize, Serialize};

use super::diagnostics::Percentiles;

/// What the simulated camera reports once a second (counts since it started).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SimCameraDiagnostics {
    /// Images published.
    pub images: u64,
    /// Fields not exposed: the camera fell behind, no pose at the exposure, or no joint states.
    pub fields_skipped: u64,
    /// Malformed joint states, dropped.
    pub joint_states_dropped: u64,
    /// Rendering one image.
    pub render_p50_p99_max_us: Percentiles,
}
