"""The sensor model's limits and depth noise, and the one-cast scan against a plain
reference."""
from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from conftest import quad
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.poses import CameraPose, fibonacci_sphere, spherical_pose
from viewplan_ros.core.scanner import Scanner, ScanResult
from viewplan_ros.core.sensor import (
    MAX_DEPTH_NOISE_STD, MAX_FAR, MAX_HEIGHT, MAX_PIXELS, MAX_WIDTH, ROI_RANGE, SensorModel,
)

FORWARD = CameraPose(np.zeros(3), np.eye(3))


@pytest.fixture(scope="module")
def motor() -> trimesh.Trimesh:
    return load_object(None, None, None)[0]


# -- limits -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"width": MAX_WIDTH + 1}, "width must be <= 4096"),
        ({"height": MAX_HEIGHT + 1}, "height must be <= 4096"),
        ({"width": 100000}, "MAX_WIDTH"),
        ({"width": 4096, "height": 4096}, "MAX_PIXELS"),
        ({"width": 2449, "height": 2048}, "MAX_PIXELS"),
        ({"far": MAX_FAR + 0.01}, "far must be <= 10.0 m"),
        ({"near": 11.0, "far": 12.0}, "MAX_FAR"),
        ({"depth_noise_std": -0.001}, r"depth_noise_std .*-0\.001"),
        ({"depth_noise_std": 0.051}, r"depth_noise_std .*0\.051"),
        ({"depth_noise_std": math.nan}, "depth_noise_std .*nan"),
        ({"depth_noise_std": math.inf}, "depth_noise_std .*inf"),
        ({"depth_noise_std": "0.01"}, "depth_noise_std .*'0.01'"),
    ],
)
def test_limits_are_refused_with_the_limit_named(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        SensorModel(**kwargs)


def test_the_limits_themselves_are_accepted() -> None:
    assert MAX_PIXELS == 2448 * 2048
    SensorModel(width=2448, height=2048)  # Zivid 2+
    SensorModel(width=MAX_WIDTH, height=MAX_PIXELS // MAX_WIDTH)
    SensorModel(near=0.0, far=MAX_FAR, depth_noise_std=MAX_DEPTH_NOISE_STD)
    assert SensorModel().depth_noise_std == 0.0


def test_scaled_and_with_range_carry_every_other_field() -> None:
    base = SensorModel(width=400, height=200, fov_x_deg=30.0, fov_y_deg=20.0, near=0.2,
                       far=0.6, depth_noise_std=0.002)
    small = base.scaled(0.5)
    assert (small.width, small.height) == (200, 100)
    assert small.depth_noise_std == 0.002 and (small.near, small.far) == (0.2, 0.6)
    assert (small.fov_x_deg, small.fov_y_deg) == (30.0, 20.0)
    roi = base.with_range(*ROI_RANGE)
    assert (roi.near, roi.far) == ROI_RANGE
    assert roi.depth_noise_std == 0.002 and (roi.width, roi.height) == (400, 200)
    with pytest.raises(ValueError, match="MAX_WIDTH"):
        base.scaled(20.0)


# -- depth noise ------------------------------------------------------------------------


def test_depth_noise_moves_points_along_their_rays() -> None:
    """Same pixels as the ideal scan, each range off by N(0, std); depth follows the points."""
    std = 0.004
    ideal = Scanner(quad(0.4)).scan(FORWARD)
    noisy = Scanner(quad(0.4), SensorModel(depth_noise_std=std), seed=1).scan(FORWARD)
    assert np.array_equal(noisy.pixel_index, ideal.pixel_index)
    true_range = np.linalg.norm(ideal.points, axis=1)
    noisy_range = np.linalg.norm(noisy.points, axis=1)
    error = noisy_range - true_range
    assert abs(error.mean()) < 3 * std / math.sqrt(len(error))
    assert error.std() == pytest.approx(std, rel=0.02)
    directions = noisy.points / noisy_range[:, None]
    np.testing.assert_allclose(directions, ideal.points / true_range[:, None], atol=1e-6)
    depth = noisy.depth.ravel()[noisy.pixel_index]
    np.testing.assert_allclose(depth, noisy.points[:, 2], rtol=1e-9)
    np.testing.assert_allclose(noisy.points_in_camera_frame(), noisy.points, atol=1e-12)


def test_depth_noise_is_seeded_per_scanner() -> None:
    sensor = SensorModel(depth_noise_std=0.002)
    first, again = (Scanner(quad(0.4), sensor, seed=5) for _ in range(2))
    a1, a2 = first.scan(FORWARD).points, first.scan(FORWARD).points
    assert not np.array_equal(a1, a2)  # the generator moves on between scans
    assert np.array_equal(again.scan(FORWARD).points, a1)
    first.seed(5)
    assert np.array_equal(first.scan(FORWARD).points, a1)
    assert not np.array_equal(Scanner(quad(0.4), sensor, seed=6).scan(FORWARD).points, a1)
    # a noisy scan with another sensor of the call uses that sensor's noise
    ideal = Scanner(quad(0.4)).scan(FORWARD).points
    assert not np.array_equal(Scanner(quad(0.4)).scan(FORWARD, sensor).points, ideal)


def test_zero_noise_draws_nothing_and_changes_nothing() -> None:
    """An ideal scan leaves the generator alone: later noisy scans stay reproducible."""
    noisy = SensorModel(depth_noise_std=0.002)
    scanner = Scanner(quad(0.4), SensorModel(), seed=3)
    ideal = scanner.scan(FORWARD)
    assert np.array_equal(ideal.points, Scanner(quad(0.4), seed=99).scan(FORWARD).points)
    after_ideal = scanner.scan(FORWARD, noisy).points
    assert np.array_equal(after_ideal, Scanner(quad(0.4), seed=3).scan(FORWARD, noisy).points)


# -- the one-cast scan against a plain reference ------------------------------------------


def reference_scan(scanner: Scanner, pose: CameraPose, sensor: SensorModel) -> ScanResult:
    """The scan as the README defines it, one step at a time in float64: inside test with
    26 probe rays first, then one ray per pixel, first hit, ``near <= range <= far``."""
    probes = fibonacci_sphere(26)
    probe_hits = scanner.cast_rays(np.broadcast_to(pose.position, probes.shape), probes)
    inside = bool(np.all(np.isfinite(probe_hits["t_hit"]))) and np.mean(
        np.sum(probe_hits["normals"] * probes, axis=1) > 0) > 0.9
    shape = (sensor.height, sensor.width)
    if inside:
        return ScanResult(pose, np.zeros((0, 3)), np.full(shape, np.nan),
                          np.zeros(shape, np.uint8), np.zeros(0, np.int64), sensor, True)
    dirs_cam = sensor.ray_directions()
    dirs = dirs_cam @ pose.rotation.T
    hits = scanner.cast_rays(np.broadcast_to(pose.position, dirs.shape), dirs)
    t = hits["t_hit"].astype(np.float64)
    index = np.nonzero((t >= sensor.near) & (t <= sensor.far))[0]
    points = pose.position + dirs[index] * t[index, None]
    depth = np.full(len(t), np.nan)
    depth[index] = t[index] * dirs_cam[index, 2]
    cos = np.abs(np.sum(hits["normals"][index] * dirs[index], axis=1))
    intensity = np.zeros(len(t), np.uint8)
    intensity[index] = (40.0 + 215.0 * cos).astype(np.uint8)
    return ScanResult(pose, points, depth.reshape(shape), intensity.reshape(shape), index,
                      sensor)


def assert_same_scan(scan: ScanResult, ref: ScanResult) -> None:
    """Equal to float rounding: the reference's float64 rays round to float32 differently
    by up to 1 ulp, which can flip a grazing pixel at a silhouette or a hit on a triangle
    edge to the neighbouring triangle (1 in 10,000 pixels allowed)."""
    assert scan.inside_object == ref.inside_object
    n = scan.sensor.width * scan.sensor.height
    mine, theirs = np.zeros(n, bool), np.zeros(n, bool)
    mine[scan.pixel_index], theirs[ref.pixel_index] = True, True
    assert np.count_nonzero(mine != theirs) <= max(2, n // 10000)
    assert np.all(np.diff(scan.pixel_index) > 0)  # row-major pixel order
    common = mine & theirs
    at = np.full((n, 3), np.nan)
    at[scan.pixel_index] = scan.points
    ref_at = np.full((n, 3), np.nan)
    ref_at[ref.pixel_index] = ref.points
    error = np.abs(at[common] - ref_at[common])
    assert error.max(initial=0.0) < 2e-5
    assert not error.size or np.median(error) < 1e-6
    if scan.depth is not None:
        assert np.array_equal(np.isfinite(scan.depth.ravel()), mine)
        np.testing.assert_allclose(scan.depth.ravel()[common], ref.depth.ravel()[common],
                                   atol=2e-5)
        difference = scan.intensity.ravel()[common].astype(int) - ref.intensity.ravel()[common]
        # a ray on a triangle edge may take the neighbour's normal
        assert np.count_nonzero(np.abs(difference) > 1) <= max(2, n // 10000), difference
        assert np.all(scan.intensity.ravel()[~mine] == 0)


def test_scan_matches_the_reference_on_the_motor(motor) -> None:
    scanner = Scanner(motor)
    rng = np.random.default_rng(4)
    poses = [spherical_pose(rng.uniform(0, 2 * np.pi), np.arccos(rng.uniform(-1, 1)),
                            rng.uniform(0.36, 0.48)) for _ in range(4)]
    poses += [spherical_pose(0.3, 1.2, 0.0), spherical_pose(1.0, 2.0, 0.005)]  # inside
    sensors = [scanner.sensor, scanner.sensor.scaled(0.25), scanner.sensor.with_range(0.2, 0.45)]
    inside = 0
    for pose in poses:
        for sensor in sensors:
            ref = reference_scan(scanner, pose, sensor)
            inside += ref.inside_object
            assert_same_scan(scanner.scan(pose, None if sensor is scanner.sensor else sensor),
                             ref)
            assert_same_scan(scanner.scan(pose, sensor, images=False), ref)
    assert inside == 2 * len(sensors)  # both inside poses were detected


def test_scan_with_many_sensors_in_turn_matches_the_reference(sphere) -> None:
    """More sensors than the scanner caches ray setups for, in turn and again."""
    scanner = Scanner(sphere)
    pose = spherical_pose(0.7, 1.1, 0.4)
    factors = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.1, 0.6, 1.0, 0.2)
    for factor in factors:
        sensor = scanner.sensor.scaled(factor)
        assert_same_scan(scanner.scan(pose, sensor), reference_scan(scanner, pose, sensor))
    centre = scanner.scan(spherical_pose(0.0, 0.5, 0.0), scanner.sensor.scaled(0.3))
    assert centre.inside_object and centre.num_points == 0
