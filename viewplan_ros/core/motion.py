"""Joint-space motion in a cell: collision-free paths, time-parameterised trajectories, checks.

A path is a list of joint-space waypoints joined by straight segments, every segment checked
for collisions at a fixed joint resolution: the straight line if it is free, else through a
retreat (the arm folded to its home shape, then home itself), else a bounded RRT-Connect with a
fixed seed, shortcut afterwards. Each segment is timed as a synchronised trapezoid (all joints
start and stop together and move along the straight segment, at most at the cell's joint
velocities and accelerations, at rest at every waypoint), so the executed motion stays on the
checked segments. Knots sit at the phase boundaries with their velocities; cubic Hermite
interpolation between knots (what a ros2_control joint trajectory controller does with
positions and velocities) reproduces the trapezoid exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

if TYPE_CHECKING:
    from .cell import Cell

#: Resolution (rad, largest joint step) of the final check of a planned path.
VERIFY_STEP = 0.01
#: RRT-Connect budget: tree extensions, extension length (rad), goal-sampling seed.
RRT_ITERATIONS = 1500
RRT_STEP = 0.3
RRT_SEED = 0
#: Random shortcut attempts on an RRT path.
SHORTCUTS = 60


class PathError(RuntimeError):
    """No collision-free path: the message names the blocking bodies."""


@dataclass(frozen=True)
class JointTrajectoryPlan:
    """A timed joint trajectory (knots with positions and velocities), as JointTrajectory."""

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at ``t`` s (clamped to the trajectory): cubic Hermite
        between knots, exact for the trapezoidal segments this module writes."""
        times = self.times
        if len(times) == 1 or t <= times[0]:
            return self.positions[0].copy(), self.velocities[0].copy()
        if t >= times[-1]:
            return self.positions[-1].copy(), self.velocities[-1].copy()
        k = int(np.searchsorted(times, t, side="right")) - 1
        h = float(times[k + 1] - times[k])
        s = (t - float(times[k])) / h
        p0, p1 = self.positions[k], self.positions[k + 1]
        m0, m1 = self.velocities[k] * h, self.velocities[k + 1] * h
        s2, s3 = s * s, s * s * s
        position = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0
                    + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1)
        velocity = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0
                    + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * m1) / h
        return position, velocity


# --------------------------------------------------------------------------- checks


def _configs(cell: Cell, configs: np.ndarray, what: str) -> np.ndarray:
    out = np.asarray(configs, dtype=np.float64)
    if out.ndim == 1:
        out = out[None, :]
    if out.ndim != 2 or out.shape[1] != len(cell.joint_names):
        raise ValueError(f"{what} needs rows of {len(cell.joint_names)} joints "
                         f"({', '.join(cell.joint_names)}), got shape {out.shape}")
    return out


def _steps(a: np.ndarray, b: np.ndarray, max_step: float) -> int:
    return max(1, int(math.ceil(float(np.max(np.abs(b - a))) / max_step)))


def _segment_blocked(cell: Cell, a: np.ndarray, b: np.ndarray, max_step: float
                     ) -> tuple[tuple[str, str], ...] | None:
    """The colliding bodies at the first blocked point of the segment a -> b (a excluded),
    or None if the whole segment is free."""
    n = _steps(a, b, max_step)
    for i in range(1, n + 1):
        q = a + (b - a) * (i / n)
        if cell.in_collision(q):
            return tuple(cell.collisions(q)) or (("?", "?"),)
    return None


def _path_blocked(cell: Cell, waypoints: list[np.ndarray], max_step: float
                  ) -> tuple[tuple[str, str], ...] | None:
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        pairs = _segment_blocked(cell, a, b, max_step)
        if pairs is not None:
            return pairs
    return None


def _names(pairs: tuple[tuple[str, str], ...]) -> str:
    return ", ".join(f"{a}/{b}" for a, b in pairs)


def check_states(cell: Cell, configs: np.ndarray, max_step: float = 0.01) -> list[str]:
    """Independent dense re-check of recorded joint states: each state within the limits and
    collision-free, and the straight segment between consecutive states subdivided to
    ``max_step`` rad and checked too. Returns one message per problem, [] if all is fine."""
    if not max_step > 0:
        raise ValueError(f"max_step must be > 0 rad, got {max_step}")
    states = _configs(cell, configs, "check_states")
    problems: list[str] = []
    for i, q in enumerate(states):
        if not np.all(np.isfinite(q)):
            problems.append(f"state {i}: non-finite joint values {q.tolist()}")
            continue
        if not cell.within_limits(q):
            problems.append(f"state {i}: outside joint limits: "
                            + "; ".join(cell.limit_violations(q)))
        pairs = cell.collisions(q)
        if pairs:
            problems.append(f"state {i}: collision: {_names(tuple(pairs))}")
    for i in range(len(states) - 1):
        a, b = states[i], states[i + 1]
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            continue
        n = _steps(a, b, max_step)
        for k in range(1, n):
            q = a + (b - a) * (k / n)
            if cell.in_collision(q):
                problems.append(f"segment {i}-{i + 1} at {k / n:.2f}: collision: "
                                f"{_names(tuple(cell.collisions(q)))}")
                break
    return problems


