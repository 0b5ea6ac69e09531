"""Plumbing the nodes share: parameter declaration with ranges, object loading, guarded
callbacks, service calls with timeouts, clean spinning."""
from __future__ import annotations

import faulthandler
import functools
import json
import math
import os
import signal
import sys
import threading
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult,
)
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import (
    ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor,
)
from rclpy.node import Node

from ..core.inspection import OBJECT_SEED_RANGE
from ..core.mesh_io import MIN_TARGET_SIZE
from ..core.names import did_you_mean
from ..core.sensor import MAX_DEPTH_NOISE_STD, MAX_FAR, MAX_HEIGHT, MAX_WIDTH, SensorModel
from .shm import remove_own_segments


class ParameterRules:
    """Declares a node's parameters with ranges (rclpy refuses values outside them itself)
    and keeps what a range cannot say: string choices and per-parameter checks.

    Values given at start-up (``-p name:=value``) are checked too: a node started with a
    bad value fails with the reason instead of running with it.
    """

    def __init__(self, node: Node) -> None:
        self.node = node
        self._checks: dict[str, Callable[[Any], str | None]] = {}
        self._distinct: list[tuple[str, str]] = []

    def declare(self, name: str, default: Any, description: str,
                range: tuple[float, float] | None = None,
                choices: tuple[str, ...] | None = None,
                check: Callable[[Any], str | None] | None = None) -> Any:
        """Declare ``name``; ``range`` is inclusive; ``check(value)`` returns a reason to
        refuse or None. Returns the value the node starts with."""
        descriptor = ParameterDescriptor(description=description)
        if range is not None:
            low, high = range
            if isinstance(default, bool) or not isinstance(default, (int, float)):
                raise TypeError(f"parameter {name}: a range needs a numeric default")
            if isinstance(default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                         step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
            descriptor.additional_constraints = f"{low} <= {name} <= {high}"
        if choices is not None:
            descriptor.additional_constraints = f"one of {', '.join(choices)}"
            previous = check
            check = functools.partial(_choice_check, name, choices, previous)
        if check is not None:
            self._checks[name] = check
        value = self.node.declare_parameter(name, default, descriptor).value
        reason = self._checks[name](value) if name in self._checks else None
        if reason:
            raise InvalidParameterValueException(name, value, reason)
        return value

    def declare_frame(self, name: str, default: str, description: str) -> str:
        """A tf frame id parameter: an empty or malformed one is refused by name."""
        return self.declare(name, default, description, check=frame_id_problem)

    def distinct(self, first: str, second: str) -> None:
        """``first`` and ``second`` (declared) must never hold the same value, e.g. the world
        and camera frames: a cloud in one would be read as in the other."""
        self._distinct.append((first, second))
        value = self.node.get_parameter(first).value
        if value == self.node.get_parameter(second).value:
            raise InvalidParameterValueException(
                second, value, f"must differ from {first} (both {value!r})")

    def refusal(self, params) -> SetParametersResult | None:
        """The refusal of a parameter change that breaks a choice or check, else None."""
        for param in params:
            check = self._checks.get(param.name)
            reason = check(param.value) if check else None
            if reason:
                self.node.get_logger().error(f"parameter {param.name} refused: {reason}")
                return SetParametersResult(successful=False, reason=f"{param.name}: {reason}")
        get = getter(self.node, {p.name: p.value for p in params})
        for first, second in self._distinct:
            if get(first) == get(second):
                reason = f"{first} and {second} must differ (both {get(first)!r})"
                self.node.get_logger().error(f"parameter change refused: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        return None


def change_refused(node: Node, problem: Exception | str) -> SetParametersResult:
    """The refusal of a run-time change, logged; the old values stay. An exception (a value
    that did not load) as the loader wrote it where it names file and field (ValueError,
    OSError), else with its type."""
    if isinstance(problem, str):
        reason = problem
    elif isinstance(problem, (ValueError, OSError)):
        reason = str(problem)
    else:
        reason = f"{type(problem).__name__}: {problem}"
    node.get_logger().error(f"parameter change refused: {reason}")
    return SetParametersResult(successful=False, reason=reason)


def frame_id_problem(value: Any) -> str | None:
    """Why ``value`` cannot be a tf frame id (tf2 and RViz drop such messages), or None."""
    if not isinstance(value, str) or not value:
        return f"needs a frame name, got {value!r}"
    if any(c.isspace() for c in value):
        return f"frame {value!r} holds whitespace"
    if value.startswith("/"):
        return f"frame {value!r} starts with '/' (tf2 frame ids do not)"
    return None


def _choice_check(name: str, choices: tuple[str, ...], then: Callable | None,
                  value: Any) -> str | None:
    if value not in choices:
        return f"{value!r} is not one of {list(choices)}"
    return then(value) if then else None


def finite_vector(length: int, positive_last: bool = False) -> Callable[[Any], str | None]:
    """A check for a fixed-length list of finite numbers (e.g. a (φ, θ, r) view)."""
    def check(value: Any) -> str | None:
        try:  # a list from -p, an array.array from `ros2 param set`
            if isinstance(value, (str, bytes)):
                raise TypeError
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            return f"needs {length} numbers, got {value!r}"
        if len(values) != length:
            return f"needs {length} numbers, got {values}"
        if not all(math.isfinite(v) for v in values):
            return f"needs finite numbers, got {values}"
        if positive_last and not values[-1] > 0:
            return f"the last entry (a radius) must be > 0, got {values[-1]}"
        return None
    return check


class CellChoice:
    """A node's ``cell`` parameter (a cell YAML, ``default``, or empty: free space): the cell
    of a value, loaded again whenever the value is set (the file may have changed under the
    same name); a value that does not load is refused with the reason (CellError names file
    and field) and the old cell stays. Pinocchio is imported only once a cell is asked for."""

    def __init__(self) -> None:
        self._loaded: tuple[str, object] | None = None  # (choice, Cell): the last one loaded

    def load(self, choice: str, reload: bool = False):
        """The cell of ``choice``, from memory unless ``reload``; raises CellError."""
        if reload or self._loaded is None or self._loaded[0] != choice:
            from ..core.cell_planning import load_cell

            self._loaded = (choice, load_cell(choice))
        return self._loaded[1]

    def check(self, value) -> str | None:
        """ParameterRules check: None if ``value`` is empty or loads, else the reason."""
        if not isinstance(value, str):
            return f"needs a file path, got {value!r}"
        if not value:
            return None
        try:
            self.load(value, reload=True)
        except ValueError as exc:  # CellError, with the file and field
            return str(exc)
        return None


def declare_object_parameters(rules: ParameterRules) -> None:
    rules.declare("mesh", "", "mesh file to inspect (STL/PLY/OBJ); empty: bundled default motor")
    rules.declare("motor_seed", -1, "generate a starter motor with this seed instead (-1: off)",
                  range=(-1, OBJECT_SEED_RANGE[1]))
    rules.declare("target_size", 0.0, "scale the largest extent to this many metres (0: as is)",
                  range=(0.0, 10.0), check=lambda v: None if v == 0 or v >= MIN_TARGET_SIZE
                  else f"must be 0 (as is) or >= {MIN_TARGET_SIZE:g} m")


def getter(node: Node, overrides: dict | None) -> Callable[[str], Any]:
    """``get(name)``: the value about to be set (``overrides``) or the current one, so a
    change is checked before it is taken."""
    overrides = overrides or {}
    return lambda name: overrides[name] if name in overrides else node.get_parameter(name).value


def object_from_parameters(node: Node, overrides: dict | None = None):
    """(mesh, name) from the mesh/motor_seed/target_size parameters; raises on bad input.

    ``overrides`` holds values about to be set, so a change is checked before it is taken.
    """
    from ..core.objects import load_object  # trimesh: only nodes that load objects pay for it

    get = getter(node, overrides)
    seed = int(get("motor_seed"))
    return load_object(get("mesh") or None, seed if seed >= 0 else None,
                       float(get("target_size")) or None)


def declare_sensor_parameters(rules: ParameterRules) -> None:
    """The sensor model's parameters with the core's limits (sensor.MAX_*) as ranges."""
    defaults = SensorModel()
    rules.declare("width", defaults.width, "image width [px]", range=(1, MAX_WIDTH))
    rules.declare("height", defaults.height, "image height [px]", range=(1, MAX_HEIGHT))
    rules.declare("fov_x_deg", defaults.fov_x_deg, "horizontal opening angle [deg]",
                  range=(0.1, 179.0))
    rules.declare("fov_y_deg", defaults.fov_y_deg, "vertical opening angle [deg]",
                  range=(0.1, 179.0))
    rules.declare("near", defaults.near, "working range start, along the ray [m]",
                  range=(0.0, MAX_FAR))
    rules.declare("far", defaults.far, "working range end, along the ray [m]",
                  range=(0.001, MAX_FAR))
    rules.declare("depth_noise_std", defaults.depth_noise_std,
                  "Gaussian range noise per point [m] (0: ideal)", range=(0.0, MAX_DEPTH_NOISE_STD))


def sensor_from_parameters(node: Node, overrides: dict | None = None) -> SensorModel:
    """The sensor model; raises ValueError on values the model refuses (e.g. near >= far,
    more pixels than sensor.MAX_PIXELS)."""
    get = getter(node, overrides)
    return SensorModel(int(get("width")), int(get("height")), float(get("fov_x_deg")),
                       float(get("fov_y_deg")), float(get("near")), float(get("far")),
                       depth_noise_std=float(get("depth_noise_std")))


def guarded(what: str, service: bool = False):
    """Decorate a callback on external input: any exception becomes a logged refusal that
    names ``what`` and the problem, never a dead node. ``service``: the callback takes
    (request, response) and the response comes back as the callback left it (fill in a
    failure first, then do the work)."""
    def wrap(callback):
        @functools.wraps(callback)
        def run(self, *args):
            try:
                return callback(self, *args)
            except Exception as exc:  # noqa: BLE001 - the node must survive any input
                self.get_logger().error(f"{what} refused: {type(exc).__name__}: {exc}")
                return args[-1] if service else None
        return run
    return wrap


def trigger_json(success: bool, **payload: Any) -> tuple[bool, str]:
    return success, json.dumps(payload, separators=(",", ":"))


def call_service(client, request, timeout: float, what: str,
                 retry_every: float | None = None):
    """Call a service from inside a callback (other threads spin the reply in); raises
    TimeoutError naming ``what`` and the service when it is missing or does not answer.

    ``retry_every``: for idempotent calls (reset, report), re-send when no answer came
    within that many seconds. Right after a server restarts, the graph may still list the
    dead process's service and the first request goes nowhere; a re-sent one is answered.
    """
    deadline = time.monotonic() + timeout
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"{what}: service {client.srv_name} not available within "
                           f"{timeout} s")
    while True:
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: done.set())
        left = deadline - time.monotonic()
        wait = min(left, retry_every) if retry_every else left
        if done.wait(max(wait, 0.0)) and future.result() is not None:
            return future.result()
        client.remove_pending_request(future)
        if time.monotonic() >= deadline:
            raise TimeoutError(f"{what}: no answer from {client.srv_name} within {timeout} s")


