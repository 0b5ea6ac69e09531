"""Visibility cache, greedy from it, and the set-cover optimum (known answers + reference)."""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

from viewplan_ros.core import optimum as opt
from viewplan_ros.core import visibility
from viewplan_ros.core.coverage import CoverageConfig, GroundTruth
from viewplan_ros.core.inspection import InspectionEpisode, TaskConfig
from viewplan_ros.core.motors import generate_motor
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.policies import GreedyPolicy, scan_gains
from viewplan_ros.core.runner import planning_request, run_inspection
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.sensor import SensorModel
from viewplan_ros.core.visibility import (
    CHUNK, CandidateSpec, VisibilityCache, build_cache, find_caches,
)

#: Small and fast: a fifth of the resolution, 64 candidates, 1200 ground-truth points.
SENSOR = SensorModel().scaled(0.2)
SPEC = CandidateSpec(32, (0.2, 0.7))
COVERAGE = CoverageConfig(gt_points=1200)


@pytest.fixture(scope="module")
def motor():
    mesh, _ = load_object(motor_seed=3)
    return mesh


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("visibility")


@pytest.fixture(scope="module")
def cache(motor, cache_dir) -> VisibilityCache:
    return build_cache(motor, SENSOR, COVERAGE, SPEC, cache_dir=cache_dir)


def _states(cache: VisibilityCache, count: int, seed: int = 0) -> list[np.ndarray]:
    """Unseen masks as inspections leave them: the union of a few random candidates' views
    seen, plus random subsets."""
    rng = np.random.default_rng(seed)
    states = [np.ones(cache.num_points, bool)]
    for _ in range(count):
        seen = np.zeros(cache.num_points, bool)
        for j in rng.choice(len(cache), size=rng.integers(1, 4), replace=False):
            seen |= cache.seen(int(j))
        states.append(~seen if rng.random() < 0.7 else rng.random(cache.num_points) < 0.3)
    return states


def test_cached_gains_equal_scanning_every_candidate(motor, cache) -> None:
    scanner = Scanner(motor, SENSOR)
    poses = [cache.pose(j) for j in range(len(cache))]
    for wanted in _states(cache, 12):
        reference = scan_gains(scanner, poses, cache.gt_points[wanted], cache.seen_threshold)
        np.testing.assert_array_equal(cache.gains(wanted), reference)
        assert int(np.argmax(cache.gains(wanted))) == int(np.argmax(reference))


def test_greedy_policy_takes_the_cache_and_plans_as_scanning(motor, cache, cache_dir) -> None:
    config = TaskConfig(sensor=SENSOR, coverage=COVERAGE, state_points=256)
    episode = InspectionEpisode(GroundTruth.from_mesh(motor, COVERAGE, seed=0), config)
    scanner = Scanner(motor, SENSOR)
    policy = GreedyPolicy(scanner, cache_dir=cache_dir)
    reference_poses = [cache.pose(j) for j in range(len(cache))]
    checked = []

    class Checking(GreedyPolicy):
        def plan(self, request):
            pose = policy.plan(request)[0]
            gains = scan_gains(scanner, reference_poses, request.uncovered,
                               request.seen_threshold)
            expected = reference_poses[int(np.argmax(gains))]
            np.testing.assert_allclose(pose.matrix(), expected.matrix())
            checked.append(True)
            return [pose]

    summary = run_inspection(episode, scanner, Checking(scanner))
    assert policy.cache is not None and policy.cache.key == cache.key
    assert checked and summary.final_coverage >= 90.0
    # another sampling of the ground truth: the cache does not fit, the scan path plans
    other = InspectionEpisode(GroundTruth.from_mesh(motor, COVERAGE, seed=5), config)
    fresh = GreedyPolicy(scanner, cache_dir=cache_dir)
    fresh.plan(planning_request(other))
    assert fresh.cache is None


