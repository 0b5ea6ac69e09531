"""Bad input gets a clear error naming the problem (or an empty scan), never a crash."""
from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from viewplan_ros.core.mesh_io import MeshLoadError, load_mesh
from viewplan_ros.core.poses import CameraPose, InvalidPoseError, ParameterBox, spherical_pose
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.sensor import SensorModel


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"near": 0.5, "far": 0.3}, "smaller than far"),
        ({"near": 0.3, "far": 0.3}, "smaller than far"),
        ({"near": -0.1}, "near must be >= 0"),
        ({"fov_x_deg": 0.0}, "fov_x_deg"),
        ({"fov_y_deg": -5.0}, "fov_y_deg"),
        ({"fov_x_deg": 180.0}, "fov_x_deg"),
        ({"width": 0}, "width"),
        ({"height": -3}, "height"),
        ({"width": 10.5}, "width"),
        ({"far": math.nan}, "finite"),
    ],
)
def test_sensor_model_is_validated(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        SensorModel(**kwargs)


def test_missing_empty_and_garbage_mesh_files_name_the_file(tmp_path) -> None:
    missing = tmp_path / "nope.stl"
    with pytest.raises(MeshLoadError, match="nope.stl"):
        load_mesh(missing)
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    with pytest.raises(MeshLoadError, match="empty.stl"):
        load_mesh(empty)
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"this is not a mesh at all\n" * 10)
    with pytest.raises(MeshLoadError, match="garbage.ply"):
        load_mesh(garbage)
    with pytest.raises(MeshLoadError, match="not a file"):
        load_mesh(tmp_path)
    good = tmp_path / "cube.stl"
    trimesh.creation.box().export(good)
    with pytest.raises(MeshLoadError, match="target size must be .* >= 0.01"):
        load_mesh(good, target_size=1e-12)


def test_real_meshes_load_centred_and_scaled(shared_meshes) -> None:
    for path in sorted(shared_meshes.glob("*.[sS][tT][lL]")):
        mesh = load_mesh(path, target_size=0.2)
        assert mesh.extents.max() == pytest.approx(0.2)
        np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
        scan = Scanner(mesh).scan(spherical_pose(0.4, 1.0, 0.42))
        assert scan.num_points > 1000, path.name


def test_a_mesh_in_other_units_is_refused_as_it_is_with_the_fix(tmp_path, shared_meshes
                                                                ) -> None:
    """Read as metres, the teapot (mm) was 63 m across and every view inside it: inspected
    to 0 % without a word; a 1 mm part to 0.04 %. Now refused, naming the size and the
    target size that fixes it; scaled, both load."""
    with pytest.raises(MeshLoadError, match=r"teapot.stl is 63.17 across as it is \(its units "
                                            r"read as metres\): larger than .* target size"):
        load_mesh(shared_meshes / "teapot.stl")
    tiny = tmp_path / "tiny.stl"
    trimesh.creation.box(extents=(0.001, 0.001, 0.0005)).export(tiny)
    with pytest.raises(MeshLoadError, match=r"tiny.stl is 0.001 across .*: smaller than"):
        load_mesh(tiny)
    assert load_mesh(tiny, target_size=0.1).extents.max() == pytest.approx(0.1)
    metres = tmp_path / "metres.stl"
    trimesh.creation.box(extents=(1.9, 0.5, 0.5)).export(metres)
    assert load_mesh(metres).extents.max() == pytest.approx(1.9)  # as it is, in range
    from viewplan_ros.core.inspection import COVERAGE_MAX_RADIUS
    from viewplan_ros.core.mesh_io import MAX_AS_IS_SIZE

    assert MAX_AS_IS_SIZE == 2 * COVERAGE_MAX_RADIUS  # the bound is the view sphere's


def test_open_mesh_still_scans(shared_meshes) -> None:
    teapot = load_mesh(shared_meshes / "teapot.stl", target_size=0.2)
    assert not teapot.is_watertight
    scanner = Scanner(teapot)
    assert scanner.scan(spherical_pose(1.0, 1.0, 0.4)).num_points > 1000


def test_nan_poses_are_clear_errors() -> None:
    with pytest.raises(InvalidPoseError, match="finite"):
        spherical_pose(math.nan, 1.0, 0.4)
    with pytest.raises(InvalidPoseError, match="non-finite"):
        CameraPose(np.array([0, np.nan, 0]), np.eye(3))
    with pytest.raises(InvalidPoseError, match="NaN"):
        ParameterBox((0, 0), (1, 1)).to_params([np.nan, 0])
    with pytest.raises(InvalidPoseError, match="not unit length"):
        CameraPose.from_position_quaternion(np.zeros(3), np.array([0, 0, 0, 2.0]))
    with pytest.raises(InvalidPoseError, match="NaN"):
        CameraPose.from_position_quaternion(np.zeros(3), np.array([0, 0, np.nan, 1.0]))
    with pytest.raises(InvalidPoseError, match="rotation"):
        CameraPose(np.zeros(3), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InvalidPoseError, match=">= 0"):
        spherical_pose(0.0, 1.0, -0.2)


def test_camera_inside_the_object_gives_an_empty_scan(sphere) -> None:
    scanner = Scanner(sphere)
    inside = scanner.scan(spherical_pose(0.5, 1.0, 0.01))
    assert inside.inside_object and inside.num_points == 0
    assert np.all(np.isnan(inside.depth))
    centre = scanner.scan(spherical_pose(0.5, 1.0, 0.0))  # the paper's r = 0 action
    assert centre.inside_object and centre.num_points == 0
    outside = scanner.scan(spherical_pose(0.5, 1.0, 0.4))
    assert not outside.inside_object and outside.num_points > 0


def test_mesh_without_triangles_is_refused() -> None:
    with pytest.raises(ValueError, match="without triangles"):
        Scanner(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=int)))
