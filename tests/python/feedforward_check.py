"""Eq. (1) of the paper, recomputed in numpy from what is on the wire, for cell_peer.py feed.

    q_c(k) = q_d(k) + sum_{i=1..n_d} K_i (q_d(k + i) - q_d(k))          (per joint)

The gains K_i and the joint acceleration limits are read here from the parameter files the
node reads (the ROS form: the `/**` section of every file, then the node's own, later files
winning), not from our Rust code. How the command stage picks the q_d (documented in
src/nodes/joint_feedforward.rs): for the tick t (the joint state's stamp) it samples the newest
desired trajectory it has taken at t, t + T0, ..., t + n_d T0 by time (header stamp +
time_from_start, linear between points). Beyond the last point the trajectory is extended by a
controlled stop: along the direction of the last segment, the velocity falling linearly to 0 at
`stop_acceleration_fraction` of each joint's acceleration limit (the joint that needs longest
sets the time for all). A last guard keeps the command's second difference within
B_j = (|1 - sum_i K_ij| + sum_i |K_ij|) a_max_j T0^2; where eq. (1) would exceed it the command
is steered, so there eq. (1) does not hold and only the bound can be checked.
"""

import os

import numpy as np
import yaml

JOINTS = [f"joint_a{i}" for i in range(1, 7)]
# Every node's files, then its own (`<node>.yaml`), as the nodes load them.
SHARED_FILES = ["kr6r900sixx_limits.yaml", "cell.yaml"]


def _merge(into, more):
    for key, value in more.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = value


def node_parameters(params_dir, node="joint_feedforward"):
    """The parameters `node` gets from the package's files, as the ROS parameter files give
    them: in each file the `/**` section, then the node's own."""
    out = {}
    for name in SHARED_FILES + [f"{node}.yaml"]:
        path = os.path.join(params_dir, name)
        if not os.path.isfile(path):
            continue
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        for section in ("/**", node, f"/{node}"):
            _merge(out, (doc.get(section) or {}).get("ros__parameters") or {})
    return out


class Feedforward:
    """K (n_d x 6, K[i - 1] = K_i), the acceleration limits, T0 and the stop's fraction."""

    def __init__(self, params_dir, cycle_time, stop_fraction):
        p = node_parameters(params_dir)
        self.n_d = int(p["n_d"])
        self.K = np.array([p["gains"][j] for j in JOINTS], dtype=float).T
        assert self.K.shape == (self.n_d, 6), f"gains {self.K.shape}, n_d {self.n_d}"
        self.a_max = np.array([p["joint_limits"][j]["max_acceleration"] for j in JOINTS], dtype=float)
        self.t0 = float(cycle_time)
        self.stop_acceleration = self.a_max * float(stop_fraction)
        # The guard's bound on the command's second difference [rad per cycle^2].
        s = self.K.sum(axis=0)
        self.bound = (np.abs(1.0 - s) + np.abs(self.K).sum(axis=0)) * self.a_max * self.t0 ** 2

    def command(self, q0, preview):
        """Eq. (1): q0 = q_d(k), preview[i - 1] = q_d(k + i), i = 1..n_d."""
        q0 = np.asarray(q0)
        return q0 + (self.K * (np.asarray(preview) - q0)).sum(axis=0)


class Plan:
    """A desired trajectory as the command stage follows it: absolute times [ns] and points."""

    def __init__(self, stamp_ns, from_start_ns, points, stop_acceleration):
        self.stamp_ns = stamp_ns
        self.times = np.array([stamp_ns + t for t in from_start_ns], dtype=np.int64)
        self.points = np.array(points, dtype=float)
        n = len(self.points)
        if n >= 2:
            dt = (self.times[-1] - self.times[-2]) * 1e-9
            self.v_end = (self.points[-1] - self.points[-2]) / dt
        else:
            self.v_end = np.zeros(6)
        self.stop_time = float(np.max(np.abs(self.v_end) / stop_acceleration))

    def sample(self, t_ns):
        """q_d at t [ns]: the first point before it, linear between points, the stop after."""
        if t_ns <= self.times[0]:
            return self.points[0]
        if t_ns >= self.times[-1]:
            tau = min((t_ns - self.times[-1]) * 1e-9, self.stop_time)
            travel = tau - tau * tau / (2.0 * self.stop_time) if self.stop_time > 0 else 0.0
            return self.points[-1] + self.v_end * travel
        i = int(np.searchsorted(self.times, t_ns, side="right")) - 1
        f = (t_ns - self.times[i]) / (self.times[i + 1] - self.times[i])
        return self.points[i] + (self.points[i + 1] - self.points[i]) * f

    def eq1(self, ff, t_ns):
        """The command eq. (1) gives at the tick t [ns] on this plan, and q_d(t)."""
        t0_ns = round(ff.t0 * 1e9)
        q0 = self.sample(t_ns)
        preview = [self.sample(t_ns + i * t0_ns) for i in range(1, ff.n_d + 1)]
        return ff.command(q0, preview), q0


