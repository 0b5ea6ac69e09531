"""Shared fixtures: small known meshes and the real meshes in ../shared/meshes."""
from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest
import trimesh

REPO = Path(__file__).resolve().parent.parent
SHARED_MESHES = Path(os.environ.get("VIEWPLAN_SHARED_MESHES", REPO.parent / "shared" / "meshes"))

# A run started in the background by a non-interactive shell (`nohup ... &`) inherits SIGINT
# ignored, and so would every node and CLI process the tests start: the tests stop them with
# SIGINT as a terminal's Ctrl-C does. Handled again here, exec'd children get it back.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def quad(z: float, half: float = 1.0) -> trimesh.Trimesh:
    """Square facing -z at height z (a wall in front of a camera looking along +z)."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return trimesh.Trimesh(v, [[0, 2, 1], [0, 3, 2]], process=False)


@pytest.fixture(scope="session")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=5, radius=0.08)


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"shared meshes not found at {SHARED_MESHES}")
    return SHARED_MESHES


# -- ROS isolation -------------------------------------------------------------------------
# Every test that talks ROS gets its own domain on localhost only. CI picks a random base
# ROS_DOMAIN_ID; each test takes the next id after it, so parallel CI runs and tests in one
# run never see each other's nodes.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
_DOMAIN_BASE = int(os.environ.get("ROS_DOMAIN_ID", str(os.getpid() % 100)))
_domain_counter = [0]


def next_domain_id() -> int:
    _domain_counter[0] += 1
    return (_DOMAIN_BASE + _domain_counter[0]) % 100 + 1


@pytest.fixture
def ros_domain() -> int:
    """A fresh ROS_DOMAIN_ID for this test."""
    return next_domain_id()


# -- in-process node graphs (harness in test_nodes_inprocess.py) -----------------------------
@pytest.fixture
def sphere_path(tmp_path: Path) -> Path:
    """An icosphere of radius 0.08 m as an STL file (the in-process node tests' object)."""
    path = tmp_path / "sphere.stl"
    trimesh.creation.icosphere(subdivisions=4, radius=0.08).export(path)
    return path


@pytest.fixture
def make_graph(ros_domain: int):
    """``make_graph(params, NodeClass, ...)``: a started in-process graph (one rclpy context
    on this test's domain), shut down after the test."""
    from test_nodes_inprocess import Graph

    graphs: list = []

    def make(params: dict, *node_classes):
        assert not graphs, "one graph per test (one domain)"
        graph = Graph(ros_domain, params)
        graphs.append(graph)
        for node_class in node_classes:
            graph.add(node_class)
        graph.start()
        return graph

    yield make
    for graph in graphs:
        graph.close()
