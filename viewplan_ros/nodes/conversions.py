"""numpy <-> ROS messages (no sensor_msgs_py here): clouds, poses, images, camera info."""
from __future__ import annotations

import sys

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header

from ..core.poses import CameraPose, InvalidPoseError
from ..core.sensor import SensorModel

_NUMPY_OF_FIELD = {
    PointField.INT8: np.int8, PointField.UINT8: np.uint8, PointField.INT16: np.int16,
    PointField.UINT16: np.uint16, PointField.INT32: np.int32, PointField.UINT32: np.uint32,
    PointField.FLOAT32: np.float32, PointField.FLOAT64: np.float64,
}


class CloudFormatError(ValueError):
    """A PointCloud2 this package cannot read; the message says what is wrong."""


#: Largest point_step read: a point of a few dozen fields; beyond that it is garbage.
MAX_POINT_STEP = 1024


def cloud_to_msg(points: np.ndarray, header: Header, extra: dict[str, np.ndarray] | None = None
                 ) -> PointCloud2:
    """Unorganised cloud with float32 x, y, z and optional float32 extra fields."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    names = ["x", "y", "z"] + list(extra or {})
    dtype = np.dtype([(name, np.float32) for name in names])
    data = np.empty(len(pts), dtype=dtype)
    data["x"], data["y"], data["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    for name, values in (extra or {}).items():
        data[name] = np.asarray(values, dtype=np.float32).reshape(len(pts))
    msg = PointCloud2()
    msg.header = header
    msg.height, msg.width = 1, len(pts)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate(names)]
    msg.is_bigendian = sys.byteorder == "big"
    msg.point_step = dtype.itemsize
    msg.row_step = dtype.itemsize * len(pts)
    msg.is_dense = True
    msg.data = data.tobytes()
    return msg


#: Field names that only pad a point (PCL's ``_``), never read: they may repeat and overlap.
PADDING_FIELDS = ("", "_")


def msg_to_fields(msg: PointCloud2, required: tuple[str, ...] = ("x", "y", "z"),
                  max_points: int | None = None) -> dict[str, np.ndarray]:
    """Fields of a PointCloud2 as float64 arrays; rows with non-finite x/y/z are dropped.

    Anything malformed raises CloudFormatError naming the problem, also a cloud of more
    than ``max_points`` points (checked before any work, so a huge cloud costs nothing).
    """
    named = [f for f in msg.fields if f.name not in PADDING_FIELDS]
    fields = {f.name: f for f in named}
    if len(fields) != len(named):
        names = [f.name for f in named]
        twice = sorted({name for name in names if names.count(name) > 1})
        raise CloudFormatError(f"PointCloud2 names field(s) {twice} more than once")
    missing = [name for name in required if name not in fields]
    if missing:
        raise CloudFormatError(f"PointCloud2 lacks field(s) {missing}; has {sorted(fields)}")
    count = int(msg.width) * int(msg.height)
    if max_points is not None and count > max_points:
        raise CloudFormatError(f"PointCloud2 has {count} points, more than the {max_points} "
                               f"this input accepts")
    if count == 0 and msg.point_step == 0 and not msg.data:  # empty, layout unset
        return {name: np.zeros(0) for name in fields}
    if not 0 < msg.point_step <= MAX_POINT_STEP:
        raise CloudFormatError(f"PointCloud2 point_step is {msg.point_step}; expected 1 to "
                               f"{MAX_POINT_STEP} bytes")
    if count and msg.row_step != msg.point_step * msg.width:
        raise CloudFormatError(
            f"PointCloud2 row_step {msg.row_step} != point_step {msg.point_step} * width "
            f"{msg.width}")
    if len(msg.data) != count * msg.point_step:
        raise CloudFormatError(
            f"PointCloud2 data has {len(msg.data)} bytes, expected width*height*point_step = "
            f"{count * msg.point_step}")
    order = ">" if msg.is_bigendian else "<"
    formats, offsets, names = [], [], []
    spans: list[tuple[int, int, str]] = []
    for field in fields.values():
        if field.datatype not in _NUMPY_OF_FIELD:
            raise CloudFormatError(f"PointCloud2 field {field.name!r} has unknown datatype "
                                   f"{field.datatype}")
        base = np.dtype(_NUMPY_OF_FIELD[field.datatype]).newbyteorder(order)
        end = field.offset + base.itemsize * max(field.count, 1)
        if end > msg.point_step:
            raise CloudFormatError(f"PointCloud2 field {field.name!r} at offset {field.offset} "
                                   f"does not fit point_step {msg.point_step}")
        for start, stop, other in spans:  # numpy lets fields overlap: x, y, z all at 0
            if field.offset < stop and start < end:
                raise CloudFormatError(
                    f"PointCloud2 fields {other!r} (bytes {start}-{stop - 1}) and "
                    f"{field.name!r} (bytes {field.offset}-{end - 1}) overlap")
        spans.append((field.offset, end, field.name))
        names.append(field.name)
        formats.append(base)
        offsets.append(field.offset)
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                          "itemsize": msg.point_step})
    except (ValueError, TypeError) as exc:  # e.g. a name numpy refuses
        raise CloudFormatError(f"PointCloud2 fields do not form a point layout: {exc}") from exc
    raw = np.frombuffer(bytes(msg.data), dtype=dtype, count=count)
    out = {name: raw[name].astype(np.float64) for name in names}
    xyz = np.stack([out["x"], out["y"], out["z"]], axis=1) if "x" in out else None
    if xyz is not None:
        finite = np.all(np.isfinite(xyz), axis=1)
        if not np.all(finite):
            out = {k: v[finite] for k, v in out.items()}
    return out


def msg_to_points(msg: PointCloud2, max_points: int | None = None) -> np.ndarray:
    fields = msg_to_fields(msg, max_points=max_points)
    return np.stack([fields["x"], fields["y"], fields["z"]], axis=1)


def pose_to_msg(pose: CameraPose) -> Pose:
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = (float(v) for v in pose.position)
    q = pose.quaternion_xyzw()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (
        float(v) for v in q)
    return msg


def msg_to_pose(msg: Pose) -> CameraPose:
    """CameraPose from a Pose; NaN or non-unit quaternions raise InvalidPoseError."""
    p, q = msg.position, msg.orientation
    return CameraPose.from_position_quaternion(np.array([p.x, p.y, p.z]),
                                               np.array([q.x, q.y, q.z, q.w]))


def pose_stamped(pose: CameraPose, header: Header) -> PoseStamped:
    return PoseStamped(header=header, pose=pose_to_msg(pose))


def check_frame(header: Header, expected: str, what: str) -> None:
    if header.frame_id != expected:
        raise InvalidPoseError(f"{what} is in frame {header.frame_id!r}, expected {expected!r}")


def depth_image_msg(depth: np.ndarray, header: Header) -> Image:
    """32FC1 depth in metres, NaN where nothing returns (REP 118)."""
    img = np.ascontiguousarray(depth, dtype=np.float32)
    return Image(header=header, height=img.shape[0], width=img.shape[1], encoding="32FC1",
                 is_bigendian=int(sys.byteorder == "big"), step=4 * img.shape[1],
                 data=img.tobytes())


def mono_image_msg(image: np.ndarray, header: Header) -> Image:
    img = np.ascontiguousarray(image, dtype=np.uint8)
    return Image(header=header, height=img.shape[0], width=img.shape[1], encoding="mono8",
                 is_bigendian=0, step=img.shape[1], data=img.tobytes())


def camera_info_msg(sensor: SensorModel, header: Header) -> CameraInfo:
    k = sensor.intrinsic_matrix
    info = CameraInfo(header=header, height=sensor.height, width=sensor.width,
                      distortion_model="plumb_bob")
    info.d = [0.0] * 5
    info.k = [float(v) for v in k.ravel()]
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.p = [float(k[0, 0]), 0.0, float(k[0, 2]), 0.0, 0.0, float(k[1, 1]), float(k[1, 2]), 0.0,
              0.0, 0.0, 1.0, 0.0]
    return info


def stamp_key(stamp: Time) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)
