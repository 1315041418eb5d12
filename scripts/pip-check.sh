#!/usr/bin/env bash
# `pip check` of the venv VENV, except for the one name the ros-* wheels spell differently:
# launch_ros requires the distribution `ament_index_python`, which the registry's wheel installs as
# `ros-ament-index-python`. That line is dropped when the module imports; anything else fails.
#
#   scripts/pip-check.sh VENV
set -euo pipefail
VENV="$1"
py() { _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 "$VENV/bin/python" "$@"; }
out="$(py -m pip check 2>&1)" && exit 0
if py -c 'import ament_index_python' 2>/dev/null; then
    out="$(printf '%s\n' "$out" | grep -v -E '^[^ ]+ [^ ]+ requires ament[-_]index[-_]python, which is not installed\.$' || true)"
fi
[ -z "$out" ] && exit 0
printf '%s\n' "$out" >&2
echo "[pip-check] 'pip check' found inconsistent dependencies in $VENV" >&2
exit 1