def joint_path_length(configs: np.ndarray) -> float:
    """Sum of |dq| over the joints and consecutive states (rad; the turntable counts as a
    joint): the joint-space length of a path or a recorded motion."""
    q = np.asarray(configs, dtype=np.float64)
    if q.ndim != 2 or len(q) < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(q, axis=0))))


# --------------------------------------------------------------------------- planning


def _endpoint(cell: Cell, q: np.ndarray, what: str) -> np.ndarray:
    q = _configs(cell, q, what)[0]
    if not np.all(np.isfinite(q)):
        raise PathError(f"{what} has non-finite joint values: {q.tolist()}")
    if not cell.within_limits(q):
        raise PathError(f"{what} is outside the joint limits: "
                        + "; ".join(cell.limit_violations(q)))
    pairs = cell.collisions(q)
    if pairs:
        raise PathError(f"{what} is in collision: {_names(tuple(pairs))}")
    return q


def _retreats(cell: Cell, start: np.ndarray, goal: np.ndarray) -> list[list[np.ndarray]]:
    """Intermediate waypoints to try: the arm folded to the home shape (lift, elbow and
    wrist 1 from home, the pan, the other wrists and the turntable kept), then home."""
    def folded(q: np.ndarray) -> np.ndarray:
        out = q.copy()
        out[1:4] = cell.home[1:4]
        return out

    home = cell.home.copy()
    fs, fg = folded(start), folded(goal)
    mid = fs.copy()
    mid[0], mid[4:] = goal[0], goal[4:]
    options = [[fs, fg], [fs, mid, fg], [home], [fs, home, fg]]
    return [[start, *w, goal] for w in options]


def plan_path(cell: Cell, start: np.ndarray, goal: np.ndarray,
              max_step: float = 0.05) -> np.ndarray:
    """Collision-free joint-space waypoints (m, n) from start to goal, each straight segment
    checked at ``max_step`` rad and the result re-checked at VERIFY_STEP: the straight line,
    else through a retreat, else a bounded RRT-Connect. Raises PathError naming what blocks."""
    if not max_step > 0:
        raise ValueError(f"max_step must be > 0 rad, got {max_step}")
    start = _endpoint(cell, start, "start")
    goal = _endpoint(cell, goal, "goal")
    fine = min(max_step, VERIFY_STEP)
    tried: list[str] = []
    direct = [start, goal]
    pairs = _path_blocked(cell, direct, max_step) or _path_blocked(cell, direct, fine)
    if pairs is None:
        return np.array(direct)
    tried.append(f"straight line blocked by {_names(pairs)}")
    blocked = None
    for waypoints in _retreats(cell, start, goal):
        if any(not cell.within_limits(w) for w in waypoints):
            continue
        pairs = _path_blocked(cell, waypoints, max_step) or _path_blocked(cell, waypoints, fine)
        if pairs is None:
            return _dedupe(waypoints)
        blocked = pairs
    if blocked is not None:
        tried.append(f"retreats blocked (last by {_names(blocked)})")
    path = _rrt_connect(cell, start, goal, max_step)
    if path is not None:
        path = _shortcut(cell, path, max_step)
        if _path_blocked(cell, path, fine) is None:
            return _dedupe(path)
    tried.append(f"RRT-Connect found no path in {RRT_ITERATIONS} extensions")
    raise PathError("no collision-free path: " + "; ".join(tried))


def _dedupe(waypoints: list[np.ndarray]) -> np.ndarray:
    out = [waypoints[0]]
    for w in waypoints[1:]:
        if np.max(np.abs(w - out[-1])) > 1e-9:
            out.append(w)
    if len(out) == 1:
        out.append(waypoints[-1])
    return np.array(out)


