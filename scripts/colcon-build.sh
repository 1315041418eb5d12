#!/usr/bin/env bash
# Builds edge_servo the way a ROS 2 Jazzy user does, `colcon build` in a workspace, with no ROS
# install: everything (rclpy, the rosidl generators, ament_cmake, CMake, colcon) comes from PyPI
# into the venv of scripts/setup-python.sh.
#
#   scripts/colcon-build.sh [WORKSPACE]     default WORKSPACE: <repo>/target/colcon_ws
#
# Steps:
#   1. scripts/setup-python.sh (the venv with rclpy), then scripts/requirements-colcon.txt into
#      the same venv (a stamp makes this a no-op when nothing changed);
#   2. the two quirks of the wheels: AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH point at the venv,
#      and the share/*/cmake/*__rosidl_generator_pyExport.cmake files, which carry the wheel
#      builder's include paths (/opt/python/cp311-cp311/... for Python.h and numpy), are
#      rewritten to this machine's;
#   3. WORKSPACE/src/edge_servo: a symlink to this repository, and WORKSPACE/src/rcl_interfaces:
#      composition_interfaces from vendor/ (launch_ros imports it; it is not on the registry);
#   4. colcon build. Its CMake step runs `cargo build --release --bins` into CARGO_TARGET_DIR
#      (default: <repo>/target, the one `cargo test` uses), so the Rust is compiled once.
#
# Then:  source WORKSPACE/install/setup.bash    (and scripts/ros-env.sh for rclpy)
#        WORKSPACE/install/edge_servo/lib/edge_servo/edge_extractor   (what `ros2 run` starts)
#
# Environment:
#   EDGE_SERVO_VENV         the venv (default <repo>/.venv)
#   CARGO_TARGET_DIR        cargo's target dir (default <repo>/target)
#   EDGE_SERVO_COLCON_ARGS  more arguments for `colcon build` (split on spaces)
set -euo pipefail -o errtrace

STAMP_VERSION=1          # bump when the install procedure below changes

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
REPO="$(dirname "$SCRIPT_DIR")"
VENV="${EDGE_SERVO_VENV:-$REPO/.venv}"
REQS="$SCRIPT_DIR/requirements-colcon.txt"
STAMP="$VENV/.edge-servo-colcon.stamp"

log() { echo "[colcon-build] $*"; }
die() { echo "[colcon-build] ERROR: $*" >&2; exit 1; }
trap 'rc=$?; echo "[colcon-build] ERROR: command failed (exit $rc) at line $LINENO: $BASH_COMMAND" >&2; exit $rc' ERR

case "${1:-}" in
    -h|--help) sed -n '2,26p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) die "unknown option '$1' (try --help)" ;;
