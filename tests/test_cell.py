"""The robot cell (core/cell.py) and its motions (core/motion.py), ROS-free."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

pin = pytest.importorskip("pinocchio")

from viewplan_ros.core.cell import CELLS_DIR, DEFAULT_CELL, Cell, CellError  # noqa: E402
from viewplan_ros.core.motion import (  # noqa: E402
    PathError, check_states, joint_path_length, motion_time, plan_path, time_parameterize,
)
from viewplan_ros.core.objects import load_object  # noqa: E402
from viewplan_ros.core.poses import CameraPose, spherical_pose  # noqa: E402


@pytest.fixture(scope="module")
def cell() -> Cell:
    mesh, _ = load_object()
    return Cell.default().with_object(mesh)


def _axis_error_deg(a: CameraPose, b: CameraPose) -> float:
    return math.degrees(math.acos(float(np.clip(a.optical_axis @ b.optical_axis, -1, 1))))


def test_default_cell_loads(cell):
    assert cell.name == "ur5_turntable" and cell.path == DEFAULT_CELL
    assert cell.has_turntable and cell.joint_names[-1] == "turntable_joint"
    assert len(cell.joint_names) == 7
    for array in (cell.lower, cell.upper, cell.max_velocity, cell.max_acceleration, cell.home):
        assert array.shape == (7,)
    assert np.all(cell.lower < cell.upper) and cell.within_limits(cell.home)
    assert cell.collisions(cell.home) == []
    assert cell.capture_time > 0
    # The object rests on the plate: its lowest vertex at the turntable top.
    mesh, _ = load_object()
    lowest = (cell.object_pose_cell(0.0)[:3, :3] @ mesh.vertices.T).T[:, 2].min() \
        + cell.object_pose_cell(0.0)[2, 3]
    assert lowest == pytest.approx(0.12, abs=1e-6)


def test_fixed_variant_has_no_turntable():
    fixed = Cell.load(CELLS_DIR / "ur5_fixed.yaml")
    assert not fixed.has_turntable and len(fixed.joint_names) == 6
    assert fixed.collisions(fixed.home) == []
    result = fixed.feasible(spherical_pose(math.pi, 0.6, 0.45))   # robot side
    assert result.ok and result.config.shape == (6,)


def _write(tmp_path, change) -> str:
    data = yaml.safe_load(DEFAULT_CELL.read_text())
    change(data)
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("change, words", [
    (lambda d: d["robot"].update(urdf="missing/ur5.urdf"), ["robot.urdf", "not found"]),
    (lambda d: d["robot"]["base"].update(xyz=[0.0, float("nan"), 0.0]),
     ["robot.base.xyz", "finite"]),
    (lambda d: d["camera"]["hand_eye"].update(rpy=[0.0, 0.0]), ["camera.hand_eye.rpy", "3"]),
    (lambda d: d["camera"]["hand_eye"].update(rpy=[0.0, 9.0, 0.0]),
     ["camera.hand_eye.rpy", "pi"]),
    (lambda d: d["table"].update(colour="red"), ["table.colour", "unknown key"]),
    (lambda d: d.update(gripper=True), ["gripper", "unknown key"]),
    (lambda d: d["robot"]["joints"]["elbow_joint"].update(lower=1.0, upper=1.0),
     ["robot.joints.elbow_joint", "lower"]),
    (lambda d: d["turntable"]["joint"].update(lower=2.0, upper=-2.0),
     ["turntable.joint", "lower"]),
    (lambda d: d["robot"].update(home=[0.0] * 5), ["robot.home", "6"]),
    (lambda d: d["robot"]["joints"].pop("wrist_3_joint"),
     ["robot.joints.wrist_3_joint", "missing"]),
    (lambda d: d["robot"].update(urdf=d["robot"]["srdf"]), ["ur5.srdf", "lacks the UR5 links"]),
    (lambda d: d["robot"].update(urdf=str(DEFAULT_CELL)), ["ur5_turntable.yaml", "not parse"]),
    # an empty key became its default (hand_eye the identity), 1.5 iterations were cut to 1
    (lambda d: d["camera"].update(hand_eye=None), ["camera.hand_eye", "is empty (null)"]),
    (lambda d: d["ik"].update(max_iterations=1.5), ["ik.max_iterations", "whole number"]),
])
def test_bad_cell_files_name_the_problem(tmp_path, change, words):
    path = _write(tmp_path, change)
    with pytest.raises(CellError) as info:
        Cell.load(path)
    message = str(info.value)
    assert path in message
    for word in words:
        assert word in message


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(CellError, match="not found"):
        Cell.load(tmp_path / "nope.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("robot: [unclosed\n")
    with pytest.raises(CellError, match="YAML"):
        Cell.load(broken)
    binary = tmp_path / "motor.stl"  # a mesh given where a cell belongs
    binary.write_bytes(b"solid\x00\xd7\xff" * 40)
    with pytest.raises(CellError, match=r"motor\.stl is not a cell YAML \(not UTF-8"):
        Cell.load(binary)
    folder = tmp_path / "cells"
    folder.mkdir()
    with pytest.raises(CellError, match="not found"):  # a folder is not a cell file
        Cell.load(folder)


def test_ik_solution_reaches_the_view(cell):
    for view in (spherical_pose(0.3, 0.6, 0.45), spherical_pose(2.5, 1.3, 0.40),
                 spherical_pose(4.0, 0.2, 0.42)):
        result = cell.feasible(view)
        assert result.ok, result.reason
        assert cell.within_limits(result.config) and cell.collisions(result.config) == []
        reached = cell.camera_pose(result.config)
        assert np.linalg.norm(reached.position - view.position) < 1e-3
        assert _axis_error_deg(reached, view) < 0.5
        assert np.linalg.norm(result.camera.position - reached.position) < 1e-9
        # The same pose through the cell-frame chain.
        cell_pose = cell.object_pose_cell(cell.turntable_angle(result.config)) @ view.matrix()
        assert np.allclose(cell.camera_pose_cell(result.config)[:3, 3], cell_pose[:3, 3],
                           atol=1e-3)


def test_view_from_below_the_table_is_a_collision(cell):
    for view in (spherical_pose(0.0, math.pi, 0.45), spherical_pose(1.0, 2.0, 0.45)):
        result = cell.feasible(view)
        assert not result.ok and result.config is None
        assert result.reason.startswith("collision:"), result.reason
        assert any("table" in pair for pair in result.collisions)


def test_out_of_reach_view_is_an_ik_failure(cell):
    result = cell.feasible(spherical_pose(0.0, 0.0, 1.0))   # 1.2 m above the table
    assert not result.ok and result.reason.startswith("IK failed"), result.reason


def test_turntable_gives_least_motion(cell):
    first = cell.feasible(spherical_pose(0.5, 0.9, 0.45))
    assert first.ok
    # The same view again costs (almost) no motion.
    again = cell.feasible(spherical_pose(0.5, 0.9, 0.45), current=first.config)
    assert again.ok and joint_path_length(np.stack([first.config, again.config])) < 0.05
    # The view turned by one grid step about the turntable axis: turning the plate by that
    # step and keeping the arm is the cheapest way.
    step = yaml.safe_load(DEFAULT_CELL.read_text())["turntable"]["joint"]["step"]
    turned = CameraPose(_rz(-step) @ first.camera.position, _rz(-step) @ first.camera.rotation)
    result = cell.feasible(turned, current=first.config)
    assert result.ok
    assert result.config[6] == pytest.approx(first.config[6] + step, abs=1e-6)
    assert joint_path_length(np.stack([first.config, result.config])) < step + 0.05


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_feasible_mask_agrees_with_feasible(cell):
    views = [spherical_pose(0.3, 0.6, 0.45), spherical_pose(0.0, math.pi, 0.45),
             spherical_pose(2.0, 1.0, 0.5), spherical_pose(0.0, 0.0, 1.0)]
    mask = cell.feasible_mask(views)
    assert mask.tolist() == [cell.feasible(v).ok for v in views] == [True, False, True, False]


def test_feasible_mask_views_are_feasible_from_anywhere(cell):
    """Every view the mask keeps (greedy, the optimum and the reachable coverage take it as
    feasible) is feasible from home and from where another feasible view left the robot."""
    from viewplan_ros.core.inspection import COVERAGE_MAX_RADIUS
    from viewplan_ros.core.sensor import SensorModel
    from viewplan_ros.core.visibility import CandidateSpec, view_pose

    mesh, _ = load_object()
    params = CandidateSpec.for_task("coverage", COVERAGE_MAX_RADIUS).views(mesh.vertices,
                                                                           SensorModel())
    views = [view_pose(p) for p in params]
    mask = cell.feasible_mask(views)
    kept = np.flatnonzero(mask)
    assert 0.5 * len(views) < len(kept) < len(views)
    # the mask does not depend on its other views: a reversed list gives the same answers
    assert np.array_equal(cell.feasible_mask(views[::-1])[::-1], mask)
    from_home = [cell.feasible(views[i]) for i in kept]
    assert all(r.ok for r in from_home), [r.reason for r in from_home if not r.ok]
    # from the configuration of the feasible view half the list away (other turntable
    # angles, other arm poses)
    for k, i in enumerate(kept):
        start = from_home[(k + len(kept) // 2) % len(kept)].config
        result = cell.feasible(views[i], start)
        assert result.ok, (i, result.reason)
        assert cell.within_limits(result.config) and not cell.in_collision(result.config)


def test_camera_below_the_table_top_is_refused(cell):
    """Beside the table, under its top: the view of the object would pass the table, which
    the scanner does not occlude, so feasibility refuses it (see Cell.occluders)."""
    to_object = np.linalg.inv(cell.object_pose_cell(0.0))
    for cell_xyz in ((0.5, 0.68, -0.05), (0.2, -0.65, -0.02)):
        position = (to_object @ np.array([*cell_xyz, 1.0]))[:3]
        z = -position / np.linalg.norm(position)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        result = cell.feasible(CameraPose(position, np.stack([x, np.cross(z, x), z], axis=1)))
        assert not result.ok and result.reason.startswith("camera below the table top"), \
            result.reason
    assert cell.table_top == pytest.approx(0.0)


def test_occluders_are_the_turntable_in_the_object_frame(cell):
    mesh, _ = load_object()
    occluders = cell.occluders()
    assert occluders.is_watertight
    spec = yaml.safe_load(DEFAULT_CELL.read_text())["turntable"]
    low, high = occluders.bounds
    # the plate top is where the object rests, the foot the turntable's height below it
    assert high[2] == pytest.approx(mesh.vertices[:, 2].min(), abs=1e-9)
    assert high[2] - low[2] == pytest.approx(spec["height"], abs=1e-9)
    radial = np.linalg.norm(occluders.vertices[:, :2], axis=1)
    assert radial.max() == pytest.approx(spec["radius"], abs=1e-9)
    # the same body in the object frame at every turntable angle (it turns with the plate)
    for angle in (0.0, 1.0, -2.5):
        in_cell = _transformed(cell.object_pose_cell(angle), occluders.vertices)
        axis = cell.object_pose_cell(0.0)[:2, 3]
        assert np.allclose(np.sort(np.linalg.norm(in_cell[:, :2] - axis, axis=1)),
                           np.sort(radial), atol=1e-9)
        assert in_cell[:, 2].min() == pytest.approx(cell.table_top, abs=1e-9)
    # another object rests elsewhere: its occluders follow it
    assert np.allclose(cell.occluders(mesh).vertices, occluders.vertices)
    small = mesh.copy()
    small.apply_scale(0.5)
    assert cell.occluders(small).bounds[1, 2] == pytest.approx(small.vertices[:, 2].min())


def _transformed(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def test_fingerprint_is_the_same_wherever_the_file_lies(tmp_path, cell):
    """The feasible masks on disk are keyed by what the cell is, not where it was loaded:
    the same file copied elsewhere gives the same fingerprint, another file another."""
    copy = tmp_path / "elsewhere" / "ur5_turntable.yaml"
    copy.parent.mkdir()
    copy.write_text(DEFAULT_CELL.read_text())
    assert Cell.load(copy).fingerprint() == Cell.default().fingerprint() == cell.fingerprint()
    changed = _write(tmp_path, lambda d: d.update(safety_margin=0.02))
    assert Cell.load(changed).fingerprint() != cell.fingerprint()


def _swing(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """Two free configurations whose straight line passes through the turntable."""
    a = cell.home.copy()
    a[:3] = (1.3, -0.7, 1.0)
    b = a.copy()
    b[0] = -1.3
    return a, b


def test_plan_and_time_parameterize_within_limits(cell):
    goal = cell.feasible(spherical_pose(2.5, 1.2, 0.45)).config
    a, b = _swing(cell)
    for start, end in ((cell.home, goal), (a, b)):
        waypoints = plan_path(cell, start, end)
        assert np.allclose(waypoints[0], start) and np.allclose(waypoints[-1], end)
        plan = time_parameterize(cell, waypoints)
        assert plan.times[0] == 0.0 and np.all(np.diff(plan.times) > 0)
        assert plan.joint_names == cell.joint_names
        times = np.linspace(0.0, plan.duration, 1500)
        samples = [plan.sample(t) for t in times]
        positions = np.array([s[0] for s in samples])
        velocities = np.array([s[1] for s in samples])
        dt = np.diff(times)[:, None]
        # Finite differences: velocities and accelerations within the cell's limits.
        assert np.all(np.abs(np.diff(positions, axis=0) / dt) <= cell.max_velocity * 1.001)
        assert np.all(np.abs(velocities) <= cell.max_velocity * (1 + 1e-9))
        assert np.all(np.abs(np.diff(velocities, axis=0) / dt) <= cell.max_acceleration * 1.001)
        assert np.allclose(velocities[[0, -1]], 0.0)
        assert np.allclose(positions[-1], end)
        assert check_states(cell, positions) == []
        assert motion_time(cell, start, end) == pytest.approx(plan.duration)
    assert len(plan_path(cell, a, b)) > 2   # the straight swing hits the turntable


def test_check_states_catches_collisions_and_limits(cell):
    a, b = _swing(cell)
    assert check_states(cell, np.stack([a, b]), max_step=10.0) == []   # endpoints only
    problems = check_states(cell, np.stack([a, b]))
    assert len(problems) == 1 and "segment 0-1" in problems[0] and "turntable" in problems[0]
    over = cell.home.copy()
    over[1] = 0.5   # shoulder_lift above its upper limit 0
    zero = np.zeros(7)   # arm stretched out flat: hits the table and the turntable
    problems = check_states(cell, np.stack([cell.home, over, zero]), max_step=10.0)
    assert any("state 1" in p and "shoulder_lift_joint" in p for p in problems)
    assert any("state 2" in p and "collision" in p and "table" in p for p in problems)


def test_plan_path_refuses_a_colliding_goal(cell):
    with pytest.raises(PathError, match="goal is in collision: .*table"):
        plan_path(cell, cell.home, np.zeros(7))
    outside = cell.home.copy()
    outside[1] = 0.5
    with pytest.raises(PathError, match="shoulder_lift_joint"):
        plan_path(cell, outside, cell.home)


def test_urdf_and_markers(cell):
    text = cell.urdf()
    root = ET.fromstring(text.split("?>", 1)[1])
    links = {e.get("name") for e in root.iter("link")}
    assert {"cell", "table", "turntable", "object", "camera_link",
            "camera_optical_frame", "tool0"} <= links
    model = pin.buildModelFromXML(text)
    assert model.nq == 7 and model.existJointName("turntable_joint")
    data = model.createData()
    q = pin.neutral(model)
    q[[model.joints[model.getJointId(n)].idx_q for n in cell.joint_names]] = cell.home
    pin.framesForwardKinematics(model, data, q)
    optical = data.oMf[model.getFrameId("camera_optical_frame")].homogeneous
    assert np.allclose(optical, cell.camera_pose_cell(cell.home))
    markers = {m["name"]: m for m in cell.markers_spec()}
    assert {"table", "turntable", "camera", "object"} <= set(markers)
    for marker in markers.values():
        assert marker["type"] in ("box", "cylinder", "mesh")
        assert np.asarray(marker["pose"]).shape == (4, 4) and len(marker["scale"]) == 3
    assert markers["object"]["faces"].shape[1] == 3


def test_hand_eye_transform_is_applied(tmp_path):
    xyz, rpy = [0.02, -0.04, 0.09], [0.1, -0.2, 0.3]
    path = _write(tmp_path, lambda d: d["camera"]["hand_eye"].update(xyz=xyz, rpy=rpy))
    custom = Cell.load(path)
    from scipy.spatial.transform import Rotation

    hand_eye = np.eye(4)
    hand_eye[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
    hand_eye[:3, 3] = xyz
    expected = custom.flange_pose_cell(custom.home) @ hand_eye
    assert np.allclose(custom.camera_pose_cell(custom.home), expected, atol=1e-9)


def test_rrt_connect_when_no_retreat_helps(cell, monkeypatch):
    import viewplan_ros.core.motion as motion

    monkeypatch.setattr(motion, "_retreats", lambda *args: [])
    a, b = _swing(cell)
    waypoints = plan_path(cell, a, b)
    assert len(waypoints) > 2 and np.allclose(waypoints[[0, -1]], [a, b])
    assert check_states(cell, waypoints) == []
    monkeypatch.setattr(motion, "RRT_ITERATIONS", 0)
    with pytest.raises(PathError, match="straight line blocked by .*turntable.*RRT-Connect"):
        plan_path(cell, a, b)


def test_bench_cell_prints_figures():
    import json
    import subprocess
    import sys
    from pathlib import Path

    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "bench", "cell", "--views",
                          "12", "--json"], capture_output=True, text=True, timeout=300,
                         cwd=Path(__file__).resolve().parent.parent)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["cell"] == "ur5_turntable" and result["views"] == 12
    assert result["feasibility_median_ms"] > 0 and 0 < result["share_feasible"] <= 1
    assert 0.5 < result["coverage_candidates_reachable"] < 1
    assert result["reached_position_error_max_mm"] < 1.0
