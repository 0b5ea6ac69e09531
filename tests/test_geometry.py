"""Known-answer geometry of the scan simulation and the pose conventions."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import quad
from viewplan_ros.core.coverage import CoverageConfig, CoverageTracker, GroundTruth
from viewplan_ros.core.poses import (
    CameraPose,
    five_parameter_box,
    five_parameter_pose,
    look_at_rotation,
    pose_to_five_parameters,
    position_error,
    rotation_error,
    spherical_box,
    spherical_pose,
)
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.sensor import SensorModel

FORWARD = CameraPose(np.zeros(3), np.eye(3))  # optical z = world z


def test_plane_at_known_distance_gives_known_depth() -> None:
    scan = Scanner(quad(0.4)).scan(FORWARD)
    sensor = scan.sensor
    assert scan.num_points == sensor.width * sensor.height
    np.testing.assert_allclose(scan.points[:, 2], 0.4, atol=1e-6)
    np.testing.assert_allclose(scan.depth, 0.4, atol=1e-6)
    assert scan.depth.shape == (sensor.height, sensor.width)


def test_field_of_view_edges() -> None:
    sensor = SensorModel()
    scan = Scanner(quad(0.4), sensor).scan(FORWARD)
    half_x = math.tan(math.radians(sensor.fov_x_deg / 2)) * (sensor.width - 1) / sensor.width
    half_y = math.tan(math.radians(sensor.fov_y_deg / 2)) * (sensor.height - 1) / sensor.height
    assert np.max(np.abs(scan.points[:, 0])) == pytest.approx(0.4 * half_x, rel=1e-5)
    assert np.max(np.abs(scan.points[:, 1])) == pytest.approx(0.4 * half_y, rel=1e-5)
    # image right = +x, image down = +y (REP 103 optical frame)
    row = scan.depth.shape[0] // 2
    left, right = scan.points.reshape(sensor.height, sensor.width, 3)[row, [0, -1], 0]
    assert left < 0 < right


def test_object_just_inside_and_outside_the_field_of_view() -> None:
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.004)
    half = math.radians(27.0 / 2)
    inside = ball.copy().apply_translation([0.4 * math.tan(half - 0.03), 0, 0.4])
    outside = ball.copy().apply_translation([0.4 * math.tan(half) + 0.006, 0, 0.4])
    assert Scanner(inside).scan(FORWARD).num_points > 0
    assert Scanner(outside).scan(FORWARD).num_points == 0


def test_near_and_far_limits_at_their_edges() -> None:
    """A pixel returns exactly when its ray's range to the wall lies in [near, far]."""
    sensor = SensorModel()
    dir_z = sensor.ray_directions()[:, 2].reshape(sensor.height, sensor.width)
    for z in (sensor.near - 1e-3, sensor.near + 1e-4, 0.48, sensor.far - 1e-4, sensor.far + 1e-3):
        depth = Scanner(quad(z), sensor).scan(FORWARD).depth
        ranges = z / dir_z
        expected = (ranges >= sensor.near) & (ranges <= sensor.far)
        assert np.array_equal(np.isfinite(depth), expected), z
    # at z = 0.48 the centre ray (range 0.48) returns, the corner rays (range > 0.5) do not
    depth = Scanner(quad(0.48)).scan(FORWARD).depth
    assert np.isfinite(depth[sensor.height // 2, sensor.width // 2])
    assert np.isnan(depth[0, 0]) and np.isnan(depth[-1, -1])
    assert Scanner(quad(sensor.near - 0.05)).scan(FORWARD).num_points == 0
    assert Scanner(quad(sensor.far + 1e-3)).scan(FORWARD).num_points == 0


def test_six_axis_views_cover_a_sphere(sphere) -> None:
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=4000), seed=0)
    tracker = CoverageTracker(truth)
    scanner = Scanner(sphere)
    axes = [(0, math.pi / 2), (math.pi / 2, math.pi / 2), (math.pi, math.pi / 2),
            (3 * math.pi / 2, math.pi / 2), (0, 0.0), (0, math.pi)]
    for phi, theta in axes:
        tracker.update(scanner.scan(spherical_pose(phi, theta, 0.4)).points)
    assert tracker.coverage >= 97.0
    tracker.reset()
    tracker.update(scanner.scan(spherical_pose(0, math.pi / 2, 0.4)).points)
    assert 30.0 < tracker.coverage < 50.0  # one side sees less than half of a sphere


