#!/usr/bin/env bash
# Create / update the Python venv with rclpy (ROS 2 Jazzy, PyPI wheels), the ROS
# message packages edge_servo's Python tooling uses, and the bag readers.
#
#   scripts/setup-python.sh              install if needed (no-op when up to date)
#   scripts/setup-python.sh --check      ... then smoke-test rclpy (node + profile)
#   scripts/setup-python.sh --force      rerun pip install + checks even if the stamp matches
#   scripts/setup-python.sh --recreate   delete the venv and build it from scratch
#
# Environment:
#   EDGE_SERVO_VENV    venv directory (default: <repo>/.venv)
#   EDGE_SERVO_PYTHON  interpreter to build the venv from (default: first Python 3.11
#                      among python3.11, python3 on PATH)
#
# The requirement list is scripts/requirements-ros.txt. A stamp file in the venv
# holds a hash of it (plus the Python version and this script's STAMP_VERSION);
# when it matches, the script exits in well under a second.
# Use the venv through scripts/venv-python or `source scripts/ros-env.sh`.
set -euo pipefail -o errtrace

STAMP_VERSION=1          # bump when the install procedure changes
REQUIRED_PY=3.11         # the ros-* wheels on PyPI are built for CPython 3.11

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
REPO="$(dirname "$SCRIPT_DIR")"
VENV="${EDGE_SERVO_VENV:-$REPO/.venv}"
REQS="$SCRIPT_DIR/requirements-ros.txt"
STAMP="$VENV/.edge-servo-setup.stamp"
MARKER="$VENV/.edge-servo-venv"          # "this venv was made by setup-python.sh"

log()  { echo "[setup-python] $*"; }
die()  { echo "[setup-python] ERROR: $*" >&2; exit 1; }
trap 'rc=$?; echo "[setup-python] ERROR: command failed (exit $rc) at line $LINENO: $BASH_COMMAND" >&2; exit $rc' ERR

do_check=0; do_force=0; do_recreate=0
for arg in "$@"; do
    case "$arg" in
        --check) do_check=1 ;;
        --force) do_force=1 ;;
        --recreate) do_recreate=1 ;;
        -h|--help) sed -n '2,18p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument '$arg' (try --help)" ;;
    esac
done

[ -r "$REQS" ] || die "requirement list $REQS is missing"

# Keep two concurrent runs (e.g. a dev shell and a test script) from
# installing into the same venv at once.
# (The lock lives in $TMPDIR, not beside the venv, so it never shows up in git.)
mkdir -p "$(dirname "$VENV")"
if command -v flock >/dev/null 2>&1; then
    LOCK="${TMPDIR:-/tmp}/edge-servo-setup-$(printf '%s' "$VENV" | sha256sum | cut -c1-16).lock"
    exec 9>"$LOCK"
    flock -w 900 9 || die "timed out waiting for the lock $LOCK (another setup-python.sh run?)"
fi

# Run the venv python without the ros-wheels-bootstrapper re-exec (not needed
# for pip or for these checks).
vpy() { _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 "$VENV/bin/python" "$@"; }

smoke_test() {
    log "smoke test: import rclpy, create a node with the Fast DDS profile loaded"
    local out
    if ! out="$(ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-77}" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
            "$SCRIPT_DIR/venv-python" -c '
import rclpy
from rclpy.parameter import Parameter
from rcl_interfaces.srv import GetParameters
from std_msgs.msg import String
from sensor_msgs.msg import Image
rclpy.init()
node = rclpy.create_node("edge_servo_setup_smoke_test")
node.destroy_node()
rclpy.shutdown()
print("rclpy OK")
' 2>&1)"; then
        printf '%s\n' "$out" >&2
        die "rclpy smoke test failed (see output above)"
    fi
    # Fast DDS reports profile problems on stdout (coloured) and carries on
    # with its defaults, so "it ran" is not enough: look for error lines.
    local plain
    plain="$(printf '%s\n' "$out" | sed 's/\x1b\[[0-9;]*m//g')"
    if printf '%s\n' "$plain" | grep -q -E 'XMLPARSER|\[[A-Za-z_]+ Error\]|\[ERROR\]'; then
        printf '%s\n' "$plain" >&2
        die "rclpy/Fast DDS printed errors (bad profile ${FASTRTPS_DEFAULT_PROFILES_FILE:-$REPO/params/fastdds_rclpy.xml}?)"
    fi
    if [ "$(printf '%s\n' "$plain" | tail -n 1)" != "rclpy OK" ]; then
        printf '%s\n' "$plain" >&2
        die "rclpy smoke test did not finish (see output above)"
    fi
    if [ "$plain" != "rclpy OK" ]; then
        log "warning: the smoke test printed:"
        printf '%s\n' "$plain" | sed 's/^/    /'
    fi
    log "smoke test passed"
}

