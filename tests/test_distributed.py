"""Cache and SL-dataset builds on Ray give what local processes give (a local Ray instance
started by the test); without Ray the same calls run on local processes."""
from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from viewplan_ros.core.distributed import ray_available
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.visibility import CHUNK, CandidateSpec, build_cache
from viewplan_ros.learning.sl_dataset import DatasetConfig, generate_dataset, load_dataset
from test_visibility import COVERAGE, SENSOR

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(not ray_available(), reason="ray is not installed")


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_cache_on_ray_equals_the_local_build(ray_cluster, tmp_path) -> None:
    mesh, _ = load_object(motor_seed=3)
    spec = CandidateSpec(2 * CHUNK, (0.5,))
    local = build_cache(mesh, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "local", workers=1)
    on_ray = build_cache(mesh, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "ray",
                         ray_address="auto")
    assert on_ray.key == local.key
    np.testing.assert_array_equal(on_ray.bits, local.bits)


def test_dataset_on_ray_equals_the_local_build(ray_cluster, tmp_path) -> None:
    cfg = DatasetConfig(motors=2, samples=12, state_points=64, shard_size=4)
    generate_dataset(tmp_path / "local", cfg, workers=1, progress=False)
    generate_dataset(tmp_path / "ray", cfg, progress=False, ray_address="auto")
    a, b = load_dataset(tmp_path / "local"), load_dataset(tmp_path / "ray")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def _viewplan(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "viewplan_ros.cli", *argv], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


def test_a_ray_address_nobody_answers_is_refused_in_seconds(tmp_path) -> None:
    """ray.init retried such an address for minutes without a word of ours."""
    with socket.socket() as probe:  # a port that was free a moment ago: nobody listens
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = time.monotonic()
    out = _viewplan("cache", "build", "--motors", "1", "--ray", f"127.0.0.1:{port}",
                    "--cache-dir", str(tmp_path / "cache"))
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"--ray 127.0.0.1:{port}: nothing answers there" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and time.monotonic() - start < 60
    assert not any((tmp_path / "cache").rglob("*.npz"))
    for bad in ("localhost", "10.0.0.5:port", "host:70000"):
        out = _viewplan("dataset", "--ray", bad, "--out", str(tmp_path / "data"))
        assert out.returncode == 2 and "expected 'auto' or HOST:PORT" in out.stderr, out.stderr
        assert not (tmp_path / "data").exists()
