"""Geometry: one watertight mesh per component, the merged motor mesh and probe points.

Geometry is built in metres. The motor axis is +x: the commutator end (brush holder cover)
points to -x, the drive end (pinion) to +x, the solenoid sits on top (+z). Component meshes
are given in the *assembly frame* (x = 0 at the joint of yoke and drive-end housing); the
merged motor mesh is moved so that its bounding-box centre is the origin.
"""
from __future__ import annotations

import math
import warnings
from typing import Callable

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold, OpType

from .parameters import _CAP_RATIO, _HEAD_FLATS, _HEAD_THICK, _MM, _NUT_THICK, _nut_radius, layout
from .relations import check_parameters
from .variants import COMPONENTS, MotorSpec, check_variant

# Mesh build settings (not shape parameters).
_OVERLAP = 1 * _MM          # overlap of mating parts so the union never meets coplanar faces
_YOKE_SECTIONS = 128
_YOKE_RING_STEP = 2.5 * _MM
_ROUND_SEGMENTS = 96


# ---------------------------------------------------------------- geometry helpers

# Builders work in a frame with the motor axis along z and the solenoid towards +y (manifold's
# extrude/revolve axis); _TO_MOTOR maps it to the output frame (axis +x, solenoid +z). It is a
# cyclic permutation, so it keeps triangle orientation.
_TO_MOTOR = np.array([[0.0, 0.0, 1.0, 0.0],
                      [1.0, 0.0, 0.0, 0.0],
                      [0.0, 1.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 1.0]])


def _to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """Manifold in the build frame -> trimesh in the motor frame."""
    mesh = solid.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    out = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    out.apply_transform(_TO_MOTOR)
    return out


def _revolve(profile: list[tuple[float, float]], segments: int = _ROUND_SEGMENTS) -> Manifold:
    """Solid of revolution of a (radius, axial) profile about the build z axis."""
    return CrossSection([profile]).revolve(segments)


def _prism(section: CrossSection, a0: float, a1: float) -> Manifold:
    """Extrude a cross-section between two axial stations."""
    return section.extrude(a1 - a0).translate((0.0, 0.0, a0))


def _polar(radius: float, angle: float) -> tuple[float, float]:
    return radius * math.cos(angle), radius * math.sin(angle)


def _rod(radius: float, at: tuple[float, float], a0: float, a1: float,
         segments: int = 24) -> Manifold:
    """Cylinder parallel to the motor axis."""
    return _prism(CrossSection.circle(radius, segments).translate(at), a0, a1)


def flange_ear_angles(ear_count: int) -> tuple[float, ...]:
    """Ear directions around +x from +y towards +z (rad), kept away from the solenoid."""
    if ear_count == 2:
        return (0.0, math.pi)
    if ear_count == 3:
        return (-math.pi / 2, math.pi / 6, 5 * math.pi / 6)
    raise ValueError(f"flange_ear_count must be 2 or 3, got {ear_count}")


def through_bolt_angles(spread: float) -> tuple[float, float]:
    """Through-bolt directions: symmetric about the underside (-z)."""
    return (-math.pi / 2 - spread / 2, -math.pi / 2 + spread / 2)


# ---------------------------------------------------------------- component builders


def _yoke(p: dict[str, float], dents: tuple[tuple[float, float, float, float], ...]
          ) -> trimesh.Trimesh:
    """Field housing: a finely ringed cylinder so dents can move its vertices."""
    r_y = p["yoke_diameter"] / 2
    a0, a1 = -p["yoke_length"], _OVERLAP
    rings = max(8, int(math.ceil((a1 - a0) / _YOKE_RING_STEP)))
    side = [(r_y, float(a)) for a in np.linspace(a0, a1, rings + 1)]
    mesh = trimesh.creation.revolve([(0.0, a0)] + side + [(0.0, a1)], sections=_YOKE_SECTIONS)
    verts = np.array(mesh.vertices)
    radius = np.hypot(verts[:, 0], verts[:, 1])
    on_side = radius > 0.5 * r_y
    theta = np.arctan2(verts[:, 1], verts[:, 0])
    for x_frac, angle, depth, dent_r in dents:
        centre = a0 + x_frac * p["yoke_length"]
        d_theta = np.angle(np.exp(1j * (theta - angle)))
        dist = np.hypot(verts[:, 2] - centre, r_y * d_theta)
        weight = np.clip(1.0 - (dist / dent_r) ** 2, 0.0, None) ** 2
        shrink = np.where(on_side, depth * weight, 0.0)
        scale = (radius - shrink) / np.where(radius > 0, radius, 1.0)
        verts[:, 0] *= scale
        verts[:, 1] *= scale
        radius = radius - shrink
    mesh = trimesh.Trimesh(vertices=verts, faces=mesh.faces, process=False)
    mesh.apply_transform(_TO_MOTOR)
    return mesh


