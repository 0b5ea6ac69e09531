"""Multi-process tests: the four nodes as separate processes, driven as a user would."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from nav_msgs.srv import GetPlan
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from conftest import next_domain_id
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.graph import GraphConfig, NodeGraph

REPO = Path(__file__).resolve().parent.parent


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return env


def _next_view(graph: NodeGraph, timeout: float = 10.0):
    client = graph.client_node.create_client(GetPlan, ifc.PLANNER_NEXT_VIEW)
    assert client.wait_for_service(timeout_sec=timeout)
    done = threading.Event()
    future = client.call_async(GetPlan.Request())
    future.add_done_callback(lambda _: done.set())
    assert done.wait(timeout), "next_view did not answer"
    graph.client_node.destroy_client(client)
    return future.result().plan


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def kill_after_first_view(graph: NodeGraph, node: str, inspect_timeout: float
                          ) -> tuple[threading.Thread, dict]:
    """Start an inspection in a thread, SIGKILL ``node`` once the first view is reported;
    returns the thread and the dict it fills with the summary."""
    progress: list[dict] = []
    graph.client_node.create_subscription(
        String, ifc.INSPECTOR_PROGRESS, lambda m: progress.append(json.loads(m.data)),
        ifc.PROGRESS)
    result: dict = {}
    worker = threading.Thread(target=lambda: result.update(graph.inspect(inspect_timeout)))
    worker.start()
    _wait(lambda: len(progress) >= 1, 30, "the first view")
    graph.kill(node)  # mid-inspection
    return worker, result


def test_greedy_graph_reaches_target_on_generated_motor(tmp_path) -> None:
    config = GraphConfig(motor_seed=5, policy="greedy", object_name="motor_5")
    graph = NodeGraph(config, log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        ready = graph.start(timeout=60)
        assert set(ready) == {"scanner_node", "tracker_node", "planner_node", "inspector_node"}
        before = _next_view(graph)
        assert before.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
        assert "initial acquisition" in before.header.frame_id and not before.poses
        clouds: list[PointCloud2] = []
        progress: list[dict] = []
        graph.client_node.create_subscription(PointCloud2, ifc.SCANNER_POINTS, clouds.append,
                                              ifc.SENSOR_DATA)
        graph.client_node.create_subscription(
            String, ifc.INSPECTOR_PROGRESS, lambda m: progress.append(json.loads(m.data)),
            ifc.PROGRESS)
        summary = graph.inspect(timeout=120)
        assert summary["success"], summary
        assert summary["error"] is None
        assert summary["final_coverage"] >= 90.0
        assert 2 <= summary["num_views"] <= 10
        assert summary["coverage_per_view"] == sorted(summary["coverage_per_view"])
        _wait(lambda: len(clouds) >= summary["num_views"], 5, "scanner clouds")
        assert clouds[0].header.frame_id == ifc.WORLD_FRAME and clouds[0].width > 1000
        _wait(lambda: len(progress) == summary["num_views"], 5, "progress messages")
        after = _next_view(graph)  # target reached: an empty path in the world frame
        assert after.header.frame_id == ifc.WORLD_FRAME and not after.poses
    finally:
        codes = graph.stop()
    assert codes == {name: 0 for name in codes}, {n: graph.log_tail(n) for n in codes}
    assert all(p.poll() is not None for p in graph.processes.values())


def test_killed_node_fails_clearly_and_restart_recovers(tmp_path) -> None:
    # greedy plans take ~0.4 s a view: slow enough to kill the scanner between two views
    config = GraphConfig(policy="greedy", extra={"inspector_node": {"step_timeout": 5.0}})
    graph = NodeGraph(config, log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        graph.start(timeout=60)
        worker, result = kill_after_first_view(graph, "scanner_node", inspect_timeout=60)
        start = time.monotonic()
        worker.join(timeout=30)
        assert not worker.is_alive(), "inspect hung after the scanner died"
        assert time.monotonic() - start < 25
        assert result["success"] is False, result
        assert 1 <= result["num_views"] < 10
        assert "no tracker state" in result["error"] and "scanner_node" in result["error"]
        graph.restart("scanner_node", timeout=60)
        again = graph.inspect(timeout=60)
        assert again["success"] and again["final_coverage"] >= 90.0, again
    finally:
        codes = graph.stop()
    assert codes["scanner_node"] == 0 and codes["tracker_node"] == 0


def test_launch_script_runs_an_inspection_and_stops_cleanly(tmp_path) -> None:
    """The README's main job: the shipped RL policy inspects the default motor."""
    env = _env(next_domain_id())
    out = subprocess.run(
        [sys.executable, str(REPO / "launch_scripts" / "inspection_graph.py"), "--policy",
         "rl", "--json", "--log-dir", str(tmp_path / "logs"), "--report-dir",
         str(tmp_path / "report")],
        capture_output=True, text=True, timeout=180, env=env, cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["success"] and summary["target_reached"]
    assert summary["node_exit_codes"] == {n: 0 for n in summary["node_exit_codes"]}
    assert (tmp_path / "report" / "inspection.png").exists()
    assert all(summary["ready_seconds"][n] > 0 for n in summary["ready_seconds"])
    for backend in (["--backend", "core"], ["--backend=core"], ["--back", "core"]):  # it won
        out = subprocess.run([sys.executable, str(REPO / "launch_scripts" /
                                                  "inspection_graph.py"), *backend],
                             capture_output=True, text=True, timeout=60, env=env, cwd=REPO)
        assert out.returncode == 2 and "this script runs the node graph" in out.stderr, out


@pytest.mark.parametrize("policy", ["nbv", "sl"])
def test_learned_roi_policies_plan_two_rois_through_the_graph(policy: str, tmp_path) -> None:
    """The planner node serves the view-gain policy (its visibility model on the tracker's
    RoI state, the best slot refined) and the SL policy as shipped (regression, then the
    search around it on the state cloud) for two RoIs in the four-process graph."""
    config = GraphConfig(task="roi", policy=policy, n_rois=2, motor_seed=5,
                         object_name="motor_5")
    graph = NodeGraph(config, log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        graph.start(timeout=60)
        summary = graph.inspect(timeout=120)
        assert summary["error"] is None, summary
        assert summary["success"] and summary["final_coverage"] >= 90.0, summary
        assert 1 <= summary["num_views"] <= 6
    finally:
        codes = graph.stop()
    assert codes == {name: 0 for name in codes}, {n: graph.log_tail(n) for n in codes}