#: Goals (by stamp) a node remembers to match another node's answers to them.
MAX_GOALS = 200


def remember(store: dict, key: Any, value: Any, limit: int = MAX_GOALS) -> None:
    """``store[key] = value``, forgetting the oldest entries beyond ``limit``: answers about
    goals nobody waits for (another client's, a lost one) must not pile up in a node that
    runs for days."""
    store[key] = value
    while len(store) > limit:
        store.pop(next(iter(store)))


class StampWaiter:
    """Lets a service callback wait until a subscription has seen a given header stamp."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._latest: dict[str, tuple[tuple[int, int], Any]] = {}

    def put(self, key: str, stamp: tuple[int, int], value: Any) -> None:
        with self._cond:
            self._latest[key] = (stamp, value)
            self._cond.notify_all()

    def latest(self, key: str) -> tuple[tuple[int, int], Any] | None:
        with self._cond:
            return self._latest.get(key)

    def wait_for(self, key: str, stamp: tuple[int, int], timeout: float) -> Any | None:
        """Value stored under ``key`` once its stamp is ``stamp`` or later, else None."""
        def ready() -> bool:
            item = self._latest.get(key)
            return item is not None and item[0] >= stamp

        with self._cond:
            if not self._cond.wait_for(ready, timeout=timeout):
                return None
            return self._latest[key][1]


#: How long an executor's error waits for the signal's shutdown of the context to show.
SHUTDOWN_RACE_S = 2.0


def _shut_down_within(timeout: float) -> bool:
    """Whether the default context is shut down now or within ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while rclpy.ok():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)
    return True