def _drive_end_housing(p: dict[str, float]) -> trimesh.Trimesh:
    """Drive-end housing body with the nose that carries the pinion."""
    r_dh, r_n = p["drive_housing_diameter"] / 2, p["nose_diameter"] / 2
    l_dh, front = p["drive_housing_length"], p["drive_housing_length"] + p["nose_length"]
    c1, c2 = 1.5 * _MM, 1.0 * _MM
    profile = [(0.0, 0.0), (r_dh - c1, 0.0), (r_dh, c1), (r_dh, l_dh), (r_n, l_dh),
               (r_n, front - c2), (r_n - c2, front), (0.0, front)]
    return _to_trimesh(_revolve(profile, 128))


def _gear_section(tip_r: float, teeth: int) -> CrossSection:
    """Trapezoidal-tooth spur gear outline (module = tip diameter / (teeth + 2))."""
    module = 2 * tip_r / (teeth + 2)
    root_r = tip_r - 2.25 * module
    pitch = 2 * math.pi / teeth
    pts: list[tuple[float, float]] = []
    for k in range(teeth):
        c = k * pitch
        for r, off in ((root_r, -0.5), (root_r, -0.28), (tip_r, -0.13), (tip_r, 0.0),
                       (tip_r, 0.13), (root_r, 0.28)):
            pts.append(_polar(r, c + off * pitch))
    return CrossSection([pts])


