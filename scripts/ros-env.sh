# shellcheck shell=bash
# Environment for running rclpy (ROS 2 Jazzy from PyPI wheels) out of the
# edge_servo Python venv. SOURCE it (bash or zsh), do not execute it:
#
#     source scripts/ros-env.sh          # venv at <repo>/.venv
#     EDGE_SERVO_VENV=/some/venv source scripts/ros-env.sh
#
# Create the venv first with scripts/setup-python.sh. scripts/venv-python
# sources this file and execs the venv's python.
#
# What is set, and why (found by trial with the registry's Jazzy wheels):
#   LD_LIBRARY_PATH   <venv>/lib (all ROS .so files: librcl, librmw_fastrtps_cpp,
#                     libfastrtps, *__rosidl_typesupport_*.so) and every
#                     <site-packages>/ros_*.libs dir (auditwheel-vendored
#                     libtinyxml2/libssl/liblttng-ust/libyaml with hashed names).
#                     The extensions' RPATHs do not point at either (they were
#                     computed for the wheel layout, not the installed one), so
#                     without this `import rclpy` fails: "librcl_action.so: cannot
#                     open shared object file".
#   _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
#                     The ros-wheels-bootstrapper .pth in the venv otherwise
#                     re-execs every venv python once with its own, unordered
#                     LD_LIBRARY_PATH. Since we set the path here, skip that.
#   AMENT_PREFIX_PATH <venv> (share/ament_index lives there). Not needed to create
#                     nodes or pub/sub, but ament_index_python (e.g.
#                     rclpy.utilities.get_available_rmw_implementations) raises
#                     without it.
#   RMW_IMPLEMENTATION=rmw_fastrtps_cpp
#                     The only RMW in these wheels; rcl is linked straight to it.
#                     Any other value (e.g. leaked from another shell) makes
#                     rclpy.init() exit with code 102, so it is forced.
#   FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE
#                     <repo>/params/fastdds_rclpy.xml unless already set.
#                     Fast DDS 2.14 only reads the FASTRTPS_ name; FASTDDS_ is
#                     the Fast DDS 3 (Kilted+) name, set for forward compat.
#   PATH              <venv>/bin prepended (convenience: `python3` = venv python).
#
# Idempotent: sourcing it twice does not grow the path variables.

_es_src="${BASH_SOURCE[0]:-}"
if [ -z "$_es_src" ] && [ -n "${ZSH_VERSION:-}" ]; then
    # shellcheck disable=SC2296
    _es_src="${(%):-%x}"
fi
if [ -z "$_es_src" ]; then
    echo "ros-env.sh: cannot locate myself; source me from bash or zsh" >&2
    return 1 2>/dev/null || exit 1
fi

_es_repo="$(cd "$(dirname "$_es_src")/.." && pwd -P)"
_es_venv="${EDGE_SERVO_VENV:-$_es_repo/.venv}"

_es_fail() {
    echo "ros-env.sh: ERROR: $*" >&2
    unset -f _es_fail _es_prepend 2>/dev/null
    unset _es_src _es_repo _es_venv _es_pyver _es_sp _es_d _es_new _es_rest _es_p 2>/dev/null
    return 1
}

if [ ! -x "$_es_venv/bin/python" ] || [ ! -f "$_es_venv/pyvenv.cfg" ]; then
    _es_fail "no Python venv at $_es_venv (run scripts/setup-python.sh first)"
    return 1 2>/dev/null || exit 1
fi

# Python X.Y from pyvenv.cfg ("version = 3.11.7" or "version_info = 3.11.7.final.0").
_es_pyver="$(sed -n -E 's/^version(_info)?[[:space:]]*=[[:space:]]*([0-9]+\.[0-9]+).*/\2/p' "$_es_venv/pyvenv.cfg" | head -n 1)"
_es_sp="$_es_venv/lib/python$_es_pyver/site-packages"
if [ -z "$_es_pyver" ] || [ ! -d "$_es_sp" ]; then
    _es_fail "cannot find site-packages of $_es_venv (python '$_es_pyver')"
    return 1 2>/dev/null || exit 1
fi
if [ ! -e "$_es_venv/lib/librcl.so" ] || [ ! -d "$_es_sp/rclpy" ]; then
    _es_fail "$_es_venv has no ROS wheels installed (run scripts/setup-python.sh)"
    return 1 2>/dev/null || exit 1
fi

# _es_prepend VAR LIST: put the ':'-separated LIST (in its order) in front of
# $VAR, dropping empty entries and any earlier copies of LIST's entries.
# (No `set --` anywhere: a sourced file shares the caller's "$@".)
_es_prepend() {
    _es_var="$1"
    _es_new="$2"
    eval "_es_old=\"\${$_es_var:-}\""
    _es_rest=""
    while [ -n "$_es_old" ]; do
        _es_p="${_es_old%%:*}"
        if [ "$_es_p" = "$_es_old" ]; then _es_old=""; else _es_old="${_es_old#*:}"; fi
        [ -z "$_es_p" ] && continue
        case ":$_es_new:" in *":$_es_p:"*) continue ;; esac
        _es_rest="${_es_rest:+$_es_rest:}$_es_p"
    done
    eval "export $_es_var=\"\$_es_new\${_es_rest:+:\$_es_rest}\""
    unset _es_var _es_old
}

# LD_LIBRARY_PATH: <venv>/lib, then the vendored-lib dirs (glob order = sorted).
_es_new="$_es_venv/lib"
for _es_d in "$_es_sp"/ros_*.libs; do
    [ -d "$_es_d" ] && _es_new="$_es_new:$_es_d"
done
_es_prepend LD_LIBRARY_PATH "$_es_new"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

_es_prepend AMENT_PREFIX_PATH "$_es_venv"
_es_prepend PATH "$_es_venv/bin"

if [ -n "${RMW_IMPLEMENTATION:-}" ] && [ "$RMW_IMPLEMENTATION" != "rmw_fastrtps_cpp" ]; then
    echo "ros-env.sh: warning: RMW_IMPLEMENTATION=$RMW_IMPLEMENTATION is not available in the venv; using rmw_fastrtps_cpp" >&2
fi
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp

if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; then
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_es_repo/params/fastdds_rclpy.xml"
fi
if [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
    export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
fi
if [ ! -r "$FASTRTPS_DEFAULT_PROFILES_FILE" ]; then
    echo "ros-env.sh: warning: Fast DDS profile $FASTRTPS_DEFAULT_PROFILES_FILE is not readable" >&2
fi

unset -f _es_fail _es_prepend
unset _es_src _es_repo _es_venv _es_pyver _es_sp _es_d _es_new _es_rest _es_p