def _rrt_connect(cell: Cell, start: np.ndarray, goal: np.ndarray, max_step: float
                 ) -> list[np.ndarray] | None:
    """Bidirectional RRT (Kuffner and LaValle 2000) in the joint box, seeded, bounded."""
    rng = np.random.default_rng(RRT_SEED)
    lower, upper = cell.lower, cell.upper
    trees = ([start], [goal])
    parents: tuple[list[int], list[int]] = ([-1], [-1])

    def extend(tree: int, target: np.ndarray) -> tuple[int, bool]:
        nodes = np.asarray(trees[tree])
        near = int(np.argmin(np.sum(np.abs(nodes - target), axis=1)))
        base = trees[tree][near]
        delta = target - base
        length = float(np.max(np.abs(delta)))
        reached = length <= RRT_STEP
        new = target if reached else base + delta * (RRT_STEP / length)
        if _segment_blocked(cell, base, new, max_step) is not None:
            return -1, False
        trees[tree].append(new)
        parents[tree].append(near)
        return len(trees[tree]) - 1, reached

    def branch(tree: int, index: int) -> list[np.ndarray]:
        out = []
        while index >= 0:
            out.append(trees[tree][index])
            index = parents[tree][index]
        return out

    a = 0
    for _ in range(RRT_ITERATIONS):
        sample = rng.uniform(lower, upper)
        index, _ = extend(a, sample)
        if index >= 0:
            target = trees[a][index]
            b = 1 - a
            while True:   # connect: grow the other tree towards the new node
                other, reached = extend(b, target)
                if other < 0:
                    break
                if reached:
                    first, second = branch(a, index)[::-1], branch(b, other)
                    path = first + second[1:]
                    return path if a == 0 else path[::-1]
        a = 1 - a
    return None


def _shortcut(cell: Cell, path: list[np.ndarray], max_step: float) -> list[np.ndarray]:
    rng = np.random.default_rng(RRT_SEED)
    path = list(path)
    for _ in range(SHORTCUTS):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if _segment_blocked(cell, path[i], path[j], max_step) is None:
            path = path[:i + 1] + path[j:]
    return path


# --------------------------------------------------------------------------- timing


def _trapezoid(distance: float, velocity: float, acceleration: float
               ) -> tuple[float, float, float]:
    """(accelerating time, cruising time, peak rate) of the fastest rest-to-rest profile of
    a unit-free coordinate over ``distance`` with the given rate and acceleration bounds."""
    if distance * acceleration >= velocity * velocity:
        t_acc = velocity / acceleration
        return t_acc, distance / velocity - t_acc, velocity
    t_acc = math.sqrt(distance / acceleration)
    return t_acc, 0.0, acceleration * t_acc


def time_parameterize(cell: Cell, waypoints: np.ndarray) -> JointTrajectoryPlan:
    """A trapezoidal, joint-synchronised timing of a waypoint path, at rest at each
    waypoint: along every segment q = a + (b - a) s(t), s a trapezoid in [0, 1] whose rate
    and acceleration keep every joint within the cell's max velocity and acceleration."""
    path = _configs(cell, waypoints, "time_parameterize")
    if not np.all(np.isfinite(path)):
        raise ValueError("waypoints have non-finite joint values")
    times, positions, velocities = [0.0], [path[0]], [np.zeros(path.shape[1])]
    for a, b in zip(path[:-1], path[1:]):
        delta = b - a
        moving = np.abs(delta) > 1e-12
        if not np.any(moving):
            continue
        rate = float(np.min(cell.max_velocity[moving] / np.abs(delta[moving])))
        accel = float(np.min(cell.max_acceleration[moving] / np.abs(delta[moving])))
        t_acc, t_cruise, peak = _trapezoid(1.0, rate, accel)
        t0 = times[-1]
        s_acc = 0.5 * accel * t_acc * t_acc
        if t_cruise > 1e-12:
            times += [t0 + t_acc, t0 + t_acc + t_cruise]
            positions += [a + delta * s_acc, b - delta * s_acc]
            velocities += [delta * peak, delta * peak]
        else:
            times.append(t0 + t_acc)
            positions.append(a + delta * 0.5)
            velocities.append(delta * peak)
        times.append(t0 + 2 * t_acc + t_cruise)
        positions.append(b.copy())
        velocities.append(np.zeros(path.shape[1]))
    return JointTrajectoryPlan(tuple(cell.joint_names), np.array(times), np.array(positions),
                               np.array(velocities))


def motion_time(cell: Cell, start: np.ndarray, goal: np.ndarray) -> float:
    """Seconds to move from start to goal: plan_path, then time_parameterize."""
    return time_parameterize(cell, plan_path(cell, start, goal)).duration


# --------------------------------------------------------------------------- recorded motion


