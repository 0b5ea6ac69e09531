"""Multi-process: input that used to kill a node or corrupt an inspection, sent as a user would.

Every test runs the nodes as separate processes (NodeGraph) on its own ROS domain and
checks, afterwards, that every process is still alive and the graph still inspects.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from conftest import next_domain_id
from test_graph import _env, _wait, kill_after_first_view
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.poses import INITIAL_VIEW, spherical_pose
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import cloud_to_msg
from viewplan_ros.nodes.graph import GraphConfig, NodeGraph
from viewplan_ros.nodes.shm import SHM_DIR, held_segments, remove_orphaned_segments

REPO = Path(__file__).resolve().parent.parent
#: Small tracker: fast ground truth and state.
FAST = {"tracker_node": {"gt_points": 2000, "state_points": 256}}


def _publisher(graph: NodeGraph, msg_type, topic: str, qos):
    pub = graph.client_node.create_publisher(msg_type, topic, qos)
    _wait(lambda: pub.get_subscription_count() > 0, 10, f"a subscriber of {topic}")
    return pub


def _log_has(graph: NodeGraph, node: str, text: str) -> bool:
    return text in (graph.log_dir / f"{node}.log").read_text(errors="replace")


def _huge_step_cloud(stamp: Time) -> PointCloud2:
    """An empty cloud whose point_step (2^31) does not fit a C int."""
    msg = PointCloud2(header=Header(stamp=stamp, frame_id=ifc.WORLD_FRAME), height=1, width=0,
                      point_step=2**31, row_step=0, is_dense=True)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate("xyz")]
    return msg


def _report(graph: NodeGraph) -> dict:
    return json.loads(graph.call_trigger(ifc.TRACKER_REPORT, 10).message)


def test_malformed_clouds_and_oversized_rois_never_kill_a_node(tmp_path) -> None:
    extra = {"tracker_node": {**FAST["tracker_node"], "max_roi_points": 500}}
    graph = NodeGraph(GraphConfig(policy="heuristic", extra=extra), log_dir=tmp_path,
                      env=_env(next_domain_id()))
    try:
        graph.start(timeout=60)
        now = graph.client_node.get_clock().now().to_msg()
        for topic, qos, node in ((ifc.TRACKER_ROI_INPUT, ifc.COMMANDS, "tracker_node"),
                                 (ifc.SCANNER_POINTS, ifc.SENSOR_DATA, "tracker_node"),
                                 (ifc.TRACKER_STATE, ifc.LATCHED, "planner_node")):
            _publisher(graph, PointCloud2, topic, qos).publish(_huge_step_cloud(now))
            _wait(lambda: _log_has(graph, node, "point_step is 2147483648"), 10,
                  f"{node} to refuse the cloud on {topic}")
        big = cloud_to_msg(np.full((5000, 3), 0.01),
                           Header(stamp=now, frame_id=ifc.WORLD_FRAME))
        _publisher(graph, PointCloud2, ifc.TRACKER_ROI_INPUT, ifc.COMMANDS).publish(big)
        _wait(lambda: _log_has(graph, "tracker_node", "more than the 500"), 10,
              "the tracker to refuse an oversized RoI cloud")
        no_return = cloud_to_msg(np.array([[0.01, 0.0, 0.0], [3.4e38, 0.0, 0.0]]),
                                 Header(stamp=now, frame_id=ifc.WORLD_FRAME))
        _publisher(graph, PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA).publish(no_return)
        _wait(lambda: _log_has(graph, "tracker_node", "1 of 2 points lie farther than"), 10,
              "the tracker to drop a driver's no-return point")
        assert graph.dead_nodes() == {}, {n: graph.log_tail(n) for n in graph.dead_nodes()}
        summary = graph.inspect(timeout=120)  # the graph still inspects
        assert summary["success"] and summary["final_coverage"] >= 90.0, summary
    finally:
        codes = graph.stop()
    assert codes == {name: 0 for name in codes}, codes


def test_a_capture_stamped_before_a_reset_never_counts(tmp_path) -> None:
    graph = NodeGraph(GraphConfig(policy="heuristic", extra=FAST), log_dir=tmp_path,
                      env=_env(next_domain_id()))
    try:
        graph.start(timeout=60)
        late = graph.client_node.get_clock().now().to_msg()  # a capture of "inspection 1"
        assert graph.call_trigger(ifc.TRACKER_RESET, 10).success  # inspection 2 starts
        mesh, _ = load_object()
        points = Scanner(mesh).scan(spherical_pose(*INITIAL_VIEW), images=False).points
        pub = _publisher(graph, PointCloud2, ifc.SCANNER_POINTS, ifc.SENSOR_DATA)
        pub.publish(cloud_to_msg(points, Header(stamp=late, frame_id=ifc.WORLD_FRAME)))
        _wait(lambda: _log_has(graph, "tracker_node", "before the last reset"), 10,
              "the tracker to refuse the late capture")
        report = _report(graph)
        assert report["views"] == 0 and report["coverage"] == 0.0, report
        fresh = graph.client_node.get_clock().now().to_msg()  # a capture after the reset counts
        pub.publish(cloud_to_msg(points, Header(stamp=fresh, frame_id=ifc.WORLD_FRAME)))
        _wait(lambda: _report(graph)["views"] == 1, 10, "the fresh capture to be booked")
    finally:
        graph.stop()


def test_inspect_notices_a_dead_inspector_within_seconds(tmp_path) -> None:
    config = GraphConfig(policy="greedy", extra=FAST)  # ~0.4 s a view: time to kill
    graph = NodeGraph(config, log_dir=tmp_path, env=_env(next_domain_id()))
    try:
        graph.start(timeout=60)
        worker, result = kill_after_first_view(graph, "inspector_node", inspect_timeout=600)
        start = time.monotonic()
        worker.join(timeout=30)
        assert not worker.is_alive(), "inspect hung after the inspector died"
        assert time.monotonic() - start < 5.0
        assert result["success"] is False and "inspector_node exited" in result["error"]
    finally:
        graph.stop()


def test_tracker_restart_then_inspections_succeed(tmp_path) -> None:
    """...and the shared memory of the killed trackers is given back when the graph stops
    (each left about 10 MB of RAM in /dev/shm until a reboot)."""
    graph = NodeGraph(GraphConfig(policy="heuristic", extra=FAST), log_dir=tmp_path,
                      env=_env(next_domain_id()))
    killed: set[str] = set()
    try:
        graph.start(timeout=60)
        for _ in range(2):
            killed |= set(held_segments(graph.processes["tracker_node"].pid))
            graph.kill("tracker_node")
            graph.restart("tracker_node", timeout=60)
            summary = graph.inspect(timeout=120)
            assert summary["success"], summary
        assert killed
    finally:
        graph.stop()
    assert not [name for name in killed if (SHM_DIR / name).exists()]  # Fast DDS frees some


def test_only_segments_whose_lock_nobody_holds_are_removed(tmp_path) -> None:
    """A live participant holds an flock on its segment's _el file; port segments are
    shared and a lock file younger than MIN_AGE_S may be one being made: all are kept."""
    names = {"dead": "fastrtps_00000000000000aa", "live": "fastrtps_00000000000000bb",
             "young": "fastrtps_00000000000000cc", "port": "fastrtps_port7411"}
    for name in names.values():
        (tmp_path / name).write_bytes(b"segment")
        (tmp_path / f"{name}_el").write_bytes(b"")
    old = time.time() - 60
    for key in ("dead", "live", "port"):
        os.utime(tmp_path / f"{names[key]}_el", (old, old))
    holder = subprocess.Popen(  # also opens the dead one's lock, as Fast DDS tests a peer's
        [sys.executable, "-c", "import fcntl, sys; f = open(sys.argv[1]); g = open(sys.argv[2]);"
         " fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); input()",
         str(tmp_path / f"{names['live']}_el"), str(tmp_path / f"{names['dead']}_el")],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        assert held_segments(holder.pid, tmp_path) == [names["live"]]  # open is not held
        assert remove_orphaned_segments(tmp_path) == [names["dead"]]
    finally:
        holder.communicate("\n", timeout=10)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(n + e for k, n in names.items() if k != "dead" for e in ("", "_el"))
    assert remove_orphaned_segments(tmp_path) == [names["live"]]  # its holder is gone


def test_viewplan_inspect_leaves_no_temporary_folder(tmp_path) -> None:
    env = dict(_env(next_domain_id()), TMPDIR=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "-m", "viewplan_ros.cli", "inspect", "--policy", "heuristic", "--json"],
        capture_output=True, text=True, timeout=180, env=env, cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["target_reached"]
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith("viewplan_graph_")]
    assert left == [], left


def test_a_bad_start_up_parameter_stops_that_node_with_the_reason(tmp_path) -> None:
    """initial_view of the wrong length used to be accepted, and the next inspect killed the
    executive; now the node refuses to start with the reason, which the launcher shows."""
    extra = {**FAST, "inspector_node": {"initial_view": [1.0, 2.0]}}
    graph = NodeGraph(GraphConfig(policy="heuristic", extra=extra), log_dir=tmp_path,
                      env=_env(next_domain_id()))
    try:
        with pytest.raises(RuntimeError, match="inspector_node exited") as failure:
            graph.start(timeout=60)
        assert "initial_view" in str(failure.value) and "needs 3 numbers" in str(failure.value)
        assert "tracker_node" not in graph.dead_nodes()  # the others are still up
    finally:
        graph.stop()
