"""The package's shape: ROS-free core, CLI with --help everywhere, install layout."""
from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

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
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["num_views"] == len(summary["coverage_per_view"]) >= 2
    assert summary["coverage_per_view"] == sorted(summary["coverage_per_view"])
    assert (tmp_path / "inspection.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "inspection.json").read_text())["policy"] == "heuristic"


def test_bench_scan_prints_figures() -> None:
    out = _viewplan("bench", "scan", "--repeats", "3", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("scan_open3d_ms", "scan_trimesh_embree_ms", "update_coverage_and_state_ms"):
        assert result[key] > 0


def test_console_scripts_are_declared_for_ros2_run() -> None:
    setup = (REPO / "setup.py").read_text()
    cfg = (REPO / "setup.cfg").read_text()
    assert "install_scripts=$base/lib/viewplan_ros" in cfg
    for node in ("scanner_node", "tracker_node", "planner_node", "inspector_node", "robot_node"):
        assert node in setup
    assert (REPO / "resource" / "viewplan_ros").exists()
    xml = (REPO / "package.xml").read_text()
    assert 'format="3"' in xml and "<build_type>ament_python</build_type>" in xml
