#!/usr/bin/env bash
# Measures edge_servo against what a user would pick instead, every comparison in one run on
# the same inputs, and writes target/bench-peers.md (a table) and target/bench-peers.json.
#
#   scripts/bench-peers.sh [REPEATS]     # default 5
#
# Installs what it needs into the venv (scripts/setup-python.sh, then
# scripts/requirements-bench.txt), builds the release binaries and examples/bench_peers.rs.
# The comparisons so far:
#   1. edge extraction: ours against OpenCV (Canny, and a Sobel sub-pixel pipeline), with one
#      thread and all threads, on 200 rendered frames written once and read by each;
#   2. the smoothing against Ruckig: `sweep --grid paper` (explicit, 3.1 and 3.2 at the paper's
#      settings, and method ruckig) on every shipped layout, one job at a time so the planning
#      times are not shared with another run;
#   4. DDS round trips of a 640 x 480 mono8 image and a JointTrajectory of 16 points, in the
#      four pairings of examples/bench_dds.rs and scripts/bench_dds.py (Rust -> Rust,
#      rclpy -> rclpy, Rust -> rclpy, rclpy -> Rust: the pinger first), 300 each, rclpy with
#      the package's Fast DDS profile, on a ROS_DOMAIN_ID of its own (BENCH_DOMAIN, 57);
#   5. simulate with its bag against simulate --no-bag, interleaved; and `edge_servo record`
#      against a recorder on rosbags' writer (scripts/bench_record.py), each alone on the same
#      stream of 640 x 480 images (bench_dds stream, 10 s at 50 Hz, the camera's rate, and at
#      200 Hz), interleaved: messages recorded of those sent, and the CPU time of the recorder
#      process while the stream ran.
# Each figure is reported beside its ratio to ours from the same run, with the machine's load
# and the number of repetitions; medians and ranges, not the best run.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
repeats="${1:-5}"
[[ "$repeats" =~ ^[1-9][0-9]*$ ]] || { echo "bench-peers.sh: REPEATS must be a count, not '$repeats'" >&2; exit 2; }

scripts/setup-python.sh
VENV="${EDGE_SERVO_VENV:-$PWD/.venv}"
"$VENV/bin/python" -m pip install --disable-pip-version-check --no-input --progress-bar off -q \
    -r scripts/requirements-bench.txt
cargo build --release --locked --bin edge_servo --example bench_peers --example bench_dds

out=target/bench-peers
rm -rf "$out"
mkdir -p "$out"
results="$out/results.jsonl"
load() { cut -d' ' -f1-3 /proc/loadavg; }
load_before="$(load)"

echo "bench-peers: edge extraction" >&2
target/release/examples/bench_peers frames "$out/frames" 200
target/release/examples/bench_peers ours "$out/frames" "$repeats" \
    | sed 's/^{/{"kind":"edge",/' >> "$results"
"$VENV/bin/python" scripts/bench_peers.py opencv "$out/frames" "$repeats" \
    | sed 's/^{/{"kind": "edge", /' >> "$results"

