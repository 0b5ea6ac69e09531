"""``colcon build`` installs the package where ``ros2 run`` and the ament index look for it.

The build runs on a copy of the package in a fresh workspace, so a stale build/ or install/
in the repository can neither hide a broken setup.py nor be overwritten by the test.
"""
from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = "viewplan_ros"
#: What the package is built from (the tracked files setup.py reads).
SOURCES = ("package.xml", "setup.py", "setup.cfg", "resource", PACKAGE, "launch_scripts",
           "msg_examples")
NODES = ("scanner_node", "tracker_node", "planner_node", "inspector_node", "robot_node")
EXECUTABLES = NODES + ("viewplan",)
COLCON = Path(sys.executable).parent / "colcon"
BUILD_TIMEOUT_S = 300


def _logs(workspace: Path) -> str:
    """colcon's per-package logs: the real error of a failed setup.py is only in there."""
    log_dir = workspace / "log" / "latest_build" / PACKAGE
    parts = []
    for name in ("stderr.log", "stdout_stderr.log"):
        path = log_dir / name
        if path.is_file():
            parts.append(f"--- {path} ---\n{path.read_text(errors='replace')[-8000:]}")
    return "\n".join(parts) or f"(no logs under {log_dir})"


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Build a copy of the package with the venv's colcon; return install/viewplan_ros."""
    if not COLCON.is_file():
        pytest.skip(f"colcon not found at {COLCON}: install it into this venv with "
                    f"`{Path(sys.executable).parent / 'pip'} install colcon-common-extensions`")
    workspace = tmp_path_factory.mktemp("colcon_ws")
    src = workspace / "src" / PACKAGE
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        path = REPO / name
        assert path.exists(), f"{path} is missing; setup.py needs it"
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    env = dict(os.environ, COLCON_HOME=str(workspace / "colcon_home"),
               PATH=f"{COLCON.parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("COLCON_DEFAULTS_FILE", None)  # a user's defaults must not change this build
    try:
        out = subprocess.run([str(COLCON), "build", "--base-paths", "src"], cwd=workspace,
                             env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"colcon build took over {BUILD_TIMEOUT_S} s\nstdout:\n{exc.stdout}\n"
                    f"stderr:\n{exc.stderr}\n{_logs(workspace)}")
    if out.returncode != 0:
        pytest.fail(f"colcon build failed with exit code {out.returncode}\nstdout:\n"
                    f"{out.stdout}\nstderr:\n{out.stderr}\n{_logs(workspace)}")
    return workspace / "install" / PACKAGE


def _site_packages(install: Path) -> Path:
    found = sorted(install.glob("lib/python3*/site-packages"))
    assert found, f"no lib/python3*/site-packages under {install}"
    return found[0]


@pytest.mark.parametrize("name", EXECUTABLES)
def test_executables_where_ros2_run_looks(install: Path, name: str) -> None:
    """``ros2 run viewplan_ros NAME`` runs lib/viewplan_ros/NAME of the package's prefix."""
    path = install / "lib" / PACKAGE / name
    assert path.is_file(), f"{path} missing; lib/{PACKAGE} has " \
        f"{sorted(p.name for p in (install / 'lib' / PACKAGE).glob('*'))}"
    assert os.access(path, os.X_OK), f"{path} is not executable"
    shebang = path.read_text().splitlines()[0]
    assert shebang.startswith("#!"), f"{path} has no shebang"
    interpreter = shebang[2:].strip().split()[0]
    assert Path(interpreter).exists(), f"{path} runs {interpreter}, which does not exist"


def test_ament_index_and_package_xml(install: Path) -> None:
    """The ament index marker is how ``ros2 run``/``ros2 pkg`` find the package at all."""
    marker = install / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file(), f"{marker} missing"
    assert (install / "share" / PACKAGE / "package.xml").is_file()
    examples = sorted(p.name for p in (install / "share" / PACKAGE / "msg_examples").glob("*"))
    assert examples == sorted(p.name for p in (REPO / "msg_examples").glob("*.yaml"))


def test_node_scripts_import_the_node_modules(install: Path) -> None:
    """Each installed node script loads viewplan_ros.nodes.<node>:main of the installed copy."""
    dists = [d for d in importlib.metadata.distributions(path=[str(_site_packages(install))])
             if d.metadata["Name"].replace("-", "_") == PACKAGE]
    assert len(dists) == 1, f"expected one installed {PACKAGE} distribution, found {dists}"
    scripts = {ep.name: ep.value for ep in dists[0].entry_points
               if ep.group == "console_scripts"}
    for node in NODES:
        assert scripts.get(node) == f"{PACKAGE}.nodes.{node}:main", scripts
        text = (install / "lib" / PACKAGE / node).read_text()
        # setuptools writes either a direct import or an entry-point lookup by name
        assert (f"from {PACKAGE}.nodes.{node} import" in text
                or f"'console_scripts', '{node}'" in text), text
    assert scripts["scanner_node"].split(":")[0] == "viewplan_ros.nodes.scanner_node"


def test_installed_cli_runs(install: Path) -> None:
    """The installed ``viewplan`` script starts from the install space (as after sourcing)."""
    env = dict(os.environ, PYTHONPATH=str(_site_packages(install)))
    out = subprocess.run([str(install / "lib" / PACKAGE / "viewplan"), "--help"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "usage: viewplan" in out.stdout


def test_install_carries_the_bundled_object_configs_and_checkpoints(install: Path) -> None:
    """``ros2 run viewplan_ros planner_node --ros-args -p policy:=rl`` needs the shipped
    checkpoints (two folders down) in the installed package, not only in the source tree."""
    package = _site_packages(install) / PACKAGE
    source = REPO / PACKAGE
    for pattern in ("data/*", "config/*.yaml", "config/*.xml", "config/graph/*.yaml",
                    "checkpoints/*/*"):
        wanted = sorted(p.relative_to(source) for p in source.glob(pattern) if p.is_file())
        assert wanted, pattern
        missing = [str(p) for p in wanted if not (package / p).is_file()]
        assert not missing, f"not installed: {missing}"


def test_installed_graph_finds_its_parameter_files_and_fastdds_profile(install: Path) -> None:
    """A colcon install (no clone beside it) still gives the launcher, the launch file and
    ``viewplan inspect`` the task parameter files and the large-cloud Fast DDS profile."""
    code = ("from viewplan_ros.nodes.graph_params import FASTDDS_PROFILE, params_file, "
            "graph_parameters; import viewplan_ros; "
            "print(viewplan_ros.__file__); print(FASTDDS_PROFILE.is_file()); "
            "print(graph_parameters('roi')['scanner_node']['near'])")
    env = dict(os.environ, PYTHONPATH=str(_site_packages(install)))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120, cwd=install)
    assert out.returncode == 0, out.stderr
    where, found, near = out.stdout.split()
    assert where.startswith(str(install)), where  # the installed copy, not the source tree
    assert found == "True" and float(near) == 0.15