def _pinion(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Toothed pinion, sunk 2 mm into the nose it rides on."""
    section = _gear_section(p["pinion_tip_diameter"] / 2, int(p["pinion_teeth"]))
    return _to_trimesh(_prism(section, lay["nose_front"] - 2 * _MM, lay["pinion_front"]))


def _solenoid(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Solenoid can with insulating end cap, on a saddle that joins it to the motor."""
    r_s, h = p["solenoid_diameter"] / 2, lay["solenoid_height"]
    rear, front = lay["solenoid_rear"], lay["solenoid_front"]
    body_rear = rear + p["solenoid_cap_length"]
    c = 1.0 * _MM
    can = _revolve([(0.0, body_rear), (r_s - c, body_rear), (r_s, body_rear + c),
                    (r_s, front - c), (r_s - c, front), (0.0, front)], 64)
    cap = _revolve([(0.0, rear), (_CAP_RATIO * r_s - c, rear), (_CAP_RATIO * r_s, rear + c),
                    (_CAP_RATIO * r_s, body_rear + _OVERLAP), (0.0, body_rear + _OVERLAP)],
                   64)
    solid = (can + cap).translate((0.0, h, 0.0))
    r_y = p["yoke_diameter"] / 2
    body = front - body_rear
    saddle = CrossSection.square((1.2 * r_s, h - 0.5 * r_y)).translate((-0.6 * r_s, 0.5 * r_y))
    solid = solid + _prism(saddle, body_rear + 0.1 * body, front - 0.1 * body)
    return _to_trimesh(solid)


def _terminal_studs(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Two threaded studs with hex nuts standing off the solenoid end cap towards -x."""
    d = p["terminal_stud_diameter"]
    rear, h = lay["solenoid_rear"], lay["solenoid_height"]
    parts = []
    for side in (-1.0, 1.0):
        at = (side * p["terminal_stud_spacing"] / 2, h)
        parts.append(_rod(d / 2, at, lay["stud_tip"], rear + 2 * _MM, 20))
        nut = CrossSection.circle(_nut_radius(d), 6).rotate(30.0).translate(at)
        parts.append(_prism(nut, rear - _NUT_THICK * d, rear + _OVERLAP))
    return _to_trimesh(Manifold.batch_boolean(parts, OpType.Add))


def _commutator_end_cap(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Rear bearing cap with lugs that take the through-bolt heads."""
    r_ec, rear = p["end_cap_diameter"] / 2, lay["end_cap_rear"]
    c = min(0.3 * p["end_cap_length"], 4 * _MM)
    front = lay["yoke_rear"] + _OVERLAP
    solid = _revolve([(0.0, rear), (r_ec - c, rear), (r_ec, rear + c), (r_ec, front),
                      (0.0, front)], 128)
    d_b = p["through_bolt_diameter"]
    for angle in through_bolt_angles(p["through_bolt_spread"]):
        solid = solid + _rod(d_b, _polar(lay["bolt_radius"], angle), lay["lug_rear"], front, 32)
    return _to_trimesh(solid)


def _mounting_flange(p: dict[str, float], lay: dict[str, float],
                     broken: tuple[int, ...]) -> trimesh.Trimesh:
    """Flange plate with bolt ears; a broken ear keeps only a stub with a jagged edge."""
    r_bc = p["flange_bolt_circle_diameter"] / 2
    width, hole_r = p["flange_ear_width"], p["flange_bolt_hole_diameter"] / 2
    section = CrossSection.circle(p["flange_hub_diameter"] / 2, 128)
    holes = []
    for index, angle in enumerate(flange_ear_angles(int(p["flange_ear_count"]))):
        ear = (CrossSection.square((r_bc, width)).translate((0.0, -width / 2))
               + CrossSection.circle(width / 2, 48).translate((r_bc, 0.0)))
        if index in broken:
            # fracture through the bolt hole (the weakest section), zig-zag across the ear
            ts = np.linspace(-width / 2 - _MM, width / 2 + _MM, 7)
            zig = [(r_bc + (0.8 * _MM if i % 2 else -0.8 * _MM), float(t))
                   for i, t in enumerate(ts)]
            keep = CrossSection([[(0.0, ts[0])] + zig + [(0.0, ts[-1])]])
            ear = ear ^ keep
        section = section + ear.rotate(math.degrees(angle))
        holes.append(CrossSection.circle(hole_r, 32).translate(_polar(r_bc, angle)))
    for hole in holes:
        section = section - hole
    return _to_trimesh(_prism(section, lay["flange_rear"], lay["housing_front"] + _OVERLAP))


def _through_bolts(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Two long bolts along the yoke, half sunk in its grooves, hex heads at the rear."""
    d_b = p["through_bolt_diameter"]
    parts = []
    for angle in through_bolt_angles(p["through_bolt_spread"]):
        at = _polar(lay["bolt_radius"], angle)
        parts.append(_rod(d_b / 2, at, lay["lug_rear"] - 0.5 * _HEAD_THICK * d_b,
                          lay["bolt_front"], 24))
        head = CrossSection.circle(0.5 * _HEAD_FLATS * d_b / math.cos(math.pi / 6), 6)
        parts.append(_prism(head.translate(at), lay["bolt_head_rear"], lay["lug_rear"] + 0.5 * _MM))
    return _to_trimesh(Manifold.batch_boolean(parts, OpType.Add))


def _brush_holder_cover(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Round cover over the brush holder / rear bearing on the end cap."""
    r, rear = p["brush_cover_diameter"] / 2, lay["cover_rear"]
    c = 1.5 * _MM
    front = lay["end_cap_rear"] + _OVERLAP
    return _to_trimesh(_revolve([(0.0, rear), (r - c, rear), (r, rear + c), (r, front),
                                 (0.0, front)], 96))


# ---------------------------------------------------------------- public builders


def build_component_meshes(spec: MotorSpec) -> dict[str, trimesh.Trimesh]:
    """Watertight mesh per present component, in the assembly frame (see module doc)."""
    p = spec.parameters
    check_parameters(p)
    check_variant(spec.variant, p)
    lay = layout(p)
    builders: dict[str, Callable[[], trimesh.Trimesh]] = {
        "yoke": lambda: _yoke(p, spec.variant.dents),
        "drive_end_housing": lambda: _drive_end_housing(p),
        "pinion": lambda: _pinion(p, lay),
        "solenoid": lambda: _solenoid(p, lay),
        "terminal_studs": lambda: _terminal_studs(p, lay),
        "commutator_end_cap": lambda: _commutator_end_cap(p, lay),
        "mounting_flange": lambda: _mounting_flange(p, lay, spec.variant.broken_flange_ears),
        "through_bolts": lambda: _through_bolts(p, lay),
        "brush_holder_cover": lambda: _brush_holder_cover(p, lay),
    }
    return {name: builders[name]() for name in COMPONENTS if name not in spec.variant.missing}


def probe_points(params: dict[str, float]) -> dict[str, np.ndarray]:
    """One point inside each pristine component and away from all others (assembly frame).

    Keys are the component names plus ``mounting_flange_ear_<i>`` for each ear (a point in
    the ear beyond its bolt hole). Useful to check that a part is present in a mesh.
    """
    lay = layout(params)
    r_y = params["yoke_diameter"] / 2
    h = lay["solenoid_height"]

    def pt(x: float, y: float, z: float) -> np.ndarray:
        return np.array([x, y, z], dtype=np.float64)

    bolt_angle = through_bolt_angles(params["through_bolt_spread"])[0]
    bolt_r = r_y + 0.5 * params["through_bolt_diameter"]
    sol_mid = 0.5 * (lay["solenoid_front"] + lay["solenoid_rear"] + params["solenoid_cap_length"])
    ec_r = 0.5 * (params["end_cap_diameter"] + params["brush_cover_diameter"]) / 2
    flange_x = 0.5 * (lay["flange_rear"] + lay["housing_front"])
    hub_r = params["flange_hub_diameter"] / 2
    points = {
        "yoke": pt(-0.5 * params["yoke_length"], 0.0, 0.0),
        "drive_end_housing": pt(0.5 * lay["flange_rear"], 0.0, 0.0),
        "pinion": pt(lay["pinion_front"] - 0.5 * params["pinion_length"], 0.0, 0.0),
        "solenoid": pt(sol_mid, 0.0, h),
        "terminal_studs": pt(lay["stud_tip"] + 0.5 * _MM, params["terminal_stud_spacing"] / 2,
                             h),
        "commutator_end_cap": pt(lay["end_cap_rear"] + 0.5 * params["end_cap_length"],
                                 *_polar(ec_r, math.pi / 2)),
        "mounting_flange": pt(flange_x, *_polar(0.5 * (hub_r + params["drive_housing_diameter"]
                                                       / 2), -math.pi / 2 + 0.3)),
        "through_bolts": pt(-0.5 * params["yoke_length"], *_polar(bolt_r, bolt_angle)),
        "brush_holder_cover": pt(lay["cover_rear"] + 0.5 * params["brush_cover_length"], 0.0,
                                 0.0),
    }
    r_bc = params["flange_bolt_circle_diameter"] / 2
    ear_r = r_bc + 0.5 * (params["flange_bolt_hole_diameter"] / 2
                          + params["flange_ear_width"] / 2)
    for i, angle in enumerate(flange_ear_angles(int(params["flange_ear_count"]))):
        points[f"mounting_flange_ear_{i}"] = pt(flange_x, *_polar(ear_r, angle))
    return points


def build_motor_mesh(spec: MotorSpec) -> trimesh.Trimesh:
    """All components merged into one watertight mesh, bounding-box centre at the origin.

    ``metadata["assembly_translation"]`` holds the shift applied to the assembly frame.
    """
    parts = list(build_component_meshes(spec).values())
    try:
        mesh = trimesh.boolean.union(parts, engine="manifold")
    except Exception as exc:  # manifold raises its own types; keep a usable mesh
        warnings.warn(f"motor {spec.seed}: union failed ({exc}); concatenating components",
                      RuntimeWarning, stacklevel=2)
        mesh = trimesh.util.concatenate(parts)
    shift = -mesh.bounds.mean(axis=0)
    mesh.apply_translation(shift)
    mesh.metadata["assembly_translation"] = shift.tolist()
    mesh.metadata["seed"] = int(spec.seed)
    return mesh
