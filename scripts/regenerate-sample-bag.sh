#!/usr/bin/env bash
# Regenerates the sample bags in bags/ and prints what changed:
#
#   bags/sample/           a short run of the simulated cell, `edge_servo simulate --passes 1`
#                          with noise-free images (so zstd chunks keep it near 1 MiB): camera
#                          images and info, joint states, edges, trajectories, paths, commands,
#                          in simulated time from 0
#   bags/sample_expected/  what edge_extractor and impedance_trajectory publish
#                          (/edge_servo/edge, /edge_servo/desired_trajectory) when the camera and
#                          the joint states of bags/sample are played into them over DDS with
#                          /clock (`edge_servo play --clock`, nodes with use_sim_time), recorded
#                          with `edge_servo record --use-sim-time` (log times in the bag's time)
#
#   scripts/regenerate-sample-bag.sh
#
# tests/sample_bag.rs replays bags/sample the same way and compares with bags/sample_expected.
# Runs on ROS_DOMAIN_ID 45 (or $ROS_DOMAIN_ID) on the loopback interface.
set -euo pipefail

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
REPO="$(dirname "$SCRIPT_DIR")"
cd "$REPO"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-45}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export EDGE_SERVO_SHARE="$REPO"

cargo build --release --locked --bins
BIN="${CARGO_TARGET_DIR:-$REPO/target}/release"
TMP="$(mktemp -d)"
PIDS=()
cleanup() {
    for p in "${PIDS[@]}"; do kill -INT "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$TMP"
}
trap cleanup EXIT

echo "== bags/sample: edge_servo simulate"
"$BIN/edge_servo" simulate --passes 1 --quiet --bag-compression zstd \
    -p render.noise_sigma:=0.0 -p render.exposure_jitter:=0.0 --out "$TMP/sim"
rm -rf bags/sample bags/sample_expected
mv "$TMP/sim/bag" bags/sample

echo "== bags/sample_expected: bags/sample played into edge_extractor and impedance_trajectory"
"$BIN/edge_extractor" --ros-args -p use_sim_time:=true 2>"$TMP/edge_extractor.log" &
PIDS+=($!)
"$BIN/impedance_trajectory" --ros-args -p use_sim_time:=true 2>"$TMP/impedance_trajectory.log" &
PIDS+=($!)
"$BIN/edge_servo" record --quiet --compression zstd --use-sim-time --out bags/sample_expected \
    /edge_servo/edge /edge_servo/desired_trajectory &
RECORD=$!
sleep 2
"$BIN/edge_servo" play bags/sample --clock --wait-for-subscribers=10 \
    --topics /joint_states /camera/image_raw /camera/camera_info
sleep 1
kill -INT "$RECORD"
wait "$RECORD"
"$BIN/edge_servo" info bags/sample
"$BIN/edge_servo" info bags/sample_expected
du -sh bags/sample bags/sample_expected
git status --short bags/ || true