esac
[ $# -le 1 ] || die "usage: scripts/colcon-build.sh [WORKSPACE]"
WS="${1:-$REPO/target/colcon_ws}"
mkdir -p "$WS"
WS="$(cd "$WS" && pwd -P)"
t_start=$SECONDS

# --- 1. the venv --------------------------------------------------------------------------------
"$SCRIPT_DIR/setup-python.sh"
vpy() { _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 "$VENV/bin/python" "$@"; }

if command -v flock >/dev/null 2>&1; then
    LOCK="${TMPDIR:-/tmp}/edge-servo-colcon-$(printf '%s' "$VENV" | sha256sum | cut -c1-16).lock"
    exec 9>"$LOCK"
    flock -w 900 9 || die "timed out waiting for the lock $LOCK (another colcon-build.sh run?)"
fi

py_full="$(vpy -c 'import sys; print(sys.version.split()[0])')"
want="$( { echo "stamp=$STAMP_VERSION python=$py_full"; cat "$SCRIPT_DIR/requirements-ros.txt" "$REQS"; } \
    | sha256sum | cut -d' ' -f1)"
have="$(cat "$STAMP" 2>/dev/null || true)"
if [ "$want" = "$have" ] && [ -x "$VENV/bin/colcon" ] && [ -x "$VENV/bin/cmake" ]; then
    log "build tools up to date in $VENV (requirements hash ${want:0:12})"
else
    rm -f "$STAMP"
    log "installing the build tools of $REQS into $VENV (from PyPI, --prefer-binary)"
    t0=$SECONDS
    vpy -m pip install --disable-pip-version-check --no-input --progress-bar off \
            --prefer-binary -r "$REQS" \
        || die "pip install -r $REQS failed (see pip's output above)"
    "$SCRIPT_DIR/pip-check.sh" "$VENV" || die "inconsistent dependencies in $VENV (see above)"
    vpy -m pip freeze --all > "$VENV/.edge-servo-freeze.txt"
    echo "$want" > "$STAMP"
    log "installed in $((SECONDS - t0)) s"
fi

# --- 2. the wheels' quirks ----------------------------------------------------------------------
# The exported include directories of every *__rosidl_generator_py target point at the wheel
# builder's Python (manylinux /opt/python/cp311-cp311); CMake refuses imported targets with
# include directories that do not exist. Rewrite them to this venv's Python and numpy.
py_inc="$(vpy -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_inc="$(vpy -c 'import numpy; print(numpy.get_include())')"
[ -f "$py_inc/Python.h" ] || die "no Python.h in $py_inc: the Python the venv was made from has no headers (install its -dev package)"
[ -d "$np_inc/numpy" ] || die "no numpy headers in $np_inc"
patched=0
for f in "$VENV"/share/*/cmake/*__rosidl_generator_pyExport.cmake; do
    [ -f "$f" ] || continue
    if grep -q '/opt/python/' "$f"; then
        sed -i -E \
            -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#$np_inc#g" \
            -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/include/python3\.[0-9]+#$py_inc#g" \
            "$f"
        patched=$((patched + 1))
    fi
done
left="$(grep -l '/opt/python/' "$VENV"/share/*/cmake/*.cmake 2>/dev/null || true)"
[ -z "$left" ] || die "paths of the wheel builder are left in: $left"
log "rosidl_generator_py exports: $patched rewritten to $py_inc and $np_inc"

# --- 3. the workspace ---------------------------------------------------------------------------
mkdir -p "$WS/src"
link="$WS/src/edge_servo"
if [ -L "$link" ]; then
    [ "$(readlink "$link")" = "$REPO" ] || { rm -f "$link"; ln -s "$REPO" "$link"; }
elif [ -e "$link" ]; then
    [ -f "$link/package.xml" ] || die "$link exists and is not the edge_servo package"
    log "using the copy of the package in $link"
else
    ln -s "$REPO" "$link"
fi

# launch_ros imports composition_interfaces (messages), which is not on the registry: built here
# from the vendored upstream source (vendor/README.md), beside edge_servo.
ci_tar="$REPO/vendor/composition_interfaces-jazzy.tar.gz"
[ -f "$ci_tar" ] || die "$ci_tar is missing: \`ros2 launch\` needs composition_interfaces (see vendor/README.md)"
ci_dir="$WS/src/rcl_interfaces"
ci_have="$(cat "$ci_dir/.edge-servo-source" 2>/dev/null || true)"
ci_want="$(sha256sum "$ci_tar" | cut -d' ' -f1)"
if [ "$ci_have" != "$ci_want" ] || [ ! -f "$ci_dir/composition_interfaces/package.xml" ]; then
    rm -rf -- "$ci_dir"
    tar -xzf "$ci_tar" -C "$WS/src"
    [ -f "$ci_dir/composition_interfaces/package.xml" ] || die "$ci_tar has no rcl_interfaces/composition_interfaces"
    echo "$ci_want" > "$ci_dir/.edge-servo-source"
fi

# --- 4. colcon build ----------------------------------------------------------------------------
# shellcheck source=ros-env.sh
source "$SCRIPT_DIR/ros-env.sh"        # PATH, LD_LIBRARY_PATH, AMENT_PREFIX_PATH=<venv>
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$REPO/target}"
command -v cargo >/dev/null 2>&1 || die "cargo is not on PATH"

log "colcon build in $WS (cargo target dir $CARGO_TARGET_DIR)"
t0=$SECONDS
cd "$WS"
# shellcheck disable=SC2086
colcon build \
    --base-paths "$WS/src" \
    --event-handlers console_direct+ \
    ${EDGE_SERVO_COLCON_ARGS:-} \
    --cmake-args \
        -DCMAKE_BUILD_TYPE=Release \
        -DBUILD_TESTING=OFF \
        "-DPython3_EXECUTABLE=$VENV/bin/python"

install_dir="$WS/install"
for f in "$install_dir/setup.bash" \
         "$install_dir/edge_servo/lib/edge_servo/edge_extractor" \
         "$install_dir/edge_servo/share/edge_servo/params/cell.yaml" \
         "$install_dir/edge_servo/share/edge_servo/msg/EdgeObservation.json" \
         "$install_dir/composition_interfaces/share/composition_interfaces/package.xml"; do
    [ -e "$f" ] || die "colcon build finished but $f is missing"
done
log "built in $((SECONDS - t0)) s ($((SECONDS - t_start)) s in all)"
log "install: $install_dir"