def test_a_cache_is_reused_only_for_the_same_object_sensor_and_candidates(motor, tmp_path
                                                                          ) -> None:
    first = build_cache(motor, SENSOR, COVERAGE, SPEC, cache_dir=tmp_path)
    again = build_cache(motor, SENSOR, COVERAGE, SPEC, cache_dir=tmp_path)
    assert again.key == first.key and again.build_seconds == first.build_seconds
    np.testing.assert_array_equal(again.bits, first.bits)
    other_sensor = build_cache(motor, SENSOR.with_range(0.3, 0.45), COVERAGE, SPEC,
                               cache_dir=tmp_path)
    other_spec = build_cache(motor, SENSOR, COVERAGE, CandidateSpec(16, (0.5,)),
                             cache_dir=tmp_path)
    other_mesh = build_cache(generate_motor(4)[0], SENSOR, COVERAGE, CandidateSpec(16, (0.5,)),
                             cache_dir=tmp_path)
    keys = {first.key, other_sensor.key, other_spec.key, other_mesh.key}
    assert len(keys) == 4 and len(list(tmp_path.glob("*.npz"))) == 4
    assert {c.key for c in find_caches(motor, SENSOR, tmp_path)} == {first.key, other_spec.key}


def test_truncated_or_corrupt_cache_files_are_rebuilt_with_a_warning(motor, tmp_path) -> None:
    spec = CandidateSpec(8, (0.5,))
    good = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path)
    (path,) = tmp_path.glob("*.npz")
    path.write_bytes(path.read_bytes()[:200])  # truncated
    with pytest.warns(UserWarning, match="unreadable"):
        rebuilt = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path)
    np.testing.assert_array_equal(rebuilt.bits, good.bits)
    with np.load(path) as data:
        parts = dict(data)
    parts["bits"] = parts["bits"].copy()
    parts["bits"][0, 0] ^= 0xFF  # one flipped byte
    np.savez(path, **parts)
    with pytest.warns(UserWarning, match="corrupt"):
        again = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path)
    np.testing.assert_array_equal(again.bits, good.bits)
    with np.load(path) as data:
        parts = dict(data)
    parts["meta"] = np.array("[1, 2]")  # readable, but not a cache's description
    np.savez(path, **parts)
    with pytest.warns(UserWarning, match="unreadable"):
        build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="noise-free"):
        build_cache(motor, SensorModel(depth_noise_std=0.001), COVERAGE, spec,
                    cache_dir=tmp_path)


def test_an_interrupted_build_resumes_from_its_finished_chunks(motor, tmp_path) -> None:
    spec = CandidateSpec(2 * CHUNK, (0.5,))  # two chunks

    def stop_after_first(done: int, total: int) -> None:
        if done == CHUNK:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "a",
                    progress=stop_after_first)
    assert not list((tmp_path / "a").glob("*.npz"))
    starts = []
    resumed = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "a",
                          progress=lambda done, total: starts.append(done))
    assert starts[0] == CHUNK  # the first chunk was not scanned again
    whole = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "b")
    np.testing.assert_array_equal(resumed.bits, whole.bits)


def test_a_build_that_another_builder_finishes_first_reads_its_cache(motor, tmp_path,
                                                                     monkeypatch) -> None:
    """Two processes building one cache (two evaluations, a training beside `cache build`):
    the one that finishes second finds the chunk folder gone and reads the finished file."""
    spec = CandidateSpec(2 * CHUNK, (0.5,))
    whole = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "b")
    chunks = visibility._run_chunks

    def other_builder_finishes_meanwhile(*args, **kwargs):
        for i, item in enumerate(chunks(*args, **kwargs)):
            if i == 1:  # this one has saved its first chunk
                monkeypatch.setattr(visibility, "_run_chunks", chunks)
                build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "a")
            yield item

    monkeypatch.setattr(visibility, "_run_chunks", other_builder_finishes_meanwhile)
    second = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "a")
    np.testing.assert_array_equal(second.bits, whole.bits)
    assert not list((tmp_path / "a").glob("*.partial"))


def test_parallel_build_gives_the_same_cache(motor, tmp_path) -> None:
    spec = CandidateSpec(2 * CHUNK, (0.5,))
    one = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "one", workers=1)
    two = build_cache(motor, SENSOR, COVERAGE, spec, cache_dir=tmp_path / "two", workers=2)
    np.testing.assert_array_equal(one.bits, two.bits)


# -- the set-cover optimum ----------------------------------------------------------------------
def _synthetic(sets: list[set[int]], points: int) -> VisibilityCache:
    masks = np.zeros((len(sets), points), bool)
    for j, members in enumerate(sets):
        masks[j, list(members)] = True
    return VisibilityCache("synthetic", np.zeros((len(sets), 5)), np.packbits(masks, axis=1),
                           np.zeros((points, 3)), 0.001)