echo "bench-peers: the smoothing against Ruckig" >&2
for layout in figure1 curve sheets step; do
    for i in $(seq "$repeats"); do
        target/release/edge_servo sweep --grid paper --jobs 1 --quiet \
            --layout "params/layouts/$layout.yaml" --out "$out/sweep/$layout/$i" > /dev/null
    done
    "$VENV/bin/python" scripts/bench_peers.py smoothing "$layout" "$out/sweep/$layout"/*/sweep.csv \
        >> "$results"
done

echo "bench-peers: DDS round trips" >&2
export ROS_DOMAIN_ID="${BENCH_DOMAIN:-57}" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE="$PWD/params/fastdds_rclpy.xml"
rust=(target/release/examples/bench_dds) rclpy=("$VENV/bin/python" scripts/bench_dds.py)
for kind in image trajectory; do
    for pairing in rust:rust rclpy:rclpy rust:rclpy rclpy:rust; do
        pinger="${pairing%%:*}" echoer="${pairing##*:}"
        declare -n ping_cmd="$pinger" echo_cmd="$echoer"
        "${echo_cmd[@]}" echo "$kind" 300 & echo_pid=$!
        sleep 1
        "${ping_cmd[@]}" ping "$kind" 300 \
            | sed "s/^{/{\"kind\": \"dds\", \"echo\": \"$echoer\", /" >> "$results"
        kill "$echo_pid" 2> /dev/null || true
        wait "$echo_pid" 2> /dev/null || true
        unset -n ping_cmd echo_cmd
    done
done

echo "bench-peers: record against rosbags' writer" >&2
ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
topic=/edge_servo_bench/image_stream
for rate in 50 200; do
    for _ in $(seq "$repeats"); do
        for recorder in edge_servo rosbags; do
            rm -rf "$out/record"
            if [[ "$recorder" == edge_servo ]]; then
                target/release/edge_servo record --quiet --out "$out/record" "$topic" \
                    > "$out/record.txt" 2>&1 & pid=$!
            else
                "$VENV/bin/python" scripts/bench_record.py "$out/record" "$topic" 120 \
                    > "$out/record.txt" & pid=$!
            fi
            sleep 3
            before="$(ticks "$pid")"
            sent="$(target/release/examples/bench_dds stream "$rate" 10)"
            after="$(ticks "$pid")"
            kill -INT "$pid"
            wait "$pid"
            if [[ "$recorder" == edge_servo ]]; then
                recorded="$(sed -n 's/^recorded \([0-9]*\) messages.*/\1/p' "$out/record.txt")"
            else
                recorded="$("$VENV/bin/python" -c 'import json,sys; print(json.load(sys.stdin)["messages"])' < "$out/record.txt")"
            fi
            printf '{"kind": "record", "recorder": "%s", "rate_hz": %s, "recorded": %s, "cpu_s": %s, "stream": %s, "bag_bytes": %s}\n' \
                "$recorder" "$rate" "${recorded:-0}" "$(( after - before ))e-2" "$sent" \
                "$(du -sb "$out/record" | cut -f1)" >> "$results"
        done
    done
done
rm -rf "$out/record" "$out/record.txt"

echo "bench-peers: simulate with and without its bag" >&2
rate() { # the real-time factor simulate printed
    target/release/edge_servo simulate --out "$out/sim" "$@" 2>&1 \
        | sed -n 's/.*(\([0-9.]*\) x real time).*/\1/p'
}
bag=(); nobag=()
for _ in $(seq "$repeats"); do
    rm -rf "$out/sim"; bag+=("$(rate)")
    rm -rf "$out/sim"; nobag+=("$(rate --no-bag)")
done
rm -rf "$out/sim"
"$VENV/bin/python" - "$results" "${#bag[@]}" "${bag[@]}" "${nobag[@]}" <<'PY'
import json, statistics, sys
path, n = sys.argv[1], int(sys.argv[2])
bag = [float(x) for x in sys.argv[3:3 + n]]
nobag = [float(x) for x in sys.argv[3 + n:3 + 2 * n]]
with open(path, "a") as f:
    f.write(json.dumps({"kind": "simulate", "runs": n, "bag": bag, "no_bag": nobag,
                        "bag_median": statistics.median(bag),
                        "no_bag_median": statistics.median(nobag)}) + "\n")
PY

machine="$(nproc) cores, $(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1), $(free -g | awk '/Mem:/ {print $2}') GiB"
printf '{"kind": "machine", "date": "%s", "machine": "%s", "load_before": "%s", "load_after": "%s", "repeats": %s}\n' \
    "$(date -u +%FT%TZ)" "$machine" "$load_before" "$(load)" "$repeats" >> "$results"
"$VENV/bin/python" scripts/bench_peers.py report target/bench-peers.json target/bench-peers.md "$results"
echo "bench-peers: wrote target/bench-peers.md and target/bench-peers.json" >&2
