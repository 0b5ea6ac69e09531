"""A robot cell: a UR5 on a table, the object on a turntable, a camera on the flange.

One YAML file describes a cell (``config/cells/*.yaml``). From it one combined URDF is written
(a ``cell`` root link, the UR5 of ``example-robot-data`` on its base pose, the table and the
turntable as collision primitives, ``turntable_joint``, an ``object`` link on the plate,
``camera_link`` with the camera body and ``camera_optical_frame`` on ``tool0``); the Pinocchio
model and its collision model are built from exactly that string, so what ``robot_description``
publishes is what the checks use. The object mesh is added as a BVH on the ``object`` link.

Frames: ``cell`` is fixed, table top at z = 0. The planners' ``world`` is the OBJECT frame:
``T_cell_object(angle) = T_cell_plate * Rz(angle) * T_plate_object``, and a view V of the
planners is the camera pose ``T_cell_object(angle) @ V``. A view is a position and an optical
axis; the roll about the axis is left to the IK.

Feasibility of a view: reach (a bound from the link lengths), the camera body itself (a view
whose camera would sit in the table, the turntable or the object at any roll is refused
before any IK), damped least-squares IK (Pinocchio frame Jacobians, 5-DoF task, joints kept
within the limits) from several seeds, then collisions (arm and camera against table,
turntable, object and the arm itself, within a safety margin). With a turntable the angle is
searched on a grid nearest-first and the solution with the least joint motion among a few
feasible ones wins; its free roll is then turned towards the current arm.

Seeds: the current arm (or the neighbouring angle's solution), the nearest entries of a
seed library (random collision-free configurations looking towards the object, built once
per cell with a fixed seed, which also skips angles with nothing near), and as a fallback
home and the file's ``ik.seeds``. A search is deterministic for a view and a start. Where
the search from the current configuration finds nothing, the search from home decides:
that one alone makes ``feasible_mask``, so a view in a mask is feasible from wherever the
robot is, and a mask does not depend on the order of its views.

A camera below the table top is refused (its view of the object would pass the table, which
the scanner does not occlude); the turntable, fixed in the object frame, is the scanner's
occluder (``occluders``).
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml
from scipy.linalg.lapack import dposv
from scipy.spatial.transform import Rotation

from .poses import CameraPose

CELLS_DIR = Path(__file__).resolve().parent.parent / "config" / "cells"
DEFAULT_CELL = CELLS_DIR / "ur5_turntable.yaml"
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")
ARM_LINKS = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
             "wrist_2_link", "wrist_3_link")
TURNTABLE_JOINT = "turntable_joint"
CAMERA_FRAME = "camera_optical_frame"
FLANGE_FRAME = "tool0"
#: Bodies of the cell that do not move with the arm.
ENVIRONMENT = ("table", "turntable", "object")
#: Pairs that touch by construction (the arm's foot on the table, the camera on the flange):
#: never checked.
MOUNTED = (("base_link", "table"), ("shoulder_link", "table"), ("camera_link", "wrist_3_link"))
#: camera_link -> camera_optical_frame (REP 103: body x forward, optical z forward).
_LINK_TO_OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)
#: IK seed library: random configurations kept if the camera is within LIBRARY_RADIUS of the
#: object centre's circle and looks towards it; LIBRARY_SEEDS nearest seed an angle, and an
#: angle whose nearest entry is farther than LIBRARY_GATE (m, axis weighted) is skipped.
LIBRARY_SEED = 0
LIBRARY_SAMPLES = 12000
LIBRARY_RADIUS = 1.1
LIBRARY_AXIS_WEIGHT = 0.2
LIBRARY_SEEDS = 2
#: Metres of task-space distance that one radian of joint motion from the current arm is
#: worth when library seeds are ranked.
LIBRARY_MOTION_WEIGHT = 0.02
LIBRARY_GATE = 0.25
#: Null-space pull of the free roll towards the current arm (per iteration), and the
#: iterations it may go on after the task has converged.
NULL_SPACE_GAIN = 0.5
NULL_SPACE_POLISH = 8
#: Camera rolls sampled, and turntable angles at most, when a failed view is checked for a
#: camera body that collides whatever the arm does.
CAMERA_ROLLS = 12
CAMERA_ANGLES = 4
#: Seeds per turntable angle after the first one, and IK calls per view at most.
SEEDS_PER_ANGLE = 1
MAX_IK_CALLS = 24
#: Angles tried with the fixed seeds when no seed of the first pass worked.
FALLBACK_ANGLES = 2
#: Rounding (rad) a joint may exceed its limit by, as a controller's reported state does.
LIMIT_TOLERANCE = 1e-6
#: Facets of the turntable cylinder that occludes the object in the scanner's scene.
OCCLUDER_SECTIONS = 64


class CellError(ValueError):
    """A cell file that does not load: the message names the file and the field."""


@dataclass(frozen=True)
class Feasibility:
    """Whether a view can be reached, how, and if not, why.

    :param config: full joint vector (arm joints, then the turntable if present).
    :param camera: the camera pose reached in the OBJECT frame (its roll chosen by the IK).
    :param reason: "" if ok, else which step failed ("IK failed ...", "collision: a/b").
    """

    ok: bool
    config: np.ndarray | None
    camera: CameraPose | None
    reason: str
    collisions: tuple[tuple[str, str], ...]
    seconds: float


# --------------------------------------------------------------------------- transforms


def transform(xyz: Sequence[float] = (0.0, 0.0, 0.0),
              rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform from a URDF origin (rpy: fixed axes x, y, z)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", np.asarray(rpy, dtype=np.float64)).as_matrix()
    out[:3, 3] = np.asarray(xyz, dtype=np.float64)
    return out


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def _origin(parent: ET.Element, matrix: np.ndarray) -> None:
    import pinocchio as pin   # its rpy handles pitch = +-pi/2 without a warning

    rpy = pin.rpy.matrixToRpy(np.asarray(matrix[:3, :3]))
    ET.SubElement(parent, "origin", xyz=" ".join(f"{v:.9g}" for v in matrix[:3, 3]),
                  rpy=" ".join(f"{v:.9g}" for v in rpy))


# --------------------------------------------------------------------------- cell files


def _robots_share() -> Path:
    """Folder that holds ``example-robot-data`` (its URDFs use package://example-robot-data)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise CellError("the example-robot-data package is not installed") from exc
    return Path(str(dist.locate_file("cmeel.prefix/share")))


#: Keys a cell file may have: nested dicts are sections, None marks a leaf.
_SCHEMA: dict[str, Any] = {
    "name": None, "capture_time": None, "safety_margin": None,
    "robot": {"urdf": None, "srdf": None, "base": {"xyz": None, "rpy": None}, "joints": None,
              "home": None},
    "table": {"size": None, "xyz": None},
    "turntable": {"base": {"xyz": None, "rpy": None}, "radius": None, "height": None,
                  "joint": {"lower": None, "upper": None, "velocity": None,
                            "acceleration": None, "home": None, "step": None}},
    "object": {"rest": None, "xyz": None},
    "camera": {"hand_eye": {"xyz": None, "rpy": None}, "body": {"size": None, "xyz": None}},
    "ik": {"max_iterations": None, "position_tolerance": None, "angle_tolerance": None,
           "candidates": None, "seeds": None},
}
_JOINT_KEYS = ("lower", "upper", "velocity", "acceleration")


class _Reader:
    """Typed access to a parsed cell file; every error names the file and the field."""

    def __init__(self, data: dict, source: str) -> None:
        self.data = data
        self.source = source

    def fail(self, field: str, why: str) -> CellError:
        return CellError(f"cell file {self.source}: {field}: {why}")

    def check_keys(self, node: Any, schema: dict, prefix: str = "") -> None:
        if not isinstance(node, dict):
            raise self.fail(prefix or "<top>", f"must be a mapping, got {type(node).__name__}")
        for key, value in node.items():
            field = f"{prefix}{key}"
            if key not in schema:
                raise self.fail(field, f"unknown key (allowed: {', '.join(sorted(schema))})")
            if isinstance(schema[key], dict) and value is not None:
                self.check_keys(value, schema[key], field + ".")

    def get(self, field: str, default: Any = ...) -> Any:
        node: Any = self.data
        parts = field.split(".")
        for k, part in enumerate(parts):
            if isinstance(node, dict) and part in node and node[part] is None:
                # 'hand_eye:' left empty became the default (the identity) without a word
                raise self.fail(".".join(parts[:k + 1]),
                                "is empty (null): give a value or leave the key out")
            if not isinstance(node, dict) or node.get(part) is None:
                if default is ...:
                    raise self.fail(field, "missing")
                return default
            node = node[part]
        return node

    def number(self, field: str, default: Any = ..., low: float | None = None,
               high: float | None = None, strict_low: bool = False,
               whole: bool = False) -> float:
        value = self.get(field, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"must be a number, got {value!r}")
        if whole and not float(value).is_integer():  # 1.5 iterations were cut to 1
            raise self.fail(field, f"must be a whole number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(field, f"must be finite, got {value}")
        if low is not None and (value <= low if strict_low else value < low):
            raise self.fail(field, f"must be {'>' if strict_low else '>='} {low}, got {value}")
        if high is not None and value > high:
            raise self.fail(field, f"must be <= {high}, got {value}")
        return value

    def vector(self, field: str, length: int, default: Any = ...,
               positive: bool = False) -> np.ndarray:
        value = self.get(field, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(field, f"must be a list of {length} numbers, got {value!r}")
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise self.fail(field, f"must be a list of {length} numbers, got {value!r}")
        out = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise self.fail(field, f"must be finite, got {value!r}")
        if positive and np.any(out <= 0):
            raise self.fail(field, f"entries must be > 0, got {value!r}")
        return out

    def pose(self, field: str) -> np.ndarray:
        xyz = self.vector(f"{field}.xyz", 3, [0.0, 0.0, 0.0])
        rpy = self.vector(f"{field}.rpy", 3, [0.0, 0.0, 0.0])
        if np.any(np.abs(rpy) > 2 * math.pi + 1e-9):
            raise self.fail(f"{field}.rpy", f"angles must lie in [-2 pi, 2 pi] rad, got {rpy}")
        return transform(xyz, rpy)

    def file(self, field: str, base: Path | None) -> Path:
        value = self.get(field)
        if not isinstance(value, str) or not value:
            raise self.fail(field, f"must be a file path, got {value!r}")
        if value.startswith("package://"):
            path = _robots_share() / value[len("package://"):]
        else:
            path = Path(value).expanduser()
            if not path.is_absolute() and base is not None:
                path = base / path
        if not path.is_file():
            raise self.fail(field, f"file not found: {path}")
        return path


@dataclass(frozen=True)
class _Spec:
    """Everything a cell file says, checked (the model is built from it)."""

    source: str
    name: str
    capture_time: float
    margin: float
    urdf: Path
    srdf: Path | None
    base: np.ndarray
    arm_lower: np.ndarray
    arm_upper: np.ndarray
    arm_velocity: np.ndarray
    arm_acceleration: np.ndarray
    arm_home: np.ndarray
    table_size: np.ndarray
    table_xyz: np.ndarray
    turntable_base: np.ndarray
    turntable_radius: float
    turntable_height: float
    turntable_limits: tuple[float, float, float, float] | None   # lower, upper, vel, acc
    turntable_home: float
    turntable_step: float
    object_rest: bool
    object_xyz: np.ndarray
    hand_eye: np.ndarray
    camera_size: np.ndarray
    camera_xyz: np.ndarray
    ik_iterations: int
    ik_position_tol: float
    ik_angle_tol: float
    ik_candidates: int
    ik_seeds: tuple[np.ndarray, ...]


def _read_spec(data: Any, source: str, base_dir: Path | None) -> _Spec:
    reader = _Reader(data, source)
    reader.check_keys(data, _SCHEMA)
    joints = reader.get("robot.joints")
    if not isinstance(joints, dict):
        raise reader.fail("robot.joints", "must map each UR5 joint to its limits")
    for name in joints:
        if name not in ARM_JOINTS:
            raise reader.fail(f"robot.joints.{name}",
                              f"unknown joint (UR5: {', '.join(ARM_JOINTS)})")
    limits = []
    for name in ARM_JOINTS:
        field = f"robot.joints.{name}"
        entry = reader.get(field)
        if not isinstance(entry, dict):
            raise reader.fail(field, "must be a mapping with lower, upper, velocity, acceleration")
        for key in entry:
            if key not in _JOINT_KEYS:
                raise reader.fail(f"{field}.{key}",
                                  f"unknown key (allowed: {', '.join(_JOINT_KEYS)})")
        lower = reader.number(f"{field}.lower", low=-2 * math.pi - 1e-6)
        upper = reader.number(f"{field}.upper", high=2 * math.pi + 1e-6)
        if not lower < upper:
            raise reader.fail(field, f"lower ({lower}) must be < upper ({upper})")
        limits.append((lower, upper, reader.number(f"{field}.velocity", 1.0, 0.0, strict_low=True),
                       reader.number(f"{field}.acceleration", 2.0, 0.0, strict_low=True)))
    lim = np.array(limits)
    home = reader.vector("robot.home", 6)
    if np.any(home < lim[:, 0]) or np.any(home > lim[:, 1]):
        raise reader.fail("robot.home", f"outside the joint limits: {home.tolist()}")
    turntable_limits, tt_home, step = None, 0.0, math.radians(30.0)
    if reader.get("turntable.joint", None) is not None:
        lower = reader.number("turntable.joint.lower", -math.pi)
        upper = reader.number("turntable.joint.upper", math.pi)
        if not lower < upper:
            raise reader.fail("turntable.joint", f"lower ({lower}) must be < upper ({upper})")
        turntable_limits = (lower, upper,
                            reader.number("turntable.joint.velocity", 1.0, 0.0, strict_low=True),
                            reader.number("turntable.joint.acceleration", 2.0, 0.0,
                                          strict_low=True))
        tt_home = reader.number("turntable.joint.home", 0.0, lower, upper)
        step = reader.number("turntable.joint.step", step, math.radians(1.0), math.pi)
    seeds = reader.get("ik.seeds", [])
    if not isinstance(seeds, list):
        raise reader.fail("ik.seeds", "must be a list of 6-joint configurations")
    seed_arrays = [np.clip(_seed(reader, seeds, i), lim[:, 0], lim[:, 1])
                   for i in range(len(seeds))]
    name = reader.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise reader.fail("name", f"must be a non-empty string, got {name!r}")
    rest = reader.get("object.rest", True)
    if not isinstance(rest, bool):
        raise reader.fail("object.rest", f"must be true or false, got {rest!r}")
    srdf = reader.file("robot.srdf", base_dir) if reader.get("robot.srdf", None) else None
    return _Spec(
        source=source, name=name,
        capture_time=reader.number("capture_time", 1.0, 0.0),
        margin=reader.number("safety_margin", 0.01, 0.0, 0.1),
        urdf=reader.file("robot.urdf", base_dir), srdf=srdf,
        base=reader.pose("robot.base"),
        arm_lower=lim[:, 0], arm_upper=lim[:, 1], arm_velocity=lim[:, 2],
        arm_acceleration=lim[:, 3], arm_home=home,
        table_size=reader.vector("table.size", 3, positive=True),
        table_xyz=reader.vector("table.xyz", 3),
        turntable_base=reader.pose("turntable.base"),
        turntable_radius=reader.number("turntable.radius", low=0.0, strict_low=True),
        turntable_height=reader.number("turntable.height", low=0.0, strict_low=True),
        turntable_limits=turntable_limits, turntable_home=tt_home, turntable_step=step,
        object_rest=rest, object_xyz=reader.vector("object.xyz", 3, [0.0, 0.0, 0.1]),
        hand_eye=reader.pose("camera.hand_eye"),
        camera_size=reader.vector("camera.body.size", 3, positive=True),
        camera_xyz=reader.vector("camera.body.xyz", 3, [0.0, 0.0, 0.0]),
        ik_iterations=int(reader.number("ik.max_iterations", 60, 1, 10000, whole=True)),
        ik_position_tol=reader.number("ik.position_tolerance", 2e-4, 0.0, 0.01, strict_low=True),
        ik_angle_tol=reader.number("ik.angle_tolerance", 2e-3, 0.0, 0.05, strict_low=True),
        ik_candidates=int(reader.number("ik.candidates", 3, 1, 100, whole=True)),
        ik_seeds=tuple(seed_arrays),
    )


def _seed(reader: _Reader, seeds: list, index: int) -> np.ndarray:
    value = seeds[index]
    field = f"ik.seeds[{index}]"
    if (not isinstance(value, (list, tuple)) or len(value) != 6
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
        raise reader.fail(field, f"must be a list of 6 joint angles, got {value!r}")
    out = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise reader.fail(field, f"must be finite, got {value!r}")
    return out


# --------------------------------------------------------------------------- URDF


def _srdf_disabled(spec: _Spec) -> set[frozenset[str]]:
    """Link pairs the SRDF disables (they touch in every configuration)."""
    if spec.srdf is None:
        return set()
    try:
        root = ET.parse(spec.srdf).getroot()
    except ET.ParseError as exc:
        raise CellError(f"cell file {spec.source}: robot.srdf: {spec.srdf} does not parse: "
                        f"{exc}") from exc
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


def _combined_urdf(spec: _Spec, object_xyz: np.ndarray) -> str:
    """The cell's URDF: the UR5 file re-rooted on ``cell`` plus the cell's own links."""
    try:
        robot = ET.parse(spec.urdf).getroot()
    except ET.ParseError as exc:
        raise CellError(f"cell file {spec.source}: robot.urdf: {spec.urdf} does not parse: "
                        f"{exc}") from exc
    share = _robots_share()
    out = ET.Element("robot", name=spec.name)
    for child in robot:
        if child.tag not in ("link", "joint", "material"):
            continue
        if child.tag == "link" and child.get("name") == "world":
            continue
        parent = child.find("parent")
        if child.tag == "joint" and parent is not None and parent.get("link") == "world":
            continue
        if child.tag == "link" and child.get("name") == "ee_link":
            for collision in child.findall("collision"):
                child.remove(collision)   # a 1 cm marker box at the flange, not a body
        for mesh in child.iter("mesh"):
            filename = mesh.get("filename", "")
            if filename.startswith("package://"):
                mesh.set("filename", "file://" + str(share / filename[len("package://"):]))
        if child.tag == "joint" and child.get("name") in ARM_JOINTS:
            index = ARM_JOINTS.index(child.get("name"))
            limit = child.find("limit")
            if limit is not None:
                limit.set("lower", f"{spec.arm_lower[index]:.9g}")
                limit.set("upper", f"{spec.arm_upper[index]:.9g}")
                limit.set("velocity", f"{spec.arm_velocity[index]:.9g}")
        out.append(child)
    names = {e.get("name") for e in out.iter("link")}
    missing = [n for n in (*ARM_LINKS, FLANGE_FRAME) if n not in names]
    if missing:
        raise CellError(f"cell file {spec.source}: robot.urdf: {spec.urdf} lacks the UR5 links "
                        f"{missing}")

    def link(name: str, shape: str | None = None, size: Sequence[float] = (),
             origin: np.ndarray | None = None) -> None:
        element = ET.SubElement(out, "link", name=name)
        if shape is None:
            return
        for tag in ("visual", "collision"):
            body = ET.SubElement(element, tag)
            _origin(body, np.eye(4) if origin is None else origin)
            geometry = ET.SubElement(body, "geometry")
            if shape == "box":
                ET.SubElement(geometry, "box", size=" ".join(f"{v:.9g}" for v in size))
            else:
                ET.SubElement(geometry, "cylinder", radius=f"{size[0]:.9g}",
                              length=f"{size[1]:.9g}")

    def joint(name: str, parent: str, child: str, matrix: np.ndarray,
              limits: tuple[float, float, float, float] | None = None) -> None:
        element = ET.SubElement(out, "joint", name=name,
                                type="fixed" if limits is None else "revolute")
        _origin(element, matrix)
        ET.SubElement(element, "parent", link=parent)
        ET.SubElement(element, "child", link=child)
        if limits is not None:
            ET.SubElement(element, "axis", xyz="0 0 1")
            ET.SubElement(element, "limit", lower=f"{limits[0]:.9g}", upper=f"{limits[1]:.9g}",
                          velocity=f"{limits[2]:.9g}", effort="100")

    link("cell")
    joint("cell_base_joint", "cell", "base_link", spec.base)
    link("table", "box", spec.table_size)
    joint("cell_table_joint", "cell", "table", transform(spec.table_xyz))
    h = spec.turntable_height
    link("turntable", "cylinder", (spec.turntable_radius, h), transform((0.0, 0.0, h / 2)))
    joint("cell_turntable_joint", "cell", "turntable", spec.turntable_base)
    link("turntable_plate")
    joint(TURNTABLE_JOINT if spec.turntable_limits else "turntable_plate_joint", "turntable",
          "turntable_plate", transform((0.0, 0.0, h)), spec.turntable_limits)
    link("object")
    joint("object_joint", "turntable_plate", "object", transform(object_xyz))
    optical_in_link = transform(rpy=_LINK_TO_OPTICAL_RPY)
    camera_link = spec.hand_eye @ np.linalg.inv(optical_in_link)
    body = optical_in_link @ transform(spec.camera_xyz)
    body_size = np.abs(optical_in_link[:3, :3] @ spec.camera_size)
    body[:3, :3] = np.eye(3)
    link("camera_link", "box", body_size, body)
    joint("camera_joint", FLANGE_FRAME, "camera_link", camera_link)
    link(CAMERA_FRAME)
    joint("camera_optical_joint", "camera_link", CAMERA_FRAME, optical_in_link)
    ET.indent(out)
    return '<?xml version="1.0"?>\n' + ET.tostring(out, encoding="unicode") + "\n"


def _object_offset(spec: _Spec, mesh: Any = None) -> np.ndarray:
    """The object frame's origin above the plate centre: with ``object.rest`` and a mesh,
    the height that puts the mesh's lowest vertex on the plate."""
    object_xyz = spec.object_xyz.copy()
    if mesh is not None and spec.object_rest:
        object_xyz[2] = -float(np.min(np.asarray(mesh.vertices)[:, 2]))
    return object_xyz


# --------------------------------------------------------------------------- the cell


class Cell:
    """A loaded cell: model, collision model, limits; feasibility and collision checks.

    Not thread-safe (one Pinocchio data for all checks): give each thread its own copy
    (``with_object`` makes one).
    """

    def __init__(self, spec: _Spec, path: Path | None, mesh: Any = None,
                 library: list | None = None) -> None:
        import pinocchio as pin

        self._pin = pin
        self._spec = spec
        self.path = path
        self.name = spec.name
        self.has_turntable = spec.turntable_limits is not None
        self.capture_time = spec.capture_time
        self.safety_margin = spec.margin
        self._mesh = mesh
        object_xyz = _object_offset(spec, mesh)
        self._object_xyz = object_xyz
        self._urdf = _combined_urdf(spec, object_xyz)
        try:
            self.model = pin.buildModelFromXML(self._urdf)
            self.geometry = pin.buildGeomFromUrdfString(self.model, self._urdf, pin.COLLISION,
                                                        None, [str(_robots_share())])
        except (RuntimeError, ValueError) as exc:
            raise CellError(f"cell file {spec.source}: pinocchio cannot build the model: "
                            f"{exc}") from exc
        self.data = self.model.createData()
        tt = (TURNTABLE_JOINT,) if self.has_turntable else ()
        self.joint_names = ARM_JOINTS + tt
        self._q_index = np.array([self.model.joints[self.model.getJointId(n)].idx_q
                                  for n in self.joint_names])
        self._arm_index = self._q_index[:6]
        self._camera_id = self.model.getFrameId(CAMERA_FRAME)
        self._flange_id = self.model.getFrameId(FLANGE_FRAME)
        self._object_id = self.model.getFrameId("object")
        tt_limits = spec.turntable_limits
        self.lower = np.concatenate([spec.arm_lower, [tt_limits[0]] if tt_limits else []])
        self.upper = np.concatenate([spec.arm_upper, [tt_limits[1]] if tt_limits else []])
        self.max_velocity = np.concatenate([spec.arm_velocity, [tt_limits[2]] if tt_limits else []])
        self.max_acceleration = np.concatenate([spec.arm_acceleration,
                                                [tt_limits[3]] if tt_limits else []])
        self.home = np.concatenate([spec.arm_home, [spec.turntable_home] if tt_limits else []])
        self.motion_weights = np.ones(len(self.joint_names))
        self._add_object()
        self._body_of = [self._body_name(g) for g in self.geometry.geometryObjects]
        self._set_pairs(spec)
        self.geometry_data = self.geometry.createData()
        for request in self.geometry_data.collisionRequests:
            request.security_margin = spec.margin
            request.enable_contact = False
        self._pair_bodies = [(self._body_of[p.first], self._body_of[p.second])
                             for p in self.geometry.collisionPairs]
        # Fixed part of T_cell_object(angle) = T_cell_plate * Rz(angle) * T_plate_object.
        self._cell_plate = spec.turntable_base @ transform((0.0, 0.0, spec.turntable_height))
        self._plate_object = transform(object_xyz)
        self._reach = self._reach_bound()
        camera = next(k for k, n in enumerate(self._body_of) if n == "camera_link")
        optical = self.model.frames[self._camera_id].placement   # in the camera's joint
        geom = self.geometry.geometryObjects[camera]
        self._camera_geometry = (geom.geometry, (optical.inverse() * geom.placement).homogeneous)
        self._environment = [(k, n) for k, n in enumerate(self._body_of) if n in ENVIRONMENT]
        self._q_work = pin.neutral(self.model)
        #: IK iterations run so far (a work count for benchmarks, independent of the load).
        self.ik_iterations = 0
        # One seed library for a cell and its with_object copies (it ignores the object).
        self._library: list = library if library is not None else [None]

    # ----------------------------------------------------------------- loading

    @classmethod
    def load(cls, path: str | Path) -> "Cell":
        """Load a cell file; a file that does not load raises CellError naming the field."""
        path = Path(path)
        if not path.is_file():
            raise CellError(f"cell file not found: {path}")
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except UnicodeDecodeError as exc:
            raise CellError(f"cell file {path} is not a cell YAML (not UTF-8 text: {exc.reason} "
                            f"at byte {exc.start})") from exc
        except OSError as exc:
            raise CellError(f"cell file {path} cannot be read: {exc.strerror or exc}") from exc
        except yaml.YAMLError as exc:
            raise CellError(f"cell file {path} is not valid YAML: {exc}") from exc
        return cls(_read_spec(data, str(path), path.parent), path)

    @classmethod
    def default(cls) -> "Cell":
        """The bundled default cell (UR5, table, turntable)."""
        return cls.load(DEFAULT_CELL)

    def with_object(self, mesh: Any) -> "Cell":
        """A copy of this cell with ``mesh`` (object frame, as the planners use it) as the
        object's collision body; with ``object.rest`` it rests on the plate."""
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        if verts.ndim != 2 or len(verts) < 3 or not np.all(np.isfinite(verts)):
            raise CellError("the object mesh needs finite vertices")
        return Cell(self._spec, self.path, mesh, self._library)

    def urdf(self) -> str:
        """The combined URDF the model is built from (published on robot_description)."""
        return self._urdf

    def fingerprint(self) -> str:
        """Content hash of what the cell is (not where its files lie): the cell file's text
        and the contents of the robot URDF and SRDF it names. The combined URDF holds
        absolute file:// paths, so it would differ from machine to machine; this does not.
        The object mesh is not part of it (``with_object`` copies share it)."""
        digest = hashlib.sha256()
        if self.path is not None and Path(self.path).is_file():
            digest.update(Path(self.path).read_bytes())
        else:   # a cell built from a spec in memory: its URDF, paths made relative
            digest.update(self._urdf.replace(str(_robots_share()), "<share>").encode())
        for path in (self._spec.urdf, self._spec.srdf):
            digest.update(b"\0" if path is None else Path(path).read_bytes())
        return digest.hexdigest()

    @property
    def table_top(self) -> float:
        """Height of the table top in the cell frame (0 for the shipped cells)."""
        return float(self._spec.table_xyz[2] + self._spec.table_size[2] / 2)

    def occluders(self, mesh: Any = None, sections: int = OCCLUDER_SECTIONS) -> Any:
        """The fixed bodies that can hide the object from the camera, as one trimesh in the
        OBJECT frame (the planners' world), for the scanner's scene.

        That is the turntable (foot to plate top, the fixture without a turntable joint):
        its cylinder is symmetric about the axis the plate turns the object about, so it is
        the same body in the object frame at every turntable angle, and a scene (and the
        visibility caches built in it) holds for the whole inspection. The table needs no
        occluder: it lies below its top (z <= ``table_top``), the object rests above it,
        and feasibility refuses any camera below it (``feasible``), so the segment from the
        camera to any object point stays above the table's plane (a half-space is convex).
        The arm is not an occluder either: the camera looks away from the flange.

        :param mesh: the object, for where it rests on the plate (default: this cell's
            object, or the file's ``object.xyz`` without one).
        :param sections: facets of the cylinder (64: within 0.2 mm of the 0.15 m plate).
        """
        import trimesh

        spec = self._spec
        offset = self._object_xyz if mesh is None else _object_offset(spec, mesh)
        object_cell = self._cell_plate @ transform(offset)
        h = spec.turntable_height
        body = trimesh.creation.cylinder(radius=spec.turntable_radius, height=h,
                                         sections=int(sections))
        body.apply_transform(np.linalg.inv(object_cell) @ spec.turntable_base
                             @ transform((0.0, 0.0, h / 2)))
        return body

    # ----------------------------------------------------------------- model parts

    def _body_name(self, geom: Any) -> str:
        return self.model.frames[geom.parentFrame].name

    def _add_object(self) -> None:
        if self._mesh is None:
            return
        import coal

        pin = self._pin
        bvh = coal.BVHModelOBBRSS()
        verts = np.asarray(self._mesh.vertices, dtype=np.float64)
        faces = np.asarray(self._mesh.faces, dtype=np.int64)
        bvh.beginModel(len(faces), len(verts))
        bvh.addVertices(verts)
        bvh.addTriangles(faces)
        bvh.endModel()
        frame = self.model.frames[self._object_id]
        geom = pin.GeometryObject("object_0", frame.parentJoint, self._object_id,
                                  frame.placement, bvh)
        self.geometry.addGeometryObject(geom)

    def _set_pairs(self, spec: _Spec) -> None:
        """Arm + camera vs environment, arm self-collision between non-adjacent links
        (minus the SRDF's disabled pairs), camera vs the links it is not mounted on."""
        pin = self._pin
        disabled = _srdf_disabled(spec) | {frozenset(p) for p in MOUNTED}
        for a in ARM_LINKS[:-1]:   # links joined by a joint never count
            b = ARM_LINKS[ARM_LINKS.index(a) + 1]
            disabled.add(frozenset((a, b)))
        moving = (*ARM_LINKS, "camera_link")
        for i, gi in enumerate(self._body_of):
            for j, gj in enumerate(self._body_of):
                if j <= i or gi == gj or frozenset((gi, gj)) in disabled:
                    continue
                env_pair = (gi in ENVIRONMENT) != (gj in ENVIRONMENT)
                arm_pair = gi in moving and gj in moving
                if (env_pair and (gi in moving or gj in moving)) or arm_pair:
                    self.geometry.addCollisionPair(pin.CollisionPair(i, j))

    def _reach_bound(self) -> float:
        """An upper bound on the distance from the shoulder joint to the camera: farther
        targets are out of reach without running the IK."""
        pin = self._pin
        q = pin.neutral(self.model)
        pin.framesForwardKinematics(self.model, self.data, q)
        chain = [self.data.oMi[self.model.getJointId(n)].translation for n in ARM_JOINTS[1:]]
        chain.append(self.data.oMf[self._camera_id].translation)
        shoulder = self.data.oMi[self.model.getJointId(ARM_JOINTS[1])].translation
        self._shoulder = np.array(shoulder)
        return float(sum(np.linalg.norm(b - a) for a, b in zip(chain[:-1], chain[1:]))) + 1e-3

    # ----------------------------------------------------------------- kinematics

    def _q(self, config: np.ndarray) -> np.ndarray:
        config = np.asarray(config, dtype=np.float64).reshape(-1)
        if config.shape != (len(self.joint_names),):
            raise ValueError(f"config needs {len(self.joint_names)} joints "
                             f"({', '.join(self.joint_names)}), got {config.shape[0]}")
        q = self._pin.neutral(self.model)
        q[self._q_index] = config
        return q

    def _frame(self, config: np.ndarray, frame_id: int) -> np.ndarray:
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self._q(config))
        return pin.updateFramePlacement(self.model, self.data, frame_id).homogeneous

    def object_pose_cell(self, angle: float = 0.0) -> np.ndarray:
        """T_cell_object at a turntable angle (4x4): where the planners' frame sits."""
        return self._cell_plate @ rot_z(angle) @ self._plate_object

    def turntable_angle(self, config: np.ndarray) -> float:
        return float(np.asarray(config)[6]) if self.has_turntable else 0.0

    def camera_pose_cell(self, config: np.ndarray) -> np.ndarray:
        """Camera optical frame in the cell frame (4x4)."""
        return self._frame(config, self._camera_id)

    def flange_pose_cell(self, config: np.ndarray) -> np.ndarray:
        """tool0 in the cell frame (4x4)."""
        return self._frame(config, self._flange_id)

    def camera_pose(self, config: np.ndarray) -> CameraPose:
        """Camera pose in the OBJECT frame (the planners' world) at a configuration."""
        cell = self.camera_pose_cell(config)
        obj = np.linalg.inv(self.object_pose_cell(self.turntable_angle(config))) @ cell
        rotation = obj[:3, :3]
        u, _, vt = np.linalg.svd(rotation)   # re-orthonormalise against rounding
        return CameraPose(obj[:3, 3], u @ vt)

    def within_limits(self, config: np.ndarray) -> bool:
        """All joints finite and within their limits (LIMIT_TOLERANCE rad of rounding)."""
        config = np.asarray(config, dtype=np.float64).reshape(-1)
        return bool(config.shape == self.lower.shape and np.all(np.isfinite(config))
                    and np.all(config >= self.lower - LIMIT_TOLERANCE)
                    and np.all(config <= self.upper + LIMIT_TOLERANCE))

    def limit_violations(self, config: np.ndarray) -> list[str]:
        """The joints outside their limits, with value and range (for messages)."""
        config = np.asarray(config, dtype=np.float64).reshape(-1)
        return [f"{n} {v:.3f} not in [{lo:.3f}, {hi:.3f}]" for n, v, lo, hi in
                zip(self.joint_names, config, self.lower, self.upper)
                if not (lo - LIMIT_TOLERANCE <= v <= hi + LIMIT_TOLERANCE)]

    # ----------------------------------------------------------------- collisions

    def in_collision(self, config: np.ndarray) -> bool:
        """True if any checked pair is closer than the safety margin (stops at the first)."""
        pin = self._pin
        return bool(pin.computeCollisions(self.model, self.data, self.geometry,
                                          self.geometry_data, self._q(config), True))

    def collisions(self, config: np.ndarray) -> list[tuple[str, str]]:
        """Every colliding body pair (within the safety margin); [] if free."""
        pin = self._pin
        if not pin.computeCollisions(self.model, self.data, self.geometry, self.geometry_data,
                                     self._q(config), False):
            return []
        out = []
        for k, result in enumerate(self.geometry_data.collisionResults):
            if result.isCollision() and self._pair_bodies[k] not in out:
                out.append(self._pair_bodies[k])
        return out

    # ----------------------------------------------------------------- IK

    def _ik(self, target_p: np.ndarray, target_z: np.ndarray, seed_arm: np.ndarray,
            angle: float, preferred: np.ndarray | None = None
            ) -> tuple[np.ndarray, float, float]:
        """Damped least squares on the 5-DoF task (camera position + optical axis), joints
        clamped to the limits; the free roll (the task's null space) is pulled towards
        ``preferred`` (least motion). Returns (arm config, position error, axis error) of the
        best iterate."""
        pin = self._pin
        model, data, fid = self.model, self.data, self._camera_id
        spec = self._spec
        tol_p, tol_a = spec.ik_position_tol, spec.ik_angle_tol
        tx, ty, tz = (float(v) for v in target_z)
        q = self._q_work
        if self.has_turntable:
            q[self._q_index[6]] = angle
        arm = self._arm_index
        lo, hi = spec.arm_lower, spec.arm_upper
        q_arm = np.clip(seed_arm, lo, hi)
        rhs = np.empty((5, 7))   # [task error | task Jacobian]
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        best = (q_arm, math.inf, math.inf)
        best_score = previous = math.inf
        polish = 0
        for it in range(spec.ik_iterations):
            q[arm] = q_arm
            pin.computeJointJacobians(model, data, q)
            placement = pin.updateFramePlacement(model, data, fid)
            rot = placement.rotation
            e_p = target_p - placement.translation
            zx, zy, zz = rot[0, 2], rot[1, 2], rot[2, 2]
            ox, oy, oz = zy * tz - zz * ty, zz * tx - zx * tz, zx * ty - zy * tx   # z x z_t
            sin = math.sqrt(ox * ox + oy * oy + oz * oz)
            cos = zx * tx + zy * ty + zz * tz
            e_pos = math.sqrt(float(e_p @ e_p))
            e_ang = math.atan2(sin, cos)
            score = e_pos + 0.1 * e_ang
            converged = e_pos < tol_p and e_ang < tol_a
            if converged:   # from now on only converged iterates (the polished roll) count
                best, best_score = (q_arm, e_pos, e_ang), -1.0
            elif score < best_score:
                best, best_score = (q_arm, e_pos, e_ang), score
            if converged:
                polish += 1
                if preferred is None or polish > NULL_SPACE_POLISH:
                    break
            elif it >= 6 and score > 0.9 * previous and score > 0.01:
                break   # stalled (a limit, a singularity or out of reach)
            previous = min(previous, score)
            if cos < 0.0:   # more than 90 degrees off: turn at full rate
                if sin > 1e-9:
                    ox, oy, oz = ox / sin, oy / sin, oz / sin
                else:
                    ox, oy, oz = rot[0, 0], rot[1, 0], rot[2, 0]
            jac = pin.getFrameJacobian(model, data, fid, frame)[:, arm]
            axes = rot[:, :2].T
            task = rhs[:, 1:]
            task[:3] = jac[:3]
            task[3:] = axes @ jac[3:]
            rhs[:3, 0] = e_p
            rhs[3, 0] = axes[0, 0] * ox + axes[0, 1] * oy + axes[0, 2] * oz
            rhs[4, 0] = axes[1, 0] * ox + axes[1, 1] * oy + axes[1, 2] * oz
            normal = task @ task.T
            normal.flat[::6] += 1e-5 + 0.02 * (e_pos * e_pos + e_ang * e_ang)
            if preferred is None or not converged:
                _, x, info = dposv(normal, rhs[:, 0])
                if info != 0:
                    break
                dq = task.T @ x
            else:
                _, x, info = dposv(normal, rhs)
                if info != 0:
                    break
                pull = NULL_SPACE_GAIN * (preferred - q_arm)
                dq = task.T @ x[:, 0] + pull - task.T @ (x[:, 1:] @ pull)
                if converged and float(np.max(np.abs(dq))) < 1e-3:
                    break
            step = float(np.max(np.abs(dq)))
            if step > 0.5:
                dq *= 0.5 / step
            q_arm = np.minimum(np.maximum(q_arm + dq, lo), hi)
        self.ik_iterations += it + 1
        return best

    def _polish(self, config: np.ndarray, target_p: np.ndarray, target_z: np.ndarray,
                current: np.ndarray) -> np.ndarray:
        """Turn the free roll of a solution towards the current arm (less motion); the
        polished one is kept if it still reaches the view, within limits, collision-free."""
        angle = self.turntable_angle(config)
        q_arm, e_pos, e_ang = self._ik(target_p, target_z, config[:6], angle, current[:6])
        if not self._converged(e_pos, e_ang):
            return config
        polished = np.concatenate([q_arm, config[6:]])
        if (self._cost(polished, current) >= self._cost(config, current)
                or not self.within_limits(polished) or self.in_collision(polished)):
            return config
        return polished

    def _converged(self, e_pos: float, e_ang: float) -> bool:
        return e_pos < self._spec.ik_position_tol and e_ang < self._spec.ik_angle_tol

    # ----------------------------------------------------------------- seed library

    def _seed_library(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Collision-free arm configurations with the camera near the object and looking
        towards it (positions, optical axes, configs; cell frame, turntable angle 0): the
        nearest ones in task space seed the IK, and an angle with none near is skipped.
        Built on first use, the same for every copy of the cell whatever its object."""
        if self._library[0] is not None:
            return self._library[0]
        pin = self._pin
        rng = np.random.default_rng(LIBRARY_SEED)
        lo = np.maximum(self._spec.arm_lower, -math.pi)
        hi = np.minimum(self._spec.arm_upper, math.pi)
        centre = (self._cell_plate @ transform(self._spec.object_xyz))[:3, 3]
        axis = self._cell_plate[:3, 2]
        radius = float(np.linalg.norm((centre - self._cell_plate[:3, 3]) -
                                      np.dot(centre - self._cell_plate[:3, 3], axis) * axis))
        without_object = self.geometry.createData()
        for k, pair in enumerate(self._pair_bodies):
            without_object.collisionRequests[k].security_margin = self._spec.margin
            if "object" in pair:
                without_object.deactivateCollisionPair(k)
        positions, axes, configs = [], [], []
        q = pin.neutral(self.model)
        for _ in range(LIBRARY_SAMPLES):
            arm = rng.uniform(lo, hi)
            q[self._arm_index] = arm
            pin.forwardKinematics(self.model, self.data, q)
            placement = pin.updateFramePlacement(self.model, self.data, self._camera_id)
            p = placement.translation
            z = placement.rotation[:, 2]
            to_centre = centre - p
            distance = float(np.linalg.norm(to_centre))
            # The turntable carries views round its axis: what counts is the distance from
            # the circle the object centre sweeps (a point, for a centred object).
            if distance > LIBRARY_RADIUS + radius or distance < 0.05:
                continue
            if float(np.dot(z, to_centre)) < 0.3 * distance:
                continue   # looking away from the object
            if pin.computeCollisions(self.model, self.data, self.geometry, without_object, q,
                                     True):
                continue
            positions.append(np.array(p))
            axes.append(np.array(z))
            configs.append(arm)
        self._library[0] = (np.array(positions).reshape(-1, 3), np.array(axes).reshape(-1, 3),
                            np.array(configs).reshape(-1, 6))
        return self._library[0]

    # ----------------------------------------------------------------- feasibility

    def _angles(self, current_angle: float) -> tuple[np.ndarray, np.ndarray]:
        """Turntable angles to try, nearest to the current one first, and which of them are
        the grid's: the grid is the same from every start (a current angle within 1e-6 of a
        grid angle is taken as that one), so what is refused on it holds from every start."""
        if not self.has_turntable:
            return np.zeros(1), np.ones(1, dtype=bool)
        lo, hi = self.lower[6], self.upper[6]
        step = self._spec.turntable_step
        grid = np.arange(math.ceil(lo / step - 1e-6), math.floor(hi / step + 1e-6) + 1) * step
        grid = np.clip(grid, lo, hi)
        on_grid = np.ones(len(grid), dtype=bool)
        if np.min(np.abs(grid - current_angle)) > 1e-6:
            grid = np.concatenate([[current_angle], grid])
            on_grid = np.concatenate([[False], on_grid])
        order = np.argsort(np.abs(grid - current_angle), kind="stable")
        return grid[order], on_grid[order]

    def _cost(self, config: np.ndarray, current: np.ndarray) -> float:
        return float(np.sum(self.motion_weights * np.abs(config - current)))

    def _current(self, current: np.ndarray | None) -> np.ndarray:
        if current is None:
            return self.home.copy()
        current = np.asarray(current, dtype=np.float64).reshape(-1)
        if current.shape != self.home.shape or not np.all(np.isfinite(current)):
            raise ValueError(f"current config needs {len(self.joint_names)} finite joint values")
        return np.clip(current, self.lower, self.upper)

    def feasible(self, view: CameraPose, current: np.ndarray | None = None) -> Feasibility:
        """Reach ``view`` (OBJECT frame) from ``current`` (default home): a joint config and
        turntable angle with the least joint motion among a few feasible ones, or why not.

        The search from ``current`` (its arm and turntable angle seed the IK, nearest angles
        first) is numerical and may miss a view that a search from elsewhere finds; where
        it finds nothing, the search ``feasible_mask`` runs (from home, independent of
        ``current``) decides, so every view in a mask is feasible from any configuration.
        """
        current = self._current(current)
        result, settled = self._search(view, current, best_of=self._spec.ik_candidates)
        if result.ok or settled or np.array_equal(current, self.home):
            return result
        canonical, _ = self._search(view, self.home, best_of=1, polish_to=current)
        seconds = result.seconds + canonical.seconds
        return replace(canonical if canonical.ok else result, seconds=seconds)

    def feasible_mask(self, views: Sequence[CameraPose]) -> np.ndarray:
        """Which of many views (cache candidates) are feasible: each by the search from home
        alone, the one ``feasible`` falls back on, so the answer of a view depends neither
        on the other views nor on where the robot is."""
        return np.array([self._search(view, self.home, best_of=1)[0].ok for view in views],
                        dtype=bool)

    def _camera_blocked(self, target: np.ndarray, angle: float) -> tuple[str, ...]:
        """The fixed bodies the camera body hits at a target pose (cell frame) whatever its
        roll (CAMERA_ROLLS sampled): no arm configuration can take such a view."""
        import coal

        pin = self._pin
        q = self._q_work
        if self.has_turntable:
            q[self._q_index[6]] = angle
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data, q)
        camera, body = self._camera_geometry
        request = coal.CollisionRequest()
        request.security_margin = self._spec.margin
        hits: dict[str, int] = {}
        for roll in np.linspace(0.0, 2 * math.pi, CAMERA_ROLLS, endpoint=False):
            pose = pin.SE3(target @ rot_z(roll) @ body)
            hit = False
            for k, name in self._environment:
                result = coal.CollisionResult()
                if coal.collide(camera, pose, self.geometry.geometryObjects[k].geometry,
                                self.geometry_data.oMg[k], request, result):
                    hits[name] = hits.get(name, 0) + 1
                    hit = True
            if not hit:
                return ()
        return tuple(sorted(hits, key=lambda n: -hits[n]))

    def _search(self, view: CameraPose, current: np.ndarray, best_of: int,
                polish_to: np.ndarray | None = None) -> tuple[Feasibility, bool]:
        """The IK search from ``current`` (seeds, angle order, least motion), stopping after
        ``best_of`` feasible angles; the winner's free roll is turned towards ``polish_to``
        (default ``current``). Deterministic: the same view and start give the same answer.
        Also whether a refusal is settled: found before any IK, on the grid angles alone
        (out of reach, the camera body blocked, below the table top), it holds from every
        start."""
        start = time.perf_counter()
        view_m = view.matrix()
        current_angle = self.turntable_angle(current)
        angles, on_grid = self._angles(current_angle)
        targets = np.array([self.object_pose_cell(a) @ view_m for a in angles])
        positions, axes = targets[:, :3, 3], targets[:, :3, 2]
        lib_p, lib_z, lib_q = self._seed_library()
        # Task-space distance of every angle's target to every library entry (squared,
        # LIBRARY_AXIS_WEIGHT metres per radian of axis error, small-angle form).
        d2 = (np.sum(positions ** 2, axis=1)[:, None] - 2 * positions @ lib_p.T
              + np.sum(lib_p ** 2, axis=1)[None, :]
              + LIBRARY_AXIS_WEIGHT ** 2 * 2 * (1 - axes @ lib_z.T))
        k = min(LIBRARY_SEEDS, len(lib_q))
        if k:
            # Close in task space first, then close to the current arm (least motion).
            task = np.sqrt(np.maximum(d2, 0.0))
            near = task.min(axis=1)
            motion = np.sum(np.abs(lib_q - current[:6]), axis=1)
            score = task + LIBRARY_MOTION_WEIGHT * motion[None, :]
            nearest = np.argsort(score, axis=1)[:, :k]
        else:
            near, nearest = np.zeros(len(angles)), np.zeros((len(angles), 0), int)
        reach = np.linalg.norm(positions - self._shoulder, axis=1) <= self._reach
        if not np.any(reach):
            where = " at every turntable angle" if self.has_turntable else ""
            return Feasibility(False, None, None, f"IK failed (out of reach{where})", (),
                               time.perf_counter() - start), True
        # A camera body in the table, the turntable or the object at any roll: no arm can
        # take the view (checked at a few grid angles spread over the range, the same ones
        # from every start; cheap when free).
        reachable = np.flatnonzero(reach & on_grid)
        reachable = reachable[np.argsort(angles[reachable], kind="stable")]
        picks = reachable[np.linspace(0, len(reachable) - 1,
                                      min(len(reachable), CAMERA_ANGLES)).round().astype(int)]
        blocked: tuple[str, ...] = ()
        for i in picks:
            blocked = self._camera_blocked(targets[i], float(angles[i]))
            if not blocked:
                break
        if blocked:
            pairs = tuple(("camera_link", b) for b in blocked)
            reason = "collision: " + ", ".join(f"{a}/{b}" for a, b in pairs) + \
                " (the camera body, at any roll)"
            return Feasibility(False, None, None, reason, pairs,
                               time.perf_counter() - start), True
        # A camera below the table top would look at the object past the table, which the
        # scanner does not occlude (see occluders): such views are not taken.
        above = positions[:, 2] >= self.table_top
        if not np.any(reach & above):
            return Feasibility(False, None, None, f"camera below the table top "
                               f"(z = {float(positions[:, 2].max()):.3f} m in the cell)", (),
                               time.perf_counter() - start), True
        reach &= above
        order = [i for i in range(len(angles)) if reach[i] and near[i] <= LIBRARY_GATE]
        if not order:   # nothing close in the library: still try the most promising angles
            order = [i for i in np.argsort(near) if reach[i]][:2]
        best: tuple[float, np.ndarray, int] | None = None
        best_err = (math.inf, math.inf)
        limited: set[str] = set()
        collided: dict[tuple[tuple[str, str], ...], int] = {}
        warm: dict[int, np.ndarray] = {}
        at_limit: list[str] = []   # joints at a limit in the best failed IK iterate
        calls = 0

        def attempt(i: int, seed: np.ndarray) -> bool:
            """IK at angle i from seed, then limits, then collisions; keeps the best."""
            nonlocal best, best_err, calls
            calls += 1
            angle = float(angles[i])
            q_arm, e_pos, e_ang = self._ik(positions[i], axes[i], seed, angle)
            if not self._converged(e_pos, e_ang):
                if e_pos + 0.1 * e_ang < best_err[0] + 0.1 * best_err[1]:
                    best_err = (e_pos, e_ang)
                    at_limit[:] = [n for n, v, lo, hi in zip(
                        ARM_JOINTS, q_arm, self._spec.arm_lower, self._spec.arm_upper)
                        if v <= lo + 1e-6 or v >= hi - 1e-6]
                return False
            warm[int(np.sign(angle - current_angle))] = q_arm
            config = np.concatenate([q_arm, [angle]]) if self.has_turntable else q_arm
            if not self.within_limits(config):
                limited.update(self.limit_violations(config))
                return False
            if self.in_collision(config):
                pairs = tuple(self.collisions(config))
                collided[pairs] = collided.get(pairs, 0) + 1
                return False
            cost = self._cost(config, current)
            if best is None or cost < best[0]:
                best = (cost, config, i)
            return True

        # Pass 1: angles nearest first, seeded by the current arm (or the neighbouring
        # angle's solution) and the library; stop after best_of feasible angles.
        tt_weight = self.motion_weights[-1] if self.has_turntable else 0.0
        found = 0
        for rank, i in enumerate(order):
            angle = float(angles[i])
            if best is not None and abs(angle - current_angle) * tt_weight >= best[0]:
                break   # the turntable alone would move more than the best solution
            if calls >= MAX_IK_CALLS:
                break
            side = int(np.sign(angle - current_angle))
            if rank == 0:
                seeds = [current[:6]]
            else:
                seeds = [warm.get(side, current[:6])]
            seeds += [lib_q[j] for j in nearest[i]]
            for seed in seeds[:len(seeds) if rank == 0 else SEEDS_PER_ANGLE]:
                if attempt(i, seed):
                    found += 1
                    break
            if found >= best_of:
                break
        # Pass 2, only if nothing was found: the fixed seeds at the most promising angles.
        if best is None:
            fixed = [self.home[:6], *self._spec.ik_seeds]
            for i in [i for i in np.argsort(near, kind="stable") if reach[i]][:FALLBACK_ANGLES]:
                if any(attempt(i, seed) for seed in fixed) or calls >= MAX_IK_CALLS:
                    break
        seconds = time.perf_counter() - start
        if best is not None:
            towards = current if polish_to is None else polish_to
            config = self._polish(best[1], positions[best[2]], axes[best[2]], towards)
            seconds = time.perf_counter() - start
            return Feasibility(True, config, self.camera_pose(config), "", (), seconds), False
        if collided:
            pairs = max(collided, key=collided.get)
            reason = "collision: " + ", ".join(f"{a}/{b}" for a, b in pairs)
            return Feasibility(False, None, None, reason, pairs, seconds), False
        if limited:
            return Feasibility(False, None, None, "outside joint limits: " + "; ".join(
                sorted(limited)), (), seconds), False
        limits = f"; at the limit: {', '.join(at_limit)}" if at_limit else ""
        reason = (f"IK failed (best position error {best_err[0]:.3f} m, "
                  f"axis error {math.degrees(best_err[1]):.1f} deg{limits})")
        return Feasibility(False, None, None, reason, (), seconds), False

    # ----------------------------------------------------------------- display

    def markers_spec(self, config: np.ndarray | None = None) -> list[dict]:
        """Shapes of the cell for RViz markers, in the cell frame at ``config`` (default
        home): dicts with name, type ("box", "cylinder", "mesh"), pose (4x4), scale (3,),
        color (rgba); the mesh entry (once an object is given) also has vertices and faces
        in the object frame."""
        config = self.home if config is None else np.asarray(config, dtype=np.float64)
        spec = self._spec
        h = spec.turntable_height
        out = [
            {"name": "table", "type": "box", "pose": transform(spec.table_xyz),
             "scale": spec.table_size.copy(), "color": (0.55, 0.45, 0.35, 1.0)},
            {"name": "turntable", "type": "cylinder",
             "pose": spec.turntable_base @ transform((0.0, 0.0, h / 2)),
             "scale": np.array([2 * spec.turntable_radius, 2 * spec.turntable_radius, h]),
             "color": (0.3, 0.3, 0.35, 1.0)},
        ]
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._q(config))
        for geom in self.geometry.geometryObjects:
            if self._body_name(geom) == "camera_link":
                pose = (self.data.oMf[geom.parentFrame] * geom.placement).homogeneous
                out.append({"name": "camera", "type": "box", "pose": pose,
                            "scale": np.asarray(geom.geometry.halfSide) * 2,
                            "color": (0.2, 0.4, 0.8, 1.0)})
        if self._mesh is not None:
            out.append({"name": "object", "type": "mesh",
                        "pose": self.object_pose_cell(self.turntable_angle(config)),
                        "scale": np.ones(3), "color": (0.8, 0.6, 0.3, 1.0),
                        "vertices": np.asarray(self._mesh.vertices, dtype=np.float64),
                        "faces": np.asarray(self._mesh.faces, dtype=np.int64)})
        return out

    def describe(self) -> dict:
        """JSON-able summary of the cell (for reports and logs)."""
        return {"name": self.name, "path": str(self.path) if self.path else None,
                "joints": list(self.joint_names), "has_turntable": self.has_turntable,
                "lower": self.lower.tolist(), "upper": self.upper.tolist(),
                "max_velocity": self.max_velocity.tolist(),
                "max_acceleration": self.max_acceleration.tolist(),
                "home": self.home.tolist(), "capture_time": self.capture_time,
                "safety_margin": self.safety_margin,
                "object_pose_cell": self.object_pose_cell().tolist()}