def check_motion(cell: Cell, stamps: np.ndarray, configs: np.ndarray, speedup: float = 1.0,
                 max_gap: float | None = None, tolerance: float = 0.01,
                 min_interval: float = 1e-3, max_step: float = 0.01) -> list[str]:
    """:func:`check_states` plus the timing of recorded joint states, so a fault in time (an
    executor running too fast, a stop that breaks the acceleration limit, lost states) shows
    up as well as one in space.

    Velocities are |dq| / (dt * speedup) between states (simulated time), accelerations the
    change of those mean velocities over the time between the intervals' midpoints: a motion
    within the limits keeps both within them (mean values of a bounded, Lipschitz velocity).
    States closer than ``min_interval`` s of stamp time to the last one used are skipped for
    the timing checks (stamp rounding would dominate such short intervals).

    :param stamps: (k,) stamp of each state [s], in the stamps' own (wall) time, best from
        the first one (seconds since the epoch as floats lose ~0.2 us of precision).
    :param speedup: simulated seconds per stamp second (robot_node ``speedup``).
    :param max_gap: largest allowed time between consecutive stamps [s] (None: unchecked);
        a larger gap means states were lost (or the executor stalled).
    :param tolerance: relative slack on the velocity and acceleration limits.
    """
    if not speedup > 0:
        raise ValueError(f"speedup must be > 0, got {speedup}")
    states = _configs(cell, configs, "check_motion")
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if len(t) != len(states):
        raise ValueError(f"check_motion needs one stamp per state: {len(t)} stamps, "
                         f"{len(states)} states")
    problems = check_states(cell, states, max_step)
    gaps = np.diff(t)
    for i in np.flatnonzero(gaps < 0)[:3]:
        problems.append(f"stamps {i}-{i + 1} go back in time by {-gaps[i]:.6f} s")
    if max_gap is not None:
        for i in np.flatnonzero(gaps > max_gap)[:3]:
            problems.append(f"gap of {gaps[i]:.3f} s between states {i} and {i + 1} (more "
                            f"than {max_gap:.3f} s: states lost or the executor stalled)")
    keep = [0]
    for i in range(1, len(t)):
        if t[i] - t[keep[-1]] >= min_interval:
            keep.append(i)
    if len(keep) < 2:
        return problems
    q, dt = states[keep], np.diff(t[keep]) * speedup
    velocity = np.diff(q, axis=0) / dt[:, None]
    names = list(cell.joint_names)
    fast = np.argwhere(np.abs(velocity) > cell.max_velocity * (1.0 + tolerance))
    for k, j in fast[:3]:
        problems.append(f"states {keep[k]}-{keep[k + 1]}: {names[j]} moves at "
                        f"{abs(velocity[k, j]):.4f} rad/s, beyond its limit "
                        f"{cell.max_velocity[j]:.4f} rad/s")
    if len(velocity) >= 2:
        acceleration = np.diff(velocity, axis=0) / ((dt[:-1] + dt[1:]) / 2.0)[:, None]
        hard = np.argwhere(np.abs(acceleration) > cell.max_acceleration * (1.0 + tolerance))
        for k, j in hard[:3]:
            problems.append(f"state {keep[k + 1]}: {names[j]} accelerates at "
                            f"{abs(acceleration[k, j]):.4f} rad/s^2, beyond its limit "
                            f"{cell.max_acceleration[j]:.4f} rad/s^2")
    return problems


# --------------------------------------------------------------------------- execution
# A trajectory given from outside (a JointTrajectory, as a joint_trajectory_controller takes
# it) is checked against the cell and executed as the controller interpolates it: positions
# only, straight segments (here each one synchronised stop-to-stop trapezoid, so the path
# stays the checked segment); positions and velocities, a cubic Hermite curve through them.

#: A first trajectory point at 0 s may repeat the current state within this [rad].
START_TOLERANCE = 1e-3
#: Relative slack on the velocity/acceleration checks (rounding of time_from_start).
LIMIT_SLACK = 1e-6
#: Largest trajectory taken: points, duration [s], joint path length [rad]. The dense
#: collision check of a larger one would hold the robot's command thread for seconds.
MAX_TRAJECTORY_POINTS = 2000
MAX_TRAJECTORY_DURATION = 600.0
MAX_TRAJECTORY_PATH = 100.0
#: Joint step [rad] of the dense sampling of a curved (Hermite) trajectory: where it is
#: collision-checked, and the states the executor publishes along it.
CURVE_STEP = 0.01


class TrajectoryRefused(ValueError):
    """A JointTrajectory the robot does not execute; the text says why."""


class Motion(Protocol):
    """What the executor samples: a joint path in time."""

    duration: float
    corner_times: np.ndarray  # times where the path bends: published as extra states
    final: np.ndarray

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


class PlanMotion:
    """A :class:`~viewplan_ros.core.motion.JointTrajectoryPlan` as the executor samples it.

    :param corner_times: the states to publish besides the ticks (default the knots: exact
        for the straight segments of :func:`time_parameterize`; a curve's dense sampling).
    """

    def __init__(self, plan: JointTrajectoryPlan, corner_times: np.ndarray | None = None
                 ) -> None:
        self.plan = plan
        self.duration = float(plan.duration)
        self.corner_times = np.asarray(plan.times if corner_times is None else corner_times,
                                       dtype=float)
        self.final = np.asarray(plan.positions[-1], dtype=float)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        q, dq = self.plan.sample(min(max(t, 0.0), self.duration))
        return np.asarray(q, dtype=float), np.asarray(dq, dtype=float)