def unknown_parameters(node: Node) -> list[str]:
    """Why each start-up value (``-p``, ``--params-file``) for a name ``node`` never
    declared was dropped, with the nearest declared name: rclpy ignores such values
    silently, so a typo would run the node on its default."""
    given = getattr(node, "_parameter_overrides", {})  # rclpy keeps them only here
    declared = list(node.get_parameters_by_prefix(""))
    return [f"parameter {name!r} given at start-up is not one of {node.get_name()}'s "
            f"parameters and was ignored{did_you_mean(name, declared)}"
            for name in sorted(given) if not node.has_parameter(name)]


#: Seconds a node's teardown may take once its context is shut down (SIGINT/SIGTERM, or
#: after a failed start) or the teardown has begun, before the process exits without it.
#: Seen in CI under load: a tracker node whose inspection had ended still alive 10 s after
#: SIGINT and SIGTERM, stuck in destroy_node with its context up, then killed; the graph's
#: grace per signal is 5 s.
TEARDOWN_S = 3.0


def _bounded_teardown(outcome: dict[str, int], started: threading.Event,
                      done: threading.Event, limit: float) -> None:
    """Daemon thread: once the default context is shut down or the teardown has ``started``
    (whichever comes first), wait ``limit`` seconds for ``done`` (the teardown finished); a
    process whose teardown has not finished then writes every thread's stack and the reason
    to stderr and exits with ``outcome['code']`` (the code the node's stop would have
    returned). Both, since a spin can end with the context still up (seen in CI: a tracker
    node stuck in destroy_node after SIGINT with rclpy.ok() still true)."""
    # polled: SIGINT/SIGTERM shut the context down in rclpy's C signal handler, which runs no
    # Context.on_shutdown callback (tried: none fires on SIGINT, nor in try_shutdown after it)
    while rclpy.ok() and not started.is_set():
        started.wait(0.1)
    if done.wait(limit):
        return
    print(f"stopped: the teardown did not finish within {limit:g} s of the shutdown or its "
          f"start; "
          f"exiting without it (stacks follow)", file=sys.stderr, flush=True)
    try:
        faulthandler.dump_traceback(file=sys.__stderr__, all_threads=True)
    except (AttributeError, ValueError, OSError):
        pass
    sys.stdout.flush()
    remove_own_segments()  # the teardown that would have removed them is cut short
    os._exit(outcome["code"])


