"""The package's shape: ROS-free core, CLI with --help everywhere, install layout."""
from __future__ import annotations

import ast
import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import conftest
import pytest

REPO = Path(__file__).resolve().parent.parent
CORE = REPO / "viewplan_ros" / "core"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


ROS_MODULES = {"rclpy", "sensor_msgs", "geometry_msgs", "std_msgs", "std_srvs", "nav_msgs",
               "visualization_msgs", "builtin_interfaces"}


def test_core_never_imports_ros() -> None:
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 5
    for path in files:
        assert not (_imports(path) & ROS_MODULES), f"{path} imports ROS"
    code = ("import sys, pkgutil, importlib, viewplan_ros.core as c\n"
            "[importlib.import_module(m.name)\n"
            " for m in pkgutil.walk_packages(c.__path__, 'viewplan_ros.core.')]\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] in %r))" % sorted(ROS_MODULES))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _viewplan(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "viewplan_ros.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


@pytest.mark.parametrize("sub", [[], ["inspect"], ["generate-motors"], ["bench"]])
def test_every_subcommand_has_help(sub) -> None:
    out = _viewplan(*sub, "--help")
    assert out.returncode == 0, out.stderr
    assert "usage: viewplan" in out.stdout


def test_cli_errors_are_clear() -> None:
    out = _viewplan("inspect", "--mesh", "/nonexistent/part.stl")
    assert out.returncode == 2
    assert "/nonexistent/part.stl" in out.stderr and "Traceback" not in out.stderr
    out = _viewplan("inspect", "--policy", "telepathy", "--budget", "2")
    assert out.returncode == 2 and "telepathy" in out.stderr


def test_inspect_json_summary_and_report(tmp_path) -> None:
    out = _viewplan("inspect", "--policy", "heuristic", "--json", "--report-dir", str(tmp_path))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr  # a failed one's summary
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["num_views"] == len(summary["coverage_per_view"]) >= 2
    assert summary["coverage_per_view"] == sorted(summary["coverage_per_view"])
    assert (tmp_path / "inspection.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "inspection.json").read_text())["policy"] == "heuristic"


_OTHER_RUN = """
import sys
sys.path.insert(0, "tests")
import conftest
print(conftest.SESSION_DOMAIN, conftest.next_domain_id(), conftest.next_domain_id(), flush=True)
if sys.argv[1] == "exhaust":  # this run has had every id but its own: the oldest comes back
    first = conftest.next_domain_id()
    conftest.DOMAIN_IDS = [conftest.SESSION_DOMAIN, first]
    print(first, conftest.next_domain_id(), conftest.next_domain_id(), flush=True)
else:
    input()  # holds its domains until told
"""


def test_test_runs_at_once_never_share_a_ros_domain() -> None:
    """Two CI runs on one machine counted ids from random bases and met sooner or later (an
    inspection then saw the other run's nodes): each domain is held by a lock file."""
    mine = set(conftest._claimed)
    env = dict(os.environ, ROS_DOMAIN_ID=str(conftest.SESSION_DOMAIN))  # the same wish
    holder = subprocess.Popen([sys.executable, "-c", _OTHER_RUN, "hold"], cwd=REPO, env=env,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        held = {int(d) for d in holder.stdout.readline().split()}
        assert len(held) == 3 and not held & mine, (held, mine)
        other = subprocess.run([sys.executable, "-c", _OTHER_RUN, "exhaust"], cwd=REPO,
                               env=env, capture_output=True, text=True, timeout=60)
        assert other.returncode == 0, other.stderr
        lines = [[int(d) for d in line.split()] for line in other.stdout.splitlines()]
        assert len(set(lines[0])) == 3 and not set(lines[0]) & (held | mine), (lines, held)
        first = lines[1][0]
        assert lines[1] == [first, first, first], lines  # reused, never its session's
    finally:
        holder.communicate("\n", timeout=30)
    freed = []  # let go when the holder ended (another run may take some meanwhile)
    for domain in held:
        with open(conftest.DOMAIN_LOCKS / f"{domain}.lock") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue
            freed.append(domain)
    assert freed, held
    # a run holds its session's domain and at most MAX_HELD of its tests' at once
    assert len(conftest._claimed) <= conftest.MAX_HELD + 2, list(conftest._claimed)


def test_bench_scan_prints_figures() -> None:
    out = _viewplan("bench", "scan", "--repeats", "3", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("scan_open3d_ms", "scan_trimesh_embree_ms", "update_coverage_and_state_ms"):
        assert result[key] > 0
    # another benchmark's option: refused, not run with the figures said for it
    out = _viewplan("bench", "scan", "--inspections", "3", "--policy", "rl")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert ("bench scan does not read it: --inspections is read by graph; --policy is read "
            "by graph") in out.stderr, out.stderr


def test_console_scripts_are_declared_for_ros2_run() -> None:
    setup = (REPO / "setup.py").read_text()
    cfg = (REPO / "setup.cfg").read_text()
    assert "install_scripts=$base/lib/viewplan_ros" in cfg
    for node in ("scanner_node", "tracker_node", "planner_node", "inspector_node", "robot_node"):
        assert node in setup
    assert (REPO / "resource" / "viewplan_ros").exists()
    xml = (REPO / "package.xml").read_text()
    assert 'format="3"' in xml and "<build_type>ament_python</build_type>" in xml
