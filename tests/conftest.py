"""Shared fixtures: small known meshes and the real meshes in ../shared/meshes."""
from __future__ import annotations

import collections
import fcntl
import os
import signal
import time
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
# Every test that talks ROS gets its own domain on localhost only, and so does the session
# (ROS_DOMAIN_ID, inherited by every process a test starts without naming one). A domain is
# claimed with a lock file shared by every run on this host: two test runs at once (two CI
# checks, a developer's run beside CI) never share a domain, where ids counted from a random
# base met sooner or later, and a run's own processes then saw the other's nodes. The locks go
# with the process, however it ends; ids are reused once this run has had them all.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
#: ROS 2's domain ids whose ports stay below Linux's ephemeral range (0 left to the default).
DOMAIN_IDS = range(1, 102)
#: Test domains a run holds at once besides its session's: the oldest is let go for a new
#: one (its test is over), so runs started later find free ids (all 101 held: they waited).
MAX_HELD = 6
DOMAIN_LOCKS = Path("/tmp/viewplan_ros_domains")
_claimed: "collections.OrderedDict[int, object]" = collections.OrderedDict()


def _try_claim(domain: int) -> bool:
    try:
        DOMAIN_LOCKS.mkdir(exist_ok=True)
        if DOMAIN_LOCKS.stat().st_uid == os.getuid():  # shared by every user's runs, as /tmp
            DOMAIN_LOCKS.chmod(0o1777)
    except OSError:  # no shared folder: unlocked, as before
        _claimed[domain] = None
        return True
    try:
        fd = os.open(DOMAIN_LOCKS / f"{domain}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
        if os.fstat(fd).st_uid == os.getuid():
            os.fchmod(fd, 0o666)  # past the umask: another user's run locks it too
        handle = os.fdopen(fd, "r")  # not inherited by children
    except OSError:  # another user's file we cannot open: theirs, so taken
        return False
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return False
    _claimed[domain] = handle
    return True


def _release(domain: int) -> None:
    handle = _claimed.pop(domain)
    if handle is not None:
        handle.close()


def claim_domain(first: int, keep: set[int] = frozenset()) -> int:
    """The first id from ``first`` on that no run holds; when this run holds them all but
    ``keep``, its oldest is let go and taken again (its test is over). Waits while other
    runs hold every free id."""
    deadline = time.monotonic() + 120.0
    while True:
        ids = sorted(DOMAIN_IDS)
        for domain in [d for d in ids if d >= first] + [d for d in ids if d < first]:
            if domain not in _claimed and _try_claim(domain):
                return domain
        reusable = [d for d in _claimed if d not in keep]
        if reusable:
            _release(reusable[0])
            continue
        if time.monotonic() > deadline:
            raise RuntimeError(f"every ROS domain in {DOMAIN_IDS} is held by other runs "
                               f"({DOMAIN_LOCKS})")
        time.sleep(0.5)


try:  # .ci/run's random pick, else one from the process id: where the search starts
    _wanted = int(os.environ["ROS_DOMAIN_ID"])
except (KeyError, ValueError):
    _wanted = os.getpid() % len(DOMAIN_IDS) + 1
SESSION_DOMAIN = claim_domain(_wanted)
os.environ["ROS_DOMAIN_ID"] = str(SESSION_DOMAIN)
_cursor = [SESSION_DOMAIN]


def pytest_sessionfinish(session, exitstatus) -> None:
    """Nodes the tests kill leave their shared memory (RAM) behind: given back here."""
    from viewplan_ros.nodes.shm import remove_orphaned_segments

    remove_orphaned_segments()


def pytest_report_header() -> str:
    return f"ROS_DOMAIN_ID={SESSION_DOMAIN} (this session's; each ROS test claims its own)"


def next_domain_id() -> int:
    """A ROS domain no other test, and no other run on this host, is using."""
    _cursor[0] = claim_domain(_cursor[0] + 1, keep={SESSION_DOMAIN})
    for old in [d for d in _claimed if d not in (SESSION_DOMAIN, _cursor[0])][:-MAX_HELD]:
        _release(old)
    return _cursor[0]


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