def check(ff, ticks, commands, trajectories, tolerance=1e-6, sensitive=1e-4, measured=None):
    """Each command against eq. (1) on the trajectory the stage used for it.

    `ticks`: [stamp_ns] of the joint states sent, in order; `commands`: [(tick index, data)] of
    the commands, each already paired with its tick (lockstep: see cell_peer.py feed);
    `trajectories`: [(stamp_ns, [time_from_start_ns], [positions])] as received.

    The stage follows the newest trajectory it has taken by the tick, and never an older one
    than before: the candidates for a command are the received trajectories stamped at or
    before its tick and not older than the one the previous command came from. The command
    must agree with eq. (1) on one of them to `tolerance` [rad]; the closest is taken (the newest
    of equals: at rest they all give the same command). That is the one of the tick itself
    ("fresh", age 0) or, when it reached the node after the deadline, the one before ("bridged",
    age 1: its preview, the stop extension for the last q_d). Where the command agrees with none,
    the guard may have acted, on the plan of the tick or the one before, against the two commands
    before (ticks k - 1 and k - 2, both answered): then for that plan's eq. (1) the joints within
    the bound B_j must be passed unchanged (to `tolerance`) and those beyond it, at least one,
    must keep the command's second difference within B_j. Before its first command the stage
    takes the robot as holding the `measured` angles (the joint states sent, motionless): the
    first command is guarded against [measured, measured], the second against [measured, first]
    (`measured` None: those are failures too, their history unknown). Anything else is a failure.
    """
    plans = sorted((Plan(s, t, q, ff.stop_acceleration) for s, t, q in trajectories), key=lambda p: p.stamp_ns)
    stamps = np.array([p.stamp_ns for p in plans], dtype=np.int64)
    by_tick = {}
    out = {"compared": 0, "matched": 0, "matched_by_age": {}, "guarded": 0, "failures": [],
           "max_error_rad": 0.0, "max_error_fresh_rad": 0.0,
           "max_error_bridged_rad": 0.0, "sensitive": 0, "max_feedforward_rad": 0.0,
           "max_sensitive_error_rad": 0.0, "unmatched_without_history": 0}
    newest_used = None
    for k, data in commands:
        c = np.asarray(data, dtype=float)
        t = ticks[k]
        hi = int(np.searchsorted(stamps, t, side="right"))
        lo = 0 if newest_used is None else int(np.searchsorted(stamps, newest_used, side="left"))
        candidates = []
        for p in reversed(plans[lo:hi]):
            raw, q0 = p.eq1(ff, t)
            candidates.append((p, raw, q0))
        out["compared"] += 1
        # The closest (the newest of equals: at rest all of them give the same command).
        best = None
        for p, raw, q0 in candidates:
            err = float(np.abs(c - raw).max())
            if err <= tolerance and (best is None or err < best[3] - 1e-12):
                best = (p, raw, q0, err)
        if best is not None:
            p, raw, q0, err = best
            newest_used = p.stamp_ns
            age = round((t - p.stamp_ns) / (ff.t0 * 1e9))
            out["matched"] += 1
            out["matched_by_age"][str(age)] = out["matched_by_age"].get(str(age), 0) + 1
            out["max_error_rad"] = max(out["max_error_rad"], err)
            key = "max_error_fresh_rad" if age == 0 else "max_error_bridged_rad"
            out[key] = max(out[key], err)
            lead = float(np.abs(raw - q0).max())
            out["max_feedforward_rad"] = max(out["max_feedforward_rad"], lead)
            if lead > sensitive:
                # The sum of eq. (1) matters here: a gain off by 1e-2 relative moves the command
                # by more than the tolerance.
                out["sensitive"] += 1
                out["max_sensitive_error_rad"] = max(out["max_sensitive_error_rad"], err)
            by_tick[k] = c
            continue
        earlier = sorted(j for j in by_tick if j < k)
        by_tick[k] = c
        history = [by_tick.get(k - 1), by_tick.get(k - 2)]
        if measured is not None and not earlier:
            history = [np.asarray(measured, dtype=float)] * 2
        elif measured is not None and earlier == [k - 1]:
            history = [by_tick[k - 1], np.asarray(measured, dtype=float)]
        if history[0] is None or history[1] is None:
            out["unmatched_without_history"] += 1
            out["failures"].append({"tick": k, "why": "no candidate agrees and the two commands "
                                    "before are not known", "command": c.tolist(),
                                    "candidates": [(int(p.stamp_ns), float(np.abs(c - r).max()))
                                                   for p, r, _ in candidates[:3]]})
            continue
        c1, c2 = history
        # The guard, per joint: a joint whose eq. (1) keeps the second difference within B_j is
        # passed unchanged, one beyond it is steered within B_j. Only the stage's plan counts: the
        # trajectory of the tick or the one before (the stage takes every continuous one).
        second = c - 2 * c1 + c2
        guarded = None
        for p, raw, _ in candidates[:2]:
            over = np.abs(raw - 2 * c1 + c2) > ff.bound
            passed = np.abs(c - raw) <= tolerance
            steered = np.abs(second) <= ff.bound * (1 + 1e-9)
            if over.any() and np.all(np.where(over, steered, passed)):
                guarded = p
                break
        if guarded is not None:
            newest_used = guarded.stamp_ns
            out["guarded"] += 1
            continue
        out["failures"].append({
            "tick": k, "why": "no candidate's eq. (1) agrees, nor does the guard explain it",
            "command": c.tolist(), "second_difference_over_bound": (np.abs(second) / ff.bound).tolist(),
            "candidates": [(int(p.stamp_ns), float(np.abs(c - r).max())) for p, r, _ in candidates[:3]]})
    out["failures"] = out["failures"][:10]
    return out
