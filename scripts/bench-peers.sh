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
#   5. simulate with its bag against simulate --no-bag, interleaved.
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
cargo build --release --locked --bin edge_servo --example bench_peers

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
