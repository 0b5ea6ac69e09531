"""Start the nodes as separate processes, wait until ready, inspect, stop cleanly.

The four nodes of the inspection, plus robot_node with a robot cell (``GraphConfig.cell``).

``launch`` is not installable from the package index, so this is the orchestration that
``launch_scripts/inspection_graph.py`` and ``viewplan inspect`` use; on a full ROS install
``launch_scripts/inspection.launch.py`` starts the same graph with ``ros2 launch``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from nav_msgs.srv import GetPlan
from rcl_interfaces.srv import GetParameters
from std_srvs.srv import Trigger

from . import interfaces as ifc
from .common import call_service
from .graph_params import FASTDDS_PROFILE, ROUTES, graph_nodes, graph_parameters
from .shm import remove_orphaned_segments

#: The longest a stop waits for a stuck node's stacks (SIGUSR1) before it kills it.
STACK_DUMP_S = 1.0
#: The physical side first (camera, tracker, robot), then planner and executive.
START_WAVES = (("scanner_node", "tracker_node", "robot_node"), ("planner_node", "inspector_node"))
#: A node is ready once this service of it has a server matched by the launcher's client
#: (robot_node offers topics only: its parameter service, answered once it spins, after the
#: cell has loaded).
READY_SERVICE = {
    "scanner_node": (Trigger, ifc.SCANNER_CAPTURE),
    "tracker_node": (Trigger, ifc.TRACKER_REPORT),
    "planner_node": (GetPlan, ifc.PLANNER_NEXT_VIEW),
    "inspector_node": (Trigger, ifc.INSPECTOR_INSPECT),
    "robot_node": (GetParameters, "/robot_node/get_parameters"),
}


@dataclass
class GraphConfig:
    """What a user chooses for one inspection run; None = as the task's parameter file says.

    The parameters every node gets come from :func:`graph_params.graph_parameters` (the
    task's nav2-style YAML file plus these choices), as in the launch file.
    """

    task: str = "coverage"
    mesh: str | None = None
    motor_seed: int | None = None
    target_size: float | None = None
    policy: str | None = None
    checkpoint: str | None = None
    action_mode: str | None = None
    sl_mode: str | None = None
    rl_stall_cone_deg: float | None = None
    rl_stall_gain: float | None = None
    critic_draws: int | None = None
    seed: int | None = None
    target_coverage: float | None = None
    max_views: int | None = None
    state: str | None = None
    n_rois: int | None = None
    roi_points: int | None = None
    object_name: str | None = None
    cache_dir: str | None = None
    cell: str | None = None  # a cell YAML or "default": robot_node moves the camera
    speedup: float | None = None  # robot_node's real-time factor
    robot: str | None = None  # with a cell: "sim" (robot_node, default) or "external"
    params_file: str | None = None
    extra: dict[str, dict] = field(default_factory=dict)

    def parameters(self) -> dict[str, dict]:
        choices = {name: getattr(self, name) for name in ROUTES}
        params = graph_parameters(self.task, self.params_file, **choices)
        for node, values in self.extra.items():
            if node in params:  # extra for robot_node without a cell: no robot, nothing to set
                params[node].update(values)
        return params


def _ros_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_ros_value(v) for v in value) + "]"
    if isinstance(value, str):  # quoted: '1234' or 'true' stay text for rclpy's YAML
        return "'" + value.replace("'", "''") + "'"
    text = repr(value)
    if isinstance(value, float) and "e" in text and "." not in text:
        text = text.replace("e", ".0e")  # YAML 1.1 reads 1e-05 as text, 1.0e-05 as a float
    return text


def graph_environment(base: dict | None = None) -> dict:
    """Localhost discovery and the large-cloud Fast DDS profile unless the caller set them."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if FASTDDS_PROFILE.exists():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILE))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


class NodeGraph:
    """The nodes as child processes plus a small client node in its own context."""

    def __init__(self, config: GraphConfig, log_dir: str | Path | None = None,
                 env: dict | None = None) -> None:
        self.config = config
        self._own_log_dir = log_dir is None  # a temporary folder: removed after a clean stop
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="viewplan_graph_"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = graph_environment(env)
        self.keep_logs = False  # set on any failure: the logs say why
        self.removed_segments: list[str] = []  # shared memory of nodes that did not tear down
        self.processes: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, object] = {}
        self.ready_seconds: dict[str, float] = {}
        self._context: Context | None = None
        self._node = None
        self._executor = None
        self._spin_thread = None

    # -- processes ------------------------------------------------------------------------
    def command(self, name: str) -> list[str]:
        args = [sys.executable, "-m", f"viewplan_ros.nodes.{name}", "--ros-args"]
        for key, value in self.config.parameters().get(name, {}).items():
            args += ["-p", f"{key}:={_ros_value(value)}"]
        return args

    def start_node(self, name: str) -> None:
        log = open(self.log_dir / f"{name}.log", "ab")
        self._logs[name] = log
        self.processes[name] = subprocess.Popen(
            self.command(name), stdout=log, stderr=subprocess.STDOUT, env=self.env,
            start_new_session=True)

    def start(self, timeout: float = 30.0) -> dict[str, float]:
        """Start every node and wait until each one is ready.

        Two waves: the sensor side (scanner, tracker: geometry stack, mesh, ground truth)
        first, then planner and executive, which depend on it. On 2 cores four parallel
        imports slow every node down; waves give each node its own start-to-ready time.
        """
        self._open_client()
        deadline = time.monotonic() + timeout
        nodes = graph_nodes(self.config.parameters())
        for wave in START_WAVES:
            started = {}
            for name in (n for n in wave if n in nodes):
                started[name] = time.perf_counter()
                self.start_node(name)
            self.wait_ready(started, max(1.0, deadline - time.monotonic()))
        return dict(self.ready_seconds)

    def wait_ready(self, started: dict[str, float], timeout: float) -> None:
        """Ready = the node's main service is matched AND the node answers a parameter query.

        The second check matters after a restart: the graph still lists a killed node's
        services until its lease expires, so only an answer proves a live process.
        """
        deadline = time.monotonic() + timeout
        waiting = dict(started)
        clients = {name: self._node.create_client(*READY_SERVICE[name]) for name in waiting}
        probes = {name: self._node.create_client(GetParameters, f"/{name}/get_parameters")
                  for name in waiting}
        pending = {}
        try:
            while waiting:
                for name in list(waiting):
                    proc = self.processes[name]
                    if proc.poll() is not None:
                        self.keep_logs = True
                        raise RuntimeError(f"{name} exited with code {proc.returncode} before "
                                           f"it was ready:\n{self.log_tail(name)}")
                    if not clients[name].service_is_ready():
                        continue
                    future, sent = pending.get(name, (None, 0.0))
                    if future is not None and future.done() and future.result() is not None:
                        self.ready_seconds[name] = round(
                            time.perf_counter() - waiting.pop(name), 3)
                    elif future is None or time.monotonic() - sent > 0.5:  # (re-)probe
                        pending[name] = (probes[name].call_async(
                            GetParameters.Request(names=["use_sim_time"])), time.monotonic())
                if time.monotonic() > deadline:
                    self.keep_logs = True
                    raise TimeoutError(f"nodes not ready within {timeout} s: {sorted(waiting)}")
                time.sleep(0.01)
        finally:
            for client in (*clients.values(), *probes.values()):
                self._node.destroy_client(client)

    def log_tail(self, name: str, lines: int = 30) -> str:
        path = self.log_dir / f"{name}.log"
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def kill(self, name: str) -> None:
        """Hard-kill one node (fault-injection tests)."""
        proc = self.processes[name]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)

    def restart(self, name: str, timeout: float = 30.0) -> None:
        self.start_node(name)
        self.wait_ready({name: time.perf_counter()}, timeout)

    def stop(self, grace: float = 5.0) -> dict[str, int]:
        """SIGINT, then SIGTERM, then SIGKILL; returns each node's exit code."""
        codes = {}
        live = {n: p for n, p in self.processes.items() if p.poll() is None}
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, grace), (signal.SIGKILL, 5)):
            if sig == signal.SIGKILL:  # their stacks into their logs first (spin_node)
                self._dump_stacks(live)
            for proc in live.values():
                if proc.poll() is None:
                    proc.send_signal(sig)
            deadline = time.monotonic() + wait
            for name, proc in list(live.items()):
                try:
                    proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    continue
                live.pop(name)
            if not live:
                break
        for name, proc in self.processes.items():
            codes[name] = proc.poll()
        # a node killed or cut short left its shared-memory segment, RAM until a reboot
        self.removed_segments = remove_orphaned_segments()
        for log in self._logs.values():
            log.close()
        self._close_client()
        if self._own_log_dir and not self.keep_logs and all(c == 0 for c in codes.values()):
            shutil.rmtree(self.log_dir, ignore_errors=True)
        return codes

    def _dump_stacks(self, live: dict[str, subprocess.Popen], limit: float = STACK_DUMP_S,
                     poll: float = 0.05) -> None:
        """SIGUSR1 to each live node (faulthandler writes every thread's stack to its log),
        then wait until each log has grown and been quiet for one poll: a node about to be
        killed says what it was doing, and the kill waits no longer than the writing. At
        most ``limit`` seconds: a process without that handler writes nothing."""
        logs = {}  # name: (bytes at the last poll, grown since the request)
        for name, proc in live.items():
            if proc.poll() is None:
                logs[name] = (self._log_size(name), False)
                proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + limit
        while logs and time.monotonic() < deadline:
            time.sleep(poll)
            for name, (last, grown) in list(logs.items()):
                now = self._log_size(name)
                if live[name].poll() is not None or (grown and now == last):
                    logs.pop(name)
                else:
                    logs[name] = (now, grown or now > last)

    def _log_size(self, name: str) -> int:
        try:
            return (self.log_dir / f"{name}.log").stat().st_size
        except OSError:
            return 0

    def dead_nodes(self) -> dict[str, int]:
        """Nodes whose process has exited, with their exit codes."""
        return {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}

    # -- client ---------------------------------------------------------------------------
    def _open_client(self) -> None:
        if "FASTRTPS_DEFAULT_PROFILES_FILE" in self.env:  # same discovery/transport settings
            os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                                  self.env["FASTRTPS_DEFAULT_PROFILES_FILE"])
        self._context = Context()
        domain = self.env.get("ROS_DOMAIN_ID")  # the client must join the nodes' domain
        rclpy.init(context=self._context, domain_id=int(domain) if domain else None)
        self._node = rclpy.create_node("viewplan_graph_client", context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._spin_thread = threading.Thread(target=self._spin, daemon=True)
        self._spin_thread.start()

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except Exception:  # context shut down while spinning
            pass

    def _close_client(self) -> None:
        if self._context is None:
            return
        rclpy.try_shutdown(context=self._context)  # wakes the executor: spin() returns
        self._spin_thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        self._context = None

    @property
    def client_node(self):
        return self._node

    def call_trigger(self, service: str, timeout: float) -> Trigger.Response:
        client = self._node.create_client(Trigger, service)
        try:
            return call_service(client, Trigger.Request(), timeout, "launcher")
        finally:
            self._node.destroy_client(client)

    def follow_progress(self, callback) -> None:
        """Call ``callback(view_dict)`` for each view the executive reports."""
        from std_msgs.msg import String

        self._node.create_subscription(String, ifc.INSPECTOR_PROGRESS,
                                       lambda msg: callback(json.loads(msg.data)), ifc.PROGRESS)

    def inspect(self, timeout: float = 300.0) -> dict:
        """Run one inspection through ``inspector/inspect``; the summary as a dict.

        While waiting, the executive's process is watched: if inspector_node dies, the wait
        ends within a fraction of a second with an error naming it and its log, not after
        ``timeout``. Other nodes' failures the executive reports itself, naming the step.
        """
        client = self._node.create_client(Trigger, ifc.INSPECTOR_INSPECT)
        try:
            if not client.wait_for_service(timeout_sec=min(timeout, 10.0)):
                self.keep_logs = True
                return {"error": f"{ifc.INSPECTOR_INSPECT} not available (is inspector_node "
                                 f"running?)", "success": False}
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + timeout
            while not future.done():
                dead = self.dead_nodes()
                if "inspector_node" in dead:
                    self.keep_logs = True
                    name, code = "inspector_node", dead["inspector_node"]
                    return {"error": f"{name} exited with code {code} during the inspection "
                                     f"(log {self.log_dir / (name + '.log')}):\n"
                                     f"{self.log_tail(name, 10)}", "success": False}
                if time.monotonic() > deadline:
                    self.keep_logs = True
                    return {"error": f"inspection did not finish within {timeout} s",
                            "success": False}
                time.sleep(0.05)
            response = future.result()
        finally:
            self._node.destroy_client(client)
        summary = json.loads(response.message) if response.message.startswith("{") else {
            "error": response.message}
        summary["success"] = bool(response.success)
        if not summary["success"]:
            self.keep_logs = True
        return summary

    def __enter__(self) -> "NodeGraph":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
