"""Coverage bookkeeping, state encodings, RoIs and rewards."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from viewplan_ros.core.coverage import CoverageConfig, CoverageTracker, GroundTruth, seen_mask
from viewplan_ros.core.encodings import encode_v1, encode_v2, exact_count_indices, state_indices
from viewplan_ros.core.inspection import InspectionEpisode, TaskConfig
from viewplan_ros.core.poses import spherical_pose
from viewplan_ros.core.reward import RewardConfig, roi_view_budget
from viewplan_ros.core.rois import grow_rois, rois_from_points
from viewplan_ros.core.scanner import Scanner


@pytest.fixture(scope="module")
def truth(sphere) -> GroundTruth:
    return GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=3000), seed=0)


def test_ground_truth_is_even_and_on_surface(truth) -> None:
    radii = np.linalg.norm(truth.points, axis=1)
    np.testing.assert_allclose(radii, 0.08, atol=2e-4)
    nn, _ = cKDTree(truth.points).query(truth.points, k=2)
    spacing = nn[:, 1]
    assert spacing.min() > 0.4 * truth.spacing  # no clumps
    assert truth.seen_threshold == pytest.approx(0.5 * truth.spacing)


def test_visibility_filter_drops_hidden_points() -> None:
    import trimesh

    outer = trimesh.creation.box([0.1, 0.1, 0.1])
    inner = trimesh.creation.box([0.04, 0.04, 0.04])  # fully enclosed: never visible
    both = trimesh.util.concatenate([outer, inner])
    kept = GroundTruth.from_mesh(both, CoverageConfig(gt_points=2000), seed=0)
    assert np.all(np.abs(kept.points).max(axis=1) > 0.045)
    every = GroundTruth.from_mesh(both, CoverageConfig(gt_points=2000, visible_only=False), seed=0)
    assert np.any(np.abs(every.points).max(axis=1) < 0.025)


def test_seen_uses_the_metric_threshold() -> None:
    targets = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    cloud = np.array([[0.0009, 0, 0]])
    assert seen_mask(cloud, targets, 0.001).tolist() == [True, False]
    assert seen_mask(cloud, targets, 0.0008).tolist() == [False, False]
    assert seen_mask(np.zeros((0, 3)), targets, 1.0).tolist() == [False, False]


def test_incremental_coverage_equals_exact_union(sphere, truth) -> None:
    scanner = Scanner(sphere)
    scans = [scanner.scan(spherical_pose(phi, 1.2, 0.4)).points for phi in (0.0, 2.0, 4.0)]
    tracker = CoverageTracker(truth)
    gains = [tracker.update(s).gain for s in scans]
    exact = CoverageTracker(truth)
    exact.update(np.concatenate(scans))
    assert tracker.coverage == pytest.approx(exact.coverage)
    assert sum(gains) == pytest.approx(tracker.coverage)
    assert np.array_equal(tracker.seen, exact.seen)
    assert len(tracker.uncovered_cloud) == np.count_nonzero(~tracker.seen)
    # P_cov is the voxel-downsampled union: far fewer points, none far from a scanned one
    raw = np.concatenate(scans)
    assert len(tracker.covered_cloud) < len(raw) / 5
    dist, _ = cKDTree(tracker.covered_cloud).query(raw)
    assert dist.max() <= tracker.voxel_size * math.sqrt(3)


def test_a_scan_that_cannot_be_booked_leaves_the_tracker_as_it_was(sphere, truth) -> None:
    """A scan spanning more voxels than Open3D can index (a finite no-return value of
    3.4e38 m) is refused naming why, and nothing of it is booked: no point seen, no view."""
    scan = Scanner(sphere).scan(spherical_pose(0.0, 1.2, 0.4)).points
    tracker = CoverageTracker(truth)
    tracker.update(scan[: len(scan) // 2])
    seen, views, covered = tracker.seen.copy(), tracker.num_views, tracker.covered_cloud.copy()
    with pytest.raises(ValueError, match="too wide for .* voxels"):
        tracker.update(np.vstack([scan, [[3.4e38, 0.0, 0.0]]]))
    assert np.array_equal(tracker.seen, seen) and tracker.num_views == views
    assert np.array_equal(tracker.covered_cloud, covered)
    assert tracker.update(scan).gain > 0  # the same scan, without the bad point, counts


def test_exact_count_indices_and_determinism() -> None:
    def rng() -> np.random.Generator:
        return np.random.default_rng(7)

    assert len(exact_count_indices(10_000, 2048, rng())) == 2048
    assert len(set(exact_count_indices(10_000, 2048, rng()).tolist())) == 2048
    padded = exact_count_indices(100, 2048, rng())
    assert len(padded) == 2048 and set(padded.tolist()) == set(range(100))
    assert np.array_equal(exact_count_indices(5000, 300, rng()),
                          exact_count_indices(5000, 300, rng()))
    assert encode_v1(np.zeros((0, 3)), 64, rng()).shape == (64, 3)


def test_v2_encoding_values() -> None:
    pts = np.arange(30, dtype=float).reshape(10, 3)
    required = np.array([True] * 5 + [False] * 5)
    seen = np.array([True, False] * 5)
    state = encode_v2(pts, required, seen, np.arange(10))
    assert state.shape == (10, 4) and state.dtype == np.float32
    assert state[:, 3].tolist() == [1, -1, 1, -1, 1, 0, 0, 0, 0, 0]
    idx = state_indices(10, 6, np.random.default_rng(0), priority=required)
    assert set(np.flatnonzero(required)) <= set(idx.tolist())


def test_rois_are_connected_disjoint_patches(truth) -> None:
    rois = grow_rois(truth.points, 3, 150, np.random.default_rng(3))
    assert [len(r) for r in rois] == [150, 150, 150]
    assert len(set(np.concatenate(rois).tolist())) == 450
    for roi in rois:
        pts = truth.points[roi]
        graph = cKDTree(pts).sparse_distance_matrix(cKDTree(pts), 2.5 * truth.spacing)
        assert connected_components(graph, directed=False)[0] == 1
        assert np.linalg.norm(pts - pts.mean(0), axis=1).max() < 0.5 * 0.08 * math.pi
    again = grow_rois(truth.points, 3, 150, np.random.default_rng(3))
    assert all(np.array_equal(a, b) for a, b in zip(rois, again))
    with pytest.raises(ValueError, match="do not fit"):
        grow_rois(truth.points, 100, 150, np.random.default_rng(0))


def test_rois_from_outside_points(truth) -> None:
    given = truth.points[:5] + 1e-4
    idx = rois_from_points(truth.points, given, radius=truth.seen_threshold)
    assert set(range(5)) <= set(idx.tolist())
    assert len(rois_from_points(truth.points, np.full((3, 3), np.nan), 0.01)) == 0


def test_rewards_and_termination() -> None:
    overall = RewardConfig()
    assert overall.reward(10.0, 50.0) == pytest.approx(0.10)
    assert overall.reward(0.0, 50.0) == 0.0
    assert overall.reward(5.0, 91.0) == pytest.approx(1.05)
    roi = RewardConfig.roi(num_rois=2)
    assert roi.max_views == 6 == roi_view_budget(2)
    assert roi.reward(50.0, 50.0) == pytest.approx(0.125)
    assert roi.reward(0.0, 50.0) == -0.25
    assert roi.reward(0.0, 95.0) == pytest.approx(4.75)
    with pytest.raises(ValueError, match="target coverage"):
        RewardConfig(target_coverage=120)


def test_episode_steps_terminate_at_target_or_budget(sphere) -> None:
    config = TaskConfig(coverage=CoverageConfig(gt_points=2000), state_points=256).with_budget(3)
    episode = InspectionEpisode.from_mesh(sphere, config)
    scanner = Scanner(sphere)
    empty = np.zeros((0, 3))
    assert not episode.record(episode.initial_pose(), empty).truncated
    episode.record(episode.initial_pose(), empty)
    assert episode.record(episode.initial_pose(), empty).truncated
    episode.reset(seed=1)
    assert episode.observation().shape == (256, 4)
    assert np.all(episode.observation()[:, 3] == -1)
    axes = [(0, 1.57), (1.57, 1.57), (3.14, 1.57), (4.71, 1.57), (0, 0.01), (0, 3.13)]
    for view in axes:
        pose = spherical_pose(*view, 0.4)
        step = episode.record(pose, scanner.scan(pose).points)
        if step.terminated:
            break
    assert step.terminated and episode.coverage >= 90.0
    assert step.reward >= 1.0


def test_roi_episode_counts_only_roi_points(sphere) -> None:
    config = TaskConfig.roi_task(num_rois=2, roi_points=50,
                                 coverage=CoverageConfig(gt_points=2000), state_points=512)
    episode = InspectionEpisode.from_mesh(sphere, config)
    episode.reset(seed=4)
    obs = episode.observation()
    assert np.count_nonzero(obs[:, 3] == -1) == 100  # both RoIs are in the state
    assert config.sensor.near == 0.15 and config.reward.max_views == 6