find_python() {
    local cand ver
    for cand in ${EDGE_SERVO_PYTHON:+"$EDGE_SERVO_PYTHON"} python3.11 python3; do
        command -v "$cand" >/dev/null 2>&1 || continue
        ver="$("$cand" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" || continue
        if [ "$ver" = "$REQUIRED_PY" ] && "$cand" -c 'import venv, ensurepip' >/dev/null 2>&1; then
            "$cand" -c 'import sys; print(sys.executable)'
            return 0
        fi
    done
    return 1
}

# --- venv ------------------------------------------------------------------
if [ "$do_recreate" = 1 ] && [ -e "$VENV" ]; then
    log "--recreate: removing $VENV"
    rm -rf -- "$VENV"
fi

if [ -e "$VENV" ] && ! vpy -c '' >/dev/null 2>&1; then
    # A venv we made whose interpreter vanished (e.g. pyenv version removed) or
    # an interrupted creation: safe to rebuild. Anything else: do not rm -rf it.
    if [ -f "$MARKER" ] || [ -z "$(ls -A "$VENV" 2>/dev/null)" ]; then
        log "existing venv at $VENV is broken (its python does not run); recreating it"
        rm -rf -- "$VENV"
    else
        die "$VENV exists but is not a working Python venv; remove it or set EDGE_SERVO_VENV"
    fi
fi

if [ -e "$VENV" ]; then
    venv_ver="$(vpy -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    [ "$venv_ver" = "$REQUIRED_PY" ] || \
        die "$VENV uses Python $venv_ver but the ros-jazzy wheels need $REQUIRED_PY; rerun with --recreate"
else
    py="$(find_python)" || die "no Python $REQUIRED_PY with the venv module found (tried \${EDGE_SERVO_PYTHON}, python3.11, python3); install one or set EDGE_SERVO_PYTHON"
    log "creating venv $VENV with $py ($("$py" -c 'import sys; print(sys.version.split()[0])'))"
    "$py" -m venv "$VENV" || die "'$py -m venv $VENV' failed"
    touch "$MARKER"
fi

# --- requirements ------------------------------------------------------------
py_full="$(vpy -c 'import sys; print(sys.version.split()[0])')"
want="$( { echo "stamp=$STAMP_VERSION python=$py_full"; cat "$REQS"; } | sha256sum | cut -d' ' -f1)"
have="$(cat "$STAMP" 2>/dev/null || true)"

if [ "$do_force" = 0 ] && [ "$want" = "$have" ] && [ -d "$VENV/lib/python$REQUIRED_PY/site-packages/rclpy" ]; then
    log "up to date: $VENV (requirements hash ${want:0:12}); nothing to install"
else
    if [ -n "$have" ] && [ "$do_force" = 0 ]; then
        log "requirements changed since the last install; updating $VENV"
    fi
    rm -f "$STAMP"
    log "installing $(grep -c -E '^[[:space:]]*[A-Za-z0-9]' "$REQS") requirements from $REQS into $VENV (from PyPI, --prefer-binary)"
    t0=$SECONDS
    vpy -m pip install --disable-pip-version-check --no-input --progress-bar off \
            --prefer-binary -r "$REQS" \
        || die "pip install failed (see pip's output above); the venv is left as is, rerun after fixing (or --recreate)"
    "$SCRIPT_DIR/pip-check.sh" "$VENV" || die "inconsistent dependencies in $VENV (see above)"
    vpy -m pip freeze --all > "$VENV/.edge-servo-freeze.txt"
    echo "$want" > "$STAMP"
    log "installed in $((SECONDS - t0)) s; versions recorded in $VENV/.edge-servo-freeze.txt"
    do_check=1   # always smoke-test a fresh install
fi