#: Greedy takes the big set first and then needs two more; the optimum is the two others.
TRAP = [set(range(0, 8)), {0, 1, 2, 3, 8, 9}, {4, 5, 6, 7, 10, 11}]


@pytest.mark.parametrize("depth", [3, 0])  # exact search, and the integer program
def test_optimum_beats_greedy_where_greedy_is_trapped(monkeypatch, depth) -> None:
    monkeypatch.setattr(opt._Reduced, "SEARCH_DEPTH", depth)
    result = opt.minimum_views(_synthetic(TRAP, 12), 100.0)
    assert (result.greedy_views, result.best_views, result.lower_bound) == (3, 2, 2)
    assert result.proven and sorted(result.chosen) == [1, 2] and result.gap == 0


def test_optimum_counts_given_views_and_says_when_the_target_is_unreachable() -> None:
    cache = _synthetic(TRAP, 13)  # point 12: no candidate sees it
    result = opt.minimum_views(cache, 100.0)
    assert not result.reachable and result.best_views is None
    assert "not reachable" in result.message and result.reachable_coverage == pytest.approx(
        100 * 12 / 13, abs=1e-3)
    given = np.zeros(12, bool)
    given[8:] = True  # a view already taken saw 8-11
    with_given = opt.minimum_views(_synthetic(TRAP, 12), 100.0, given=[given])
    assert (with_given.best_views, with_given.given, with_given.chosen) == (2, 1, [0])


def test_optimum_on_a_real_cache_is_proven_by_brute_force(cache) -> None:
    small = VisibilityCache(cache.key, cache.views[::4], cache.bits[::4], cache.gt_points,
                            cache.seen_threshold)
    result = opt.minimum_views(small, 80.0, time_limit=30)
    need = math.ceil(0.8 * small.num_points)
    masks = small.masks()
    assert result.reachable and result.proven
    assert np.count_nonzero(masks[result.chosen].any(axis=0)) >= need
    assert len(result.chosen) == result.best_views <= result.greedy_views
    for k in range(1, result.best_views):  # no smaller set reaches it
        assert all(np.count_nonzero(masks[list(c)].any(axis=0)) < need
                   for c in itertools.combinations(range(len(small)), k))


def test_finding_a_good_cache_warns_nothing(motor, cache, cache_dir) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [c.key for c in find_caches(motor, SENSOR, cache_dir)] == [cache.key]


def test_cache_build_command_builds_once_and_reports(sphere_path, tmp_path) -> None:
    import json
    import subprocess
    import sys

    argv = [sys.executable, "-m", "viewplan_ros.cli", "cache", "build", "--motors", "0",
            "--mesh", str(sphere_path), "--target-size", "0", "--cache-dir", str(tmp_path),
            "--gt-points", "1000", "--json"]
    first = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    row = json.loads(first.stdout.strip().splitlines()[-1])
    assert row["candidates"] == 512 and row["reachable_coverage"] == 100.0
    again = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert json.loads(again.stdout.strip().splitlines()[-1]) == row  # read, not rebuilt
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_cache_build_command_under_a_cell(sphere_path, tmp_path) -> None:
    """--cell builds the cache as scanned among the cell's occluders (another cache than in
    free space) and the cell's feasibility masks, both reused by a second run."""
    import json
    import subprocess
    import sys

    argv = [sys.executable, "-m", "viewplan_ros.cli", "cache", "build", "--motors", "0",
            "--mesh", str(sphere_path), "--target-size", "0", "--cache-dir", str(tmp_path),
            "--gt-points", "1000", "--cell", "default", "--json"]
    first = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    row = json.loads(first.stdout.strip().splitlines()[-1])
    assert row["candidates"] == 512 and 0 < row["feasible"] < 512
    assert row["cell_reachable_coverage"] <= row["reachable_coverage"] <= 100.0
    assert len(list(tmp_path.glob("*.npz"))) == 1 and list(tmp_path.glob("feasible_*"))
    again = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert json.loads(again.stdout.strip().splitlines()[-1]) == row  # read, not rebuilt
    free = subprocess.run(argv[:-3] + ["--json"], capture_output=True, text=True, timeout=600)
    assert free.returncode == 0, free.stderr
    assert len(list(tmp_path.glob("*.npz"))) == 2  # the free-space cache is another one
    bad = subprocess.run(argv[:-3] + ["--cell", str(tmp_path / "none.yaml")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "none.yaml" in bad.stderr