class SegmentMotion:
    """Straight joint-space segments through given points, each reached at its given time.

    Every segment is one synchronised stop-to-stop trapezoid (all joints on one time law,
    so the path stays the straight segment that was collision-checked), with the largest
    acceleration the limiting joint allows and the cruise speed that arrives on time.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray, max_velocity: np.ndarray,
                 max_acceleration: np.ndarray) -> None:
        self.times = np.asarray(times, dtype=float)
        self.positions = np.asarray(positions, dtype=float)
        self.duration = float(self.times[-1])
        self.corner_times = self.times.copy()
        self.final = self.positions[-1].copy()
        self._profiles = [segment_profile(self.positions[i + 1] - self.positions[i],
                                          self.times[i + 1] - self.times[i], max_velocity,
                                          max_acceleration)
                          for i in range(len(self.times) - 1)]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        t = min(max(t, 0.0), self.duration)
        i = min(int(np.searchsorted(self.times, t, side="right")) - 1, len(self._profiles) - 1)
        start, delta = self.positions[i], self.positions[i + 1] - self.positions[i]
        s, ds = self._profiles[i].at(t - self.times[i])
        return start + s * delta, ds * delta


class BrakeMotion:
    """From (q, dq) to rest along the current direction of motion, every joint decelerating
    uniformly and the limiting one at its acceleration limit: how a preempted motion stops.
    On a straight segment (every goal's path) that is the segment itself."""

    def __init__(self, q: np.ndarray, dq: np.ndarray, max_acceleration: np.ndarray) -> None:
        self.start = np.asarray(q, dtype=float).copy()
        self.velocity = np.asarray(dq, dtype=float).copy()
        self.duration = float(np.max(np.abs(self.velocity) / max_acceleration))
        self.final = self.start + self.velocity * (self.duration / 2.0)
        self.corner_times = np.array([0.0, self.duration])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self.duration <= 0.0:
            return self.start.copy(), np.zeros_like(self.start)
        t = min(max(t, 0.0), self.duration)
        return (self.start + self.velocity * (t - t * t / (2.0 * self.duration)),
                self.velocity * (1.0 - t / self.duration))


class RemainderMotion:
    """What is left of ``motion`` after ``elapsed`` s, from there on."""

    def __init__(self, motion: Motion, elapsed: float) -> None:
        self.motion, self.offset = motion, float(elapsed)
        self.duration = max(float(motion.duration) - self.offset, 0.0)
        corners = np.asarray(motion.corner_times, dtype=float) - self.offset
        self.corner_times = corners[corners > 0.0]
        self.final = np.asarray(motion.final, dtype=float)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.motion.sample(self.offset + min(max(t, 0.0), self.duration))


class DelayedStop:
    """``motion`` on from ``elapsed`` s until ``stop_at``, then ``brake`` (its
    :func:`stop_motion` at ``stop_at``): a preemption whose rest was known before it began,
    so the next motion could be checked from there while this one still ran."""

    def __init__(self, motion: Motion, elapsed: float, stop_at: float, brake: Motion) -> None:
        self.before, self.brake = RemainderMotion(motion, elapsed), brake
        self.lead = max(float(stop_at) - float(elapsed), 0.0)
        self.duration = self.lead + float(brake.duration)
        brake_corners = np.asarray(brake.corner_times, dtype=float)
        self.corner_times = np.concatenate([
            self.before.corner_times[self.before.corner_times < self.lead], [self.lead],
            self.lead + brake_corners[brake_corners > 0.0]])
        self.final = np.asarray(brake.final, dtype=float)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        t = min(max(t, 0.0), self.duration)
        if t < self.lead:
            return self.before.sample(t)
        return self.brake.sample(t - self.lead)


def stop_motion(cell: Cell, motion: Motion, elapsed: float) -> Motion:
    """How ``motion``, ``elapsed`` s in, comes to rest when preempted: a :class:`BrakeMotion`
    within the acceleration limits when its straight braking line stays within the limits
    and free of collisions (always on a goal's straight segments), else the rest of the
    motion itself (checked already), never an instant stop."""
    q, dq = motion.sample(elapsed)
    brake = BrakeMotion(q, dq, cell.max_acceleration)
    if brake.duration <= 0.0:
        return brake
    if cell.within_limits(brake.final) and not check_states(
            cell, np.stack([brake.start, brake.final]), VERIFY_STEP):
        return brake
    return RemainderMotion(motion, elapsed)


@dataclass(frozen=True)
class Trapezoid:
    """s(t) from 0 to 1 in ``duration`` with acceleration ``accel`` and cruise ``speed``."""

    duration: float
    accel: float
    speed: float

    def at(self, t: float) -> tuple[float, float]:
        """(s, ds/dt) at ``t`` seconds into the segment."""
        if self.speed == 0.0:  # a hold: the segment does not move
            return (1.0 if t >= self.duration else 0.0), 0.0
        ramp = self.speed / self.accel
        if t <= 0.0:
            return 0.0, 0.0
        if t >= self.duration:
            return 1.0, 0.0
        if t < ramp:
            return 0.5 * self.accel * t * t, self.accel * t
        if t <= self.duration - ramp:
            return 0.5 * self.accel * ramp * ramp + self.speed * (t - ramp), self.speed
        left = self.duration - t
        return 1.0 - 0.5 * self.accel * left * left, self.accel * left


def segment_profile(delta: np.ndarray, duration: float, max_velocity: np.ndarray,
                    max_acceleration: np.ndarray, names: Sequence[str] | None = None
                    ) -> Trapezoid:
    """The time law that moves by ``delta`` in exactly ``duration`` s within the limits.

    Raises ValueError naming the limiting joint (``names``) when the duration is too short.
    """
    moving = np.abs(delta) > 1e-12
    if not np.any(moving):
        return Trapezoid(duration, 1.0, 0.0)
    speeds = max_velocity[moving] / np.abs(delta[moving])  # largest ds/dt each joint allows
    accels = max_acceleration[moving] / np.abs(delta[moving])
    v_max, a_max = float(np.min(speeds)), float(np.min(accels))
    shortest = (1.0 / v_max + v_max / a_max) if v_max * v_max <= a_max else 2.0 / math.sqrt(a_max)
    if duration < shortest * (1.0 - LIMIT_SLACK):
        j = int(np.flatnonzero(moving)[np.argmin(np.minimum(speeds, accels * duration))])
        joint = names[j] if names is not None else f"#{j}"
        raise ValueError(f"needs at least {shortest:.3f} s within the velocity and "
                         f"acceleration limits, has {duration:.3f} s (limiting joint "
                         f"{joint})")
    disc = max(a_max * a_max * duration * duration - 4.0 * a_max, 0.0)
    speed = min((a_max * duration - math.sqrt(disc)) / 2.0, v_max)
    return Trapezoid(duration, a_max, speed)


@dataclass(frozen=True)
class TrajectoryPoints:
    """A JointTrajectory's points in the cell's joint order, checked as far as that needs no
    start state (names, sizes, finite values, limits, timing order, size caps)."""

    times: np.ndarray               # (k,) time_from_start [s]
    positions: np.ndarray           # (k, n)
    velocities: np.ndarray | None   # (k, n) when every point has them, else None
    accelerations_given: bool = False  # checked (sizes, finite) but not followed: the curve
    #                                    is cubic Hermite through positions and velocities


def parse_trajectory(cell: Cell, names: Sequence[str], times: Sequence[float],
                     positions: Sequence[Sequence[float]],
                     velocities: Sequence[Sequence[float]],
                     accelerations: Sequence[Sequence[float]] | None = None
                     ) -> TrajectoryPoints:
    """The checks of a joint trajectory that do not depend on where the arm is, so a bad
    trajectory is refused before it stops a running motion. Raises TrajectoryRefused.
    ``accelerations`` (MoveIt sends them) must have one per joint and be finite where given;
    they are not followed (:class:`TrajectoryPoints`)."""
    from .cell import LIMIT_TOLERANCE

    known = list(cell.joint_names)
    names = list(names)
    if not names and not len(positions):
        raise TrajectoryRefused("empty (no joint names, no points): a stop, not a motion "
                                "(robot_node brakes the arm on one)")
    if not names:
        raise TrajectoryRefused("no joint names")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise TrajectoryRefused(f"joint names repeated: {repeated}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise TrajectoryRefused(f"unknown joint name(s) {unknown}; this cell has {known}")
    missing = [n for n in known if n not in names]
    if missing:
        raise TrajectoryRefused(f"missing joint name(s) {missing}: every joint of the cell "
                                f"must be named")
    if not len(positions):
        raise TrajectoryRefused("no points")
    if len(positions) > MAX_TRAJECTORY_POINTS:
        raise TrajectoryRefused(f"{len(positions)} points, more than the "
                                f"{MAX_TRAJECTORY_POINTS} this robot takes in one trajectory")
    order = [names.index(n) for n in known]
    n = len(known)
    with_velocity = [len(v) > 0 for v in velocities]
    if any(with_velocity) and not all(with_velocity):
        raise TrajectoryRefused("velocities given for some points but not all (give them "
                                "for every point, or for none)")
    for i, acceleration in enumerate(accelerations or []):
        if len(acceleration) not in (0, len(known)):
            raise TrajectoryRefused(f"point {i} has {len(acceleration)} accelerations for "
                                    f"{len(known)} joints")
        if not np.all(np.isfinite(np.asarray(acceleration, dtype=float))):
            raise TrajectoryRefused(f"point {i} has NaN/inf accelerations: "
                                    f"{list(acceleration)}")
    rows, speeds = [], []
    for i, (point, velocity) in enumerate(zip(positions, velocities)):
        if len(point) != n:
            raise TrajectoryRefused(f"point {i} has {len(point)} positions for {n} joints")
        if len(velocity) not in (0, n):
            raise TrajectoryRefused(f"point {i} has {len(velocity)} velocities for {n} joints")
        q = np.asarray(point, dtype=float)[order]
        v = np.asarray(velocity, dtype=float)[order] if len(velocity) else np.zeros(n)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise TrajectoryRefused(f"point {i} has NaN/inf: positions {list(q)}, "
                                    f"velocities {list(v)}")
        rows.append(q)
        speeds.append(v)
    stamps = [float(t) for t in times]
    if not all(math.isfinite(t) for t in stamps) or stamps[0] < 0:
        raise TrajectoryRefused(f"time_from_start must be finite and >= 0, got {stamps[0]}")
    for i in range(1, len(stamps)):
        if stamps[i] <= stamps[i - 1]:
            raise TrajectoryRefused(f"time_from_start does not increase at point {i} "
                                    f"({stamps[i]:.6g} s after {stamps[i - 1]:.6g} s)")
    if stamps[-1] > MAX_TRAJECTORY_DURATION:
        raise TrajectoryRefused(f"lasts {stamps[-1]:.1f} s, longer than the "
                                f"{MAX_TRAJECTORY_DURATION:.0f} s this robot takes")
    for i, (q, v) in enumerate(zip(rows, speeds)):
        # the tolerance of Cell.within_limits: the arm's own state at a limit is allowed
        beyond = np.flatnonzero((q < cell.lower - LIMIT_TOLERANCE)
                                | (q > cell.upper + LIMIT_TOLERANCE))
        if beyond.size:
            j = int(beyond[0])
            raise TrajectoryRefused(
                f"point {i}: {known[j]} = {q[j]:.4f} rad beyond its limits "
                f"[{cell.lower[j]:.4f}, {cell.upper[j]:.4f}]")
        fast = np.flatnonzero(np.abs(v) > cell.max_velocity * (1.0 + LIMIT_SLACK))
        if fast.size:
            j = int(fast[0])
            raise TrajectoryRefused(f"point {i}: {known[j]} velocity {v[j]:.4f} rad/s beyond "
                                    f"its limit {cell.max_velocity[j]:.4f} rad/s")
    if any(with_velocity) and np.max(np.abs(speeds[-1])) > 1e-9:
        raise TrajectoryRefused("the last point has non-zero velocities: the arm must come "
                                "to rest at the end of a trajectory")
    path = joint_path_length(np.array(rows))
    if path > MAX_TRAJECTORY_PATH:
        raise TrajectoryRefused(f"joint path of {path:.1f} rad, "
                                f"longer than the {MAX_TRAJECTORY_PATH:.0f} rad this robot "
                                f"checks in one trajectory")
    return TrajectoryPoints(np.array(stamps), np.array(rows),
                            np.array(speeds) if any(with_velocity) else None,
                            any(len(a) for a in accelerations or []))


def _hermite_limits(plan: JointTrajectoryPlan, names: Sequence[str], max_velocity: np.ndarray,
                    max_acceleration: np.ndarray) -> None:
    """Velocity and acceleration limits along a cubic Hermite curve, exactly: per segment
    the acceleration is linear in time (its extremes at the knots) and the velocity
    quadratic (its extreme at the knots or where the acceleration is zero)."""
    for k in range(len(plan.times) - 1):
        h = float(plan.times[k + 1] - plan.times[k])
        p0, p1 = plan.positions[k], plan.positions[k + 1]
        v0, v1 = plan.velocities[k], plan.velocities[k + 1]
        a0 = (6.0 * (p1 - p0) - h * (4.0 * v0 + 2.0 * v1)) / (h * h)
        a1 = (-6.0 * (p1 - p0) + h * (2.0 * v0 + 4.0 * v1)) / (h * h)
        _refuse_beyond(np.maximum(np.abs(a0), np.abs(a1)), max_acceleration, names,
                       f"segment to point {k}", "accelerates at", "rad/s^2")
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(np.abs(a0 - a1) > 1e-12, a0 / (a0 - a1), 0.0)
        s = np.clip(s, 0.0, 1.0)
        middle = (v0 + a0 * s * h + 0.5 * (a1 - a0) * s * s * h)  # v(t) with a linear a(t)
        _refuse_beyond(np.maximum(np.maximum(np.abs(v0), np.abs(v1)), np.abs(middle)),
                       max_velocity, names, f"segment to point {k}", "moves at", "rad/s")


def _refuse_beyond(peak: np.ndarray, limit: np.ndarray, names: Sequence[str], where: str,
                   verb: str, unit: str) -> None:
    """TrajectoryRefused naming the first joint whose ``peak`` exceeds its ``limit``."""
    over = np.flatnonzero(peak > limit * (1.0 + LIMIT_SLACK))
    if over.size:
        j = int(over[0])
        raise TrajectoryRefused(f"{where}: {names[j]} {verb} {peak[j]:.4f} {unit} along the "
                                f"curve, beyond its limit {limit[j]:.4f} {unit}")


def _dense_times(plan: JointTrajectoryPlan, step: float) -> np.ndarray:
    """Times along a curved trajectory at which no joint moves more than about ``step``.
    The curve's joint path (as :func:`joint_path_length` measures it) is capped at
    MAX_TRAJECTORY_PATH here, before any collision check: knots at one pose with large
    velocities between them travel far along the curve while their straight path is 0."""
    out, travelled = [0.0], 0.0
    for k in range(len(plan.times) - 1):
        t0, t1 = float(plan.times[k]), float(plan.times[k + 1])
        fine = np.linspace(t0, t1, 33)
        q = np.array([plan.sample(t)[0] for t in fine])
        moved = np.sum(np.abs(np.diff(q, axis=0)), axis=0)
        travelled += float(np.sum(moved))
        if travelled > MAX_TRAJECTORY_PATH:
            raise TrajectoryRefused(
                f"joint path of more than {MAX_TRAJECTORY_PATH:.0f} rad along the curve by "
                f"point {k + 1} (the velocities carry the joints far beyond the knots), "
                f"longer than this robot checks in one trajectory")
        count = max(1, int(math.ceil(float(np.max(moved)) / step)))
        out += list(np.linspace(t0, t1, count + 1)[1:])
    return np.array(out)


def trajectory_motion(cell: Cell, start: np.ndarray, points: TrajectoryPoints) -> Motion:
    """The motion of checked points from ``start`` (the arm at rest there), or
    TrajectoryRefused naming why: a first point at 0 s that is not the start, a segment
    faster than the velocity or acceleration limits allow, a path that collides.

    Without velocities each segment is a synchronised stop-to-stop trapezoid on the straight
    line; with velocities a cubic Hermite curve, as joint_trajectory_controller interpolates,
    limits checked along it and collisions on its dense sampling (CURVE_STEP)."""
    known = list(cell.joint_names)
    start = np.asarray(start, dtype=float)
    rows, times = points.positions, points.times
    speeds = points.velocities
    if times[0] == 0.0:
        if np.max(np.abs(rows[0] - start)) > START_TOLERANCE:
            raise TrajectoryRefused("point 0 at time_from_start 0 is not the current state "
                                    "(a trajectory starts where the arm is)")
        rows, times = rows[1:], times[1:]
        speeds = None if speeds is None else speeds[1:]
        if not len(rows):
            raise TrajectoryRefused("only the current state, nothing to execute")
    path = np.vstack([start, rows])
    stamps = np.concatenate([[0.0], times])
    if speeds is not None:
        velocities = np.vstack([np.zeros(len(start)), speeds])
        plan = JointTrajectoryPlan(tuple(known), stamps, path, velocities)
        _hermite_limits(plan, known, cell.max_velocity, cell.max_acceleration)
        dense = _dense_times(plan, CURVE_STEP)
        samples = np.array([plan.sample(t)[0] for t in dense])
        _refuse_collisions(cell, samples)
        return PlanMotion(plan, dense)
    for i in range(len(stamps) - 1):
        try:
            segment_profile(path[i + 1] - path[i], stamps[i + 1] - stamps[i],
                            cell.max_velocity, cell.max_acceleration, known)
        except ValueError as exc:
            raise TrajectoryRefused(f"segment to point {i}: {exc}") from exc
    _refuse_collisions(cell, path)
    return SegmentMotion(stamps, path, cell.max_velocity, cell.max_acceleration)


def _refuse_collisions(cell: Cell, path: np.ndarray) -> None:
    problems = check_states(cell, path)
    if problems:
        more = f" (+{len(problems) - 3} more)" if len(problems) > 3 else ""
        raise TrajectoryRefused(f"path not allowed: {'; '.join(problems[:3])}{more}")


def trajectory_from_points(cell: Cell, start: np.ndarray, names: Sequence[str],
                           times: Sequence[float], positions: Sequence[Sequence[float]],
                           velocities: Sequence[Sequence[float]]) -> Motion:
    """Check a joint trajectory against the cell; the motion from ``start`` if it passes:
    :func:`parse_trajectory`, then :func:`trajectory_motion` (TrajectoryRefused naming why).
    Points come in any joint order."""
    return trajectory_motion(cell, start, parse_trajectory(cell, names, times, positions,
                                                           velocities))