def spin_node(factory: Callable[[], Node], threads: int = 1, args: list[str] | None = None,
              teardown_s: float = TEARDOWN_S) -> int:
    """Run one node until SIGINT/SIGTERM; returns the process exit code (0 on clean stop).
    A stop always ends the process: a teardown (node and DDS participant destruction) that
    takes longer than ``teardown_s`` is cut short, said in stderr (``_bounded_teardown``).
    SIGUSR1 writes every thread's stack to stderr (the node's log): what a node that does not
    stop is doing (``NodeGraph.stop`` asks before it kills)."""
    try:  # the process's own stderr (a node's log), also where sys.stderr is replaced
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)
    except (AttributeError, ValueError, OSError):  # no stderr with a file descriptor
        pass
    rclpy.init(args=args if args is not None else sys.argv)
    outcome, started, done = {"code": 0}, threading.Event(), threading.Event()
    threading.Thread(target=_bounded_teardown, args=(outcome, started, done, teardown_s),
                     daemon=True, name="bounded_teardown").start()
    node = None
    code = 0
    try:
        node = factory()
        for problem in unknown_parameters(node):
            node.get_logger().error(problem)
        executor = (MultiThreadedExecutor(num_threads=threads) if threads > 1
                    else SingleThreadedExecutor())
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that cannot start says why and exits non-zero
        if node is not None and _shut_down_within(SHUTDOWN_RACE_S):
            # SIGINT/SIGTERM shut the context down under a spinning executor, which can
            # then raise a plain RuntimeError instead of ExternalShutdownException
            # (ros2/rclpy#1279; seen here under load), even just before the context
            # reads as shut down: a clean stop all the same
            print(f"stopped: the executor raised while shutting down: "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr)
        else:
            print(f"fatal: {type(exc).__name__}: {exc}", file=sys.stderr)
            code = 1
            outcome["code"] = code
    finally:
        started.set()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        done.set()
    return code