# --- the ros2 command line ----------------------------------------------------
# ros2cli, rosidl_runtime_py, launch and launch_ros: pure Python, not on the registry. From the
# repository's vendor/ (unmodified upstream jazzy snapshots, checked against SHA256SUMS), or with
# EDGE_SERVO_ROS2CLI=upstream from GitHub at the same commits. --no-deps: their dependencies are
# the ros-* wheels above, which pip knows under other names.
VENDOR="$REPO/vendor"
CLI_STAMP="$VENV/.edge-servo-ros2cli.stamp"
cli_source="${EDGE_SERVO_ROS2CLI:-vendor}"
[ "$cli_source" = vendor ] && [ ! -f "$VENDOR/SHA256SUMS" ] && cli_source=upstream
case "$cli_source" in
    vendor|upstream) ;;
    *) die "EDGE_SERVO_ROS2CLI must be vendor or upstream, not '$cli_source'" ;;
esac
# The upstream commit of each repository (vendor/README.md), and the package directories in it.
declare -A CLI_COMMIT=(
    [rosidl_runtime_py]=df2361f64ecb85f65f4bf22e804424e0f1ac4197
    [ros2cli]=de6cd27284937044d8dff47a617581c28865210c
    [launch]=09403fcebedb68dd259e9ab6b35bd8712b6596ec
    [launch_ros]=62c56e53e86812023697fe330c83d327f54e7b18
)
CLI_PACKAGES=(
    "rosidl_runtime_py ."
    "ros2cli ros2cli" "ros2cli ros2topic" "ros2cli ros2node" "ros2cli ros2param"
    "ros2cli ros2service" "ros2cli ros2pkg" "ros2cli ros2run" "ros2cli ros2interface"
    "launch launch" "launch launch_xml" "launch launch_yaml"
    "launch_ros launch_ros" "launch_ros ros2launch"
)
if [ "$cli_source" = vendor ]; then
    cli_want="$( { echo "$want"; cat "$VENDOR/SHA256SUMS"; } | sha256sum | cut -d' ' -f1)"
else
    cli_want="$( { echo "$want upstream"; printf '%s\n' "${CLI_PACKAGES[@]}" "${CLI_COMMIT[@]}"; } | sha256sum | cut -d' ' -f1)"
fi
if [ "$do_force" = 0 ] && [ "$cli_want" = "$(cat "$CLI_STAMP" 2>/dev/null || true)" ] && [ -x "$VENV/bin/ros2" ]; then
    log "ros2 command line up to date ($(cat "$VENV/.edge-servo-ros2cli-source" 2>/dev/null))"
else
    rm -f "$CLI_STAMP"
    t0=$SECONDS
    targets=()
    if [ "$cli_source" = vendor ]; then
        (cd "$VENDOR" && sha256sum --quiet -c SHA256SUMS) \
            || die "the tarballs in $VENDOR do not match $VENDOR/SHA256SUMS"
        src="$(mktemp -d "${TMPDIR:-/tmp}/edge-servo-ros2cli.XXXXXX")"
        for repo in "${!CLI_COMMIT[@]}"; do
            tar -xzf "$VENDOR/$repo-jazzy.tar.gz" -C "$src"
        done
        for p in "${CLI_PACKAGES[@]}"; do
            read -r repo sub <<< "$p"
            targets+=("$src/$repo/$sub")
        done
        from="the repository's vendor/ (upstream jazzy snapshots, see vendor/README.md)"
    else
        for p in "${CLI_PACKAGES[@]}"; do
            read -r repo sub <<< "$p"
            url="git+https://github.com/ros2/$repo@${CLI_COMMIT[$repo]}"
            if [ "$sub" = . ]; then
                targets+=("$url")
            else
                targets+=("$url#subdirectory=$sub")
            fi
        done
        from="github.com/ros2 at the commits of vendor/README.md"
    fi
    log "installing the ros2 command line (ros2cli, rosidl_runtime_py, launch, launch_ros) from $from"
    vpy -m pip install --disable-pip-version-check --no-input --progress-bar off --no-deps --no-build-isolation \
            "${targets[@]}" \
        || die "pip install of the ros2 command line failed (see pip's output above)"
    [ -z "${src:-}" ] || rm -rf -- "$src"
    [ -x "$VENV/bin/ros2" ] || die "the ros2 command line is installed but $VENV/bin/ros2 is missing"
    echo "$from" > "$VENV/.edge-servo-ros2cli-source"
    echo "$cli_want" > "$CLI_STAMP"
    log "ros2 command line installed in $((SECONDS - t0)) s"
    do_check=1
fi

if [ "$do_check" = 1 ]; then
    smoke_test
fi
log "done. Use: scripts/venv-python <script.py>   or   source scripts/ros-env.sh"