def test_look_at_points_optical_axis_at_centre() -> None:
    rng = np.random.default_rng(0)
    centre = np.array([0.1, -0.2, 0.05])
    for _ in range(50):
        phi, theta, r = rng.uniform(0, 2 * math.pi), rng.uniform(0, math.pi), rng.uniform(0.1, 1)
        pose = spherical_pose(phi, theta, r, centre)
        towards = (centre - pose.position) / np.linalg.norm(centre - pose.position)
        np.testing.assert_allclose(pose.optical_axis, towards, atol=1e-9)
        assert np.linalg.det(pose.rotation) == pytest.approx(1.0)
        assert abs(pose.rotation[2, 0]) < 1e-9  # roll 0: optical x stays horizontal
    down = look_at_rotation(0.3, 0.0)  # straight above: still a proper rotation
    np.testing.assert_allclose(down[:, 2], [0, 0, -1], atol=1e-12)


def test_rotation_error_known_rotations() -> None:
    eye = np.eye(3)
    assert rotation_error(eye, eye) == pytest.approx(0.0, abs=1e-7)
    for angle in (0.1, 0.3, math.pi / 2, 2.5, math.pi):
        axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1, 2, -0.5])
        rot = Rotation.from_rotvec(angle * axis)
        assert rotation_error(rot.as_matrix(), eye) == pytest.approx(angle, abs=1e-6)
    a, b = spherical_pose(0.0, 1.0, 0.4), spherical_pose(0.0, 1.0, 0.5)
    assert position_error(a, b) == pytest.approx(0.1)


def test_unit_mapping_round_trip_and_clipping() -> None:
    box = spherical_box(1.0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1, 1, 3)
        np.testing.assert_allclose(box.to_unit(box.to_params(a)), a, atol=1e-12)
    np.testing.assert_allclose(box.to_params([-1, -1, -1]), [0, 0, 0])
    np.testing.assert_allclose(box.to_params([1, 1, 1]), [2 * math.pi, math.pi, 1.0])
    np.testing.assert_allclose(box.to_params([5, 5, 5]), box.to_params([1, 1, 1]))


def test_five_parameter_pose_round_trip() -> None:
    box = five_parameter_box()
    rng = np.random.default_rng(2)
    for _ in range(20):
        params = box.to_params(rng.uniform(-0.95, 0.95, 5))
        params[1] = np.clip(params[1], 0.2, math.pi - 0.2)
        pose = five_parameter_pose(*params)
        back = five_parameter_pose(*pose_to_five_parameters(pose))
        assert position_error(pose, back) < 1e-9
        assert rotation_error(pose, back) < 1e-6
    plain = five_parameter_pose(1.0, 1.0, 0.4, 0.0, 0.0)
    assert rotation_error(plain, spherical_pose(1.0, 1.0, 0.4)) < 1e-9


def test_intrinsics_match_opening_angles() -> None:
    sensor = SensorModel()
    k = sensor.intrinsic_matrix
    assert 2 * math.degrees(math.atan((sensor.width / 2) / k[0, 0])) == pytest.approx(27.0)
    assert 2 * math.degrees(math.atan((sensor.height / 2) / k[1, 1])) == pytest.approx(25.0)


def test_aimed_pose_looks_through_its_target() -> None:
    from viewplan_ros.core.poses import InvalidPoseError, aimed_pose

    position, target = np.array([0.3, -0.1, 0.2]), np.array([0.02, 0.05, -0.01])
    pose = aimed_pose(position, target)
    towards = (target - position) / np.linalg.norm(target - position)
    assert pose.optical_axis @ towards == pytest.approx(1.0)
    assert np.allclose(pose.position, position)
    with pytest.raises(InvalidPoseError, match="same point"):
        aimed_pose(target, target)


def test_aimed_views_around_a_view_nearest_first_within_the_radii() -> None:
    from viewplan_ros.core.poses import aimed_views_around, direction_from_angles

    target = np.array([0.01, 0.0, 0.02])
    views = aimed_views_around(1.0, 1.2, 0.3, target, (-20.0, 0.0, 20.0), (0.8, 1.0, 1.5),
                               (0.1, 0.4))
    assert len(views) == 27
    assert np.allclose(views[0].position, 0.3 * direction_from_angles(1.0, 1.2))
    radii = np.linalg.norm([v.position for v in views], axis=1)
    assert radii.min() == pytest.approx(0.24) and radii.max() == pytest.approx(0.4)
    for view in views:
        towards = (target - view.position) / np.linalg.norm(target - view.position)
        assert view.optical_axis @ towards == pytest.approx(1.0)
