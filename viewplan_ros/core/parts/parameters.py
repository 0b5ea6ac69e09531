"""Part parameters by kind: limits, fixed shape ratios, the layouts they imply, raw draws.

Every kind has its own table of named parameters with limits (metres, radians, a count or a
choice). The layout functions turn parameters into the stations, outlines and feature
positions that relations, damage and geometry all share, so the three never disagree about
where a hole or a tooth is. The raw draws already honour most relations by narrowing each
limit; rejection on the rest lives in ``relations`` (which needs this module).

Frame of every kind: z is up, the part rests on its fixture at z = 0 in its natural
(working-bench) pose, metres.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..motors.parameters import ParameterSpec

_MM = 1e-3

KINDS: tuple[str, ...] = ("bracket", "housing", "flange", "gear", "shaft", "cover")
"""The part kinds, in the order a seed draws them from."""

SIZE_LIMITS: tuple[float, float] = (0.060, 0.250)
"""Largest overall extent of a pristine part (m)."""

_INTEGER_UNITS = ("count", "choice")

PARAMETERS: dict[str, tuple[ParameterSpec, ...]] = {
    "bracket": (
        ParameterSpec("base_length", 0.050, 0.220, "m",
                      "outer length of the base leg from the virtual outer corner (x)"),
        ParameterSpec("upright_height", 0.040, 0.220, "m",
                      "outer length of the upright leg from the virtual outer corner"),
        ParameterSpec("width", 0.030, 0.160, "m", "width of both legs (y)"),
        ParameterSpec("thickness", 0.003, 0.012, "m", "sheet thickness"),
        ParameterSpec("bend_radius", 0.0015, 0.030, "m", "inner radius of the bend"),
        ParameterSpec("upright_angle", math.radians(88.0), math.radians(120.0), "rad",
                      "angle between base and upright (90 deg: an L)"),
        ParameterSpec("gusset_count", 0, 3, "count", "stiffening gussets in the corner"),
        ParameterSpec("gusset_leg", 0.010, 0.100, "m",
                      "length of a gusset along each leg, from the bend"),
        ParameterSpec("gusset_thickness", 0.0015, 0.018, "m", "thickness of a gusset"),
        ParameterSpec("slot_count", 1, 3, "count", "mounting slots in the base"),
        ParameterSpec("slot_length", 0.008, 0.050, "m", "overall slot length (along x)"),
        ParameterSpec("slot_width", 0.005, 0.016, "m", "slot width"),
        ParameterSpec("hole_count", 1, 4, "count", "holes in the upright"),
        ParameterSpec("hole_diameter", 0.004, 0.020, "m", "diameter of the upright holes"),
    ),
    "housing": (
        ParameterSpec("body_shape", 0, 1, "choice",
                      "0: box with rounded corners, 1: obround gear-pump body"),
        ParameterSpec("body_length", 0.060, 0.230, "m", "length of the body (x)"),
        ParameterSpec("body_width", 0.040, 0.180, "m", "width of the body (y)"),
        ParameterSpec("body_height", 0.025, 0.120, "m", "height of the body (z)"),
        ParameterSpec("corner_radius", 0.003, 0.030, "m",
                      "plan corner radius of the box (the obround is rounded by its width)"),
        ParameterSpec("pocket_count", 1, 2, "count", "gear chambers bored from the top"),
        ParameterSpec("pocket_diameter", 0.018, 0.110, "m", "diameter of a chamber"),
        ParameterSpec("pocket_depth", 0.010, 0.110, "m", "depth of the chambers"),
        ParameterSpec("pocket_spacing", 0.70, 0.95, "1",
                      "centre distance of two chambers / their diameter (meshing gears)"),
        ParameterSpec("pocket_wall", 0.003, 0.012, "m", "wall from a chamber to the bolt holes"),
        ParameterSpec("outer_wall", 0.003, 0.012, "m", "wall from the bolt holes to the outside"),
        ParameterSpec("bolt_hole_count", 4, 10, "count", "tapped cover-bolt holes in the top"),
        ParameterSpec("bolt_hole_diameter", 0.004, 0.012, "m", "diameter of the bolt holes"),
        ParameterSpec("boss_count", 1, 4, "count", "port bosses on the long sides"),
        ParameterSpec("boss_diameter", 0.012, 0.050, "m", "diameter of a port boss"),
        ParameterSpec("boss_height", 0.004, 0.025, "m", "how far a boss stands off its side"),
        ParameterSpec("port_diameter", 0.005, 0.036, "m", "port bore through a boss"),
        ParameterSpec("ear_length", 0.012, 0.040, "m",
                      "how far a mounting ear reaches beyond the body end"),
        ParameterSpec("ear_width", 0.014, 0.050, "m", "width of a mounting ear"),
        ParameterSpec("ear_thickness", 0.005, 0.020, "m", "thickness of the mounting ears"),
        ParameterSpec("ear_hole_diameter", 0.005, 0.014, "m", "bolt hole of a mounting ear"),
    ),
    "flange": (
        ParameterSpec("outer_diameter", 0.060, 0.250, "m", "outer diameter of the plate"),
        ParameterSpec("thickness", 0.008, 0.040, "m", "plate thickness"),
        ParameterSpec("bore_diameter", 0.012, 0.130, "m", "bore through hub and plate"),
        ParameterSpec("hub_diameter", 0.020, 0.170, "m", "outer diameter of the hub"),
        ParameterSpec("hub_height", 0.004, 0.070, "m", "how far the hub stands off the plate"),
        ParameterSpec("raised_face_diameter", 0.030, 0.210, "m",
                      "diameter of the raised sealing face"),
        ParameterSpec("raised_face_height", 0.0015, 0.006, "m", "height of the raised face"),
        ParameterSpec("hole_count", 4, 12, "count", "bolt holes on the hole circle"),
        ParameterSpec("hole_diameter", 0.006, 0.026, "m", "diameter of the bolt holes"),
        ParameterSpec("hole_circle_diameter", 0.040, 0.230, "m",
                      "diameter of the circle through the bolt-hole centres"),
        ParameterSpec("chamfer", 0.0005, 0.003, "m", "chamfer on the plate's outer edges"),
    ),
    "gear": (
        ParameterSpec("teeth", 12, 90, "count", "number of teeth"),
        ParameterSpec("module", 0.0015, 0.006, "m", "module (pitch diameter / teeth)"),
        ParameterSpec("face_width", 0.008, 0.060, "m", "face width of the teeth (z)"),
        ParameterSpec("bore_diameter", 0.008, 0.060, "m", "shaft bore"),
        ParameterSpec("keyway_width", 0.002, 0.018, "m", "width of the keyway in the bore"),
        ParameterSpec("keyway_depth", 0.001, 0.007, "m", "depth of the keyway beyond the bore"),
        ParameterSpec("hub_diameter", 0.016, 0.120, "m", "outer diameter of the hub"),
        ParameterSpec("hub_length", 0.0, 0.040, "m",
                      "how far the hub stands off the top face (0: flush)"),
        ParameterSpec("web_recess", 0.0, 0.35, "1",
                      "depth of the web recess on each face / face width (0: solid disc)"),
        ParameterSpec("lightening_hole_count", 0, 6, "count", "holes through the web"),
        ParameterSpec("lightening_hole_diameter", 0.006, 0.050, "m",
                      "diameter of the lightening holes"),
    ),
    "shaft": (
        ParameterSpec("length", 0.060, 0.250, "m", "overall length (x)"),
        ParameterSpec("diameter", 0.016, 0.070, "m", "diameter of the collar, the largest step"),
        ParameterSpec("left_steps", 1, 2, "count", "steps between the collar and the -x end"),
        ParameterSpec("right_steps", 1, 3, "count",
                      "steps between the collar and the +x (keyed drive) end"),
        ParameterSpec("step_ratio", 0.70, 0.92, "1", "diameter of a step / the next larger"),
        ParameterSpec("collar_position", 0.25, 0.75, "1",
                      "position of the collar centre as a fraction of the length from -x"),
        ParameterSpec("collar_length", 0.004, 0.040, "m", "axial length of the collar"),
        ParameterSpec("keyway_length", 0.010, 0.080, "m", "length of the drive-end keyway"),
        ParameterSpec("keyway_width", 0.003, 0.018, "m", "width of the keyway"),
        ParameterSpec("keyway_depth", 0.0015, 0.010, "m", "depth of the keyway into the shaft"),
        ParameterSpec("chamfer", 0.0005, 0.003, "m", "chamfer at the ends and shoulders"),
        ParameterSpec("groove_width", 0.001, 0.004, "m", "width of a shoulder relief groove"),
        ParameterSpec("groove_depth", 0.0003, 0.002, "m", "depth of a shoulder relief groove"),
    ),
    "cover": (
        ParameterSpec("length", 0.080, 0.250, "m", "outer length of the cover (x)"),
        ParameterSpec("width", 0.060, 0.200, "m", "outer width of the cover (y)"),
        ParameterSpec("height", 0.015, 0.080, "m", "height of the shell over the rim (z)"),
        ParameterSpec("wall", 0.003, 0.010, "m", "wall thickness of the cast shell"),
        ParameterSpec("corner_radius", 0.006, 0.040, "m", "plan corner radius of the shell"),
        ParameterSpec("rim_width", 0.005, 0.020, "m", "how far the mounting rim stands out"),
        ParameterSpec("rim_thickness", 0.003, 0.012, "m", "thickness of the mounting rim"),
        ParameterSpec("rib_count", 2, 8, "count", "transverse stiffening ribs on the top"),
        ParameterSpec("rib_thickness", 0.002, 0.008, "m", "thickness of a rib"),
        ParameterSpec("rib_height", 0.003, 0.020, "m", "height of the ribs over the top"),
        ParameterSpec("rib_pattern", 0, 1, "choice",
                      "0: transverse ribs, 1: plus one longitudinal rib"),
        ParameterSpec("lug_count", 4, 8, "count", "bolt lugs around the rim"),
        ParameterSpec("lug_hole_diameter", 0.004, 0.012, "m", "bolt hole of a lug"),
        ParameterSpec("boss_diameter", 0.010, 0.050, "m", "diameter of the central top boss"),
        ParameterSpec("boss_height", 0.003, 0.020, "m", "height of the boss over the top"),
    ),
}
"""Each kind's parameters and their limits."""

SPECS: dict[str, dict[str, ParameterSpec]] = {
    kind: {p.name: p for p in table} for kind, table in PARAMETERS.items()}
"""Name -> ParameterSpec per kind (for lookups)."""


def is_integer(spec: ParameterSpec) -> bool:
    """Counts and choices take whole values."""
    return spec.unit in _INTEGER_UNITS


# Fixed shape ratios and build margins (not parameters).
_MARGIN = 2 * _MM             # material kept between a feature and the next edge or feature
_PRESSURE_ANGLE = math.radians(20.0)
_GEAR_RIM = 2.0               # rim under the tooth roots, in modules
_COVER_CHAMFER = 0.8          # top-edge chamfer of a cover / its wall thickness
_LUG_OFFSET = 0.4             # lug hole centre beyond the rim edge / lug hole diameter


def _polar(radius: float, angle: float) -> tuple[float, float]:
    return radius * math.cos(angle), radius * math.sin(angle)


# ---------------------------------------------------------------- outline helpers


def rounded_rect(a: float, b: float, r: float, corner_segments: int = 12) -> np.ndarray:
    """Counter-clockwise outline of a rectangle of half sizes (a, b) with corner radius r.

    ``r = min(a, b)`` gives an obround (stadium); ``r = 0`` a sharp rectangle.
    """
    r = min(max(r, 0.0), a, b)
    pts: list[tuple[float, float]] = []
    for cx, cy, start in ((a - r, b - r, 0.0), (-(a - r), b - r, 0.5 * math.pi),
                          (-(a - r), -(b - r), math.pi), (a - r, -(b - r), 1.5 * math.pi)):
        if r <= 0.0:
            pts.append((cx, cy))
            continue
        for k in range(corner_segments + 1):
            px, py = _polar(r, start + 0.5 * math.pi * k / corner_segments)
            pts.append((cx + px, cy + py))
    out = np.array(pts)
    keep = np.ones(len(out), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-12
    if np.linalg.norm(out[-1] - out[0]) <= 1e-12:
        keep[-1] = False
    return out[keep]


def perimeter_points(a: float, b: float, r: float, count: int, start: float = 0.5
                     ) -> tuple[np.ndarray, np.ndarray]:
    """``count`` points evenly spaced along a rounded rectangle, with outward normals.

    Arc length starts at (a, 0) and runs counter-clockwise; point k sits at
    ``(k + start) / count`` of the perimeter. Used for bolt rings and lugs.
    """
    r = min(max(r, 0.0), a, b)
    sa, sb = a - r, b - r
    # segments: (length, distance along it -> (point, outward normal))
    segs: list[tuple[float, Callable[[float], tuple[np.ndarray, np.ndarray]]]] = []

    def line(p0: tuple[float, float], direction: tuple[float, float],
             normal: tuple[float, float], length: float) -> None:
        segs.append((length, lambda s: (np.add(p0, np.multiply(direction, s)),
                                        np.array(normal, dtype=float))))

    def arc(cx: float, cy: float, a0: float) -> None:
        def at(s: float) -> tuple[np.ndarray, np.ndarray]:
            u = np.array([math.cos(a0 + s / max(r, 1e-12)), math.sin(a0 + s / max(r, 1e-12))])
            return np.array([cx, cy]) + r * u, u
        segs.append((0.5 * math.pi * r, at))

    line((a, 0.0), (0.0, 1.0), (1.0, 0.0), sb)
    arc(sa, sb, 0.0)
    line((sa, b), (-1.0, 0.0), (0.0, 1.0), 2 * sa)
    arc(-sa, sb, 0.5 * math.pi)
    line((-a, sb), (0.0, -1.0), (-1.0, 0.0), 2 * sb)
    arc(-sa, -sb, math.pi)
    line((-sa, -b), (1.0, 0.0), (0.0, -1.0), 2 * sa)
    arc(sa, -sb, 1.5 * math.pi)
    line((a, -sb), (0.0, 1.0), (1.0, 0.0), sb)
    ends = np.cumsum([length for length, _ in segs])
    points, normals = [], []
    for k in range(count):
        s = (k + start) / count * ends[-1]
        i = min(int(np.searchsorted(ends, s, side="right")), len(segs) - 1)
        length, at = segs[i]
        point, normal = at(min(max(s - (ends[i] - length), 0.0), length))
        points.append(point)
        normals.append(normal)
    return np.array(points), np.array(normals)


def corner_points(a: float, b: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The 4 corner points (arc midpoints) of a rounded rectangle and their 45-deg normals."""
    r = min(max(r, 0.0), a, b)
    normals = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) / math.sqrt(2)
    centres = np.array([[a - r, b - r], [-(a - r), b - r], [-(a - r), -(b - r)],
                        [a - r, -(b - r)]])
    return centres + r * normals, normals


# ---------------------------------------------------------------- layouts per kind


def bracket_layout(p: dict[str, float], extra_angle: float = 0.0) -> dict:
    """Profile of the bent sheet in the x-z plane and the stations of its features.

    The sheet's centreline runs from the base's free end (x = base_length) to the bend,
    around the bend centre and up the upright; ``extra_angle`` opens (> 0) or closes the
    angle, as a bent return does. Keys: ``polygon`` (x, z) outline, ``setback`` (bend
    set-back from the virtual outer corner), ``base_flat`` / ``upright_flat`` (straight
    lengths), ``centre`` (bend centre), ``phi_end``, ``up_dir`` (unit along the upright),
    ``up_start`` (centreline where the upright's straight part starts), ``up_normal`` (unit
    normal of the upright, outwards), ``gusset_y``, ``slot_x``, ``slot_y``, ``hole_s``
    (distance along the upright), ``hole_y``, ``inner_base`` / ``inner_up`` (tangent points
    of the inner bend surface).
    """
    t, r_i, w = p["thickness"], p["bend_radius"], p["width"]
    beta = math.pi - (p["upright_angle"] + extra_angle)
    r_m, r_o = r_i + 0.5 * t, r_i + t
    e = r_o * math.tan(0.5 * beta)
    centre = np.array([e, 0.5 * t + r_m])
    phi_end = -0.5 * math.pi - beta
    up_dir = np.array([-math.cos(beta), math.sin(beta)])
    base_flat, up_flat = p["base_length"] - e, p["upright_height"] - e
    n_arc = max(12, int(math.ceil(beta / (0.5 * math.pi) * 24)))
    phis = np.linspace(-0.5 * math.pi, phi_end, n_arc + 1)
    arc = centre + r_m * np.stack([np.cos(phis), np.sin(phis)], axis=1)
    up_start = arc[-1]
    path = np.vstack([[p["base_length"], 0.5 * t], arc, up_start + up_flat * up_dir])
    tangents = np.vstack([[-1.0, 0.0], np.stack([np.sin(phis), -np.cos(phis)], axis=1),
                          up_dir])
    left = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)   # outwards
    polygon = np.vstack([path + 0.5 * t * left, (path - 0.5 * t * left)[::-1]])
    radial_end = np.array([math.cos(phi_end), math.sin(phi_end)])
    gussets = int(p["gusset_count"])
    g_used = p["gusset_leg"] if gussets else 0.0
    inset = 0.5 * w - 0.5 * p["gusset_thickness"] - max(_MARGIN, t)
    gusset_y = {0: [], 1: [0.0], 2: [-inset, inset], 3: [-inset, 0.0, inset]}[gussets]
    x0 = e + g_used + _MARGIN
    slots, holes = int(p["slot_count"]), int(p["hole_count"])
    return {
        "polygon": polygon,
        "setback": e,
        "base_flat": base_flat,
        "upright_flat": up_flat,
        "centre": centre,
        "phi_end": phi_end,
        "up_dir": up_dir,
        "up_start": up_start,
        "up_normal": np.array([-up_dir[1], up_dir[0]]),
        "inner_base": np.array([e, t]),
        "inner_up": centre + r_i * radial_end,
        "radial_end": radial_end,
        "gusset_y": gusset_y,
        "gusset_used": g_used,
        "slot_x": 0.5 * (x0 + p["base_length"]),
        "slot_room": p["base_length"] - x0,
        "slot_y": [(k + 0.5) * w / slots - 0.5 * w for k in range(slots)],
        "hole_s": 0.5 * (g_used + _MARGIN + up_flat),
        "hole_room": up_flat - g_used - _MARGIN,
        "hole_y": [(k + 0.5) * w / holes - 0.5 * w for k in range(holes)],
    }


def housing_layout(p: dict[str, float]) -> dict:
    """Outline, chamber centres, bolt ring, boss and ear stations of a housing.

    The bolt ring is an obround around the chamber(s) (half-length ``c``, radius
    ``ring_radius``); ``ring_reach`` adds a hole radius and the outer wall, so the body holds
    the ring iff it holds that obround.
    """
    length, width, height = p["body_length"], p["body_width"], p["body_height"]
    a, b = 0.5 * length, 0.5 * width
    rc = b if int(p["body_shape"]) == 1 else p["corner_radius"]
    r_p, r_h = 0.5 * p["pocket_diameter"], 0.5 * p["bolt_hole_diameter"]
    c = 0.5 * p["pocket_spacing"] * p["pocket_diameter"] if int(p["pocket_count"]) == 2 else 0.0
    ring = r_p + p["pocket_wall"] + r_h
    bolts, _ = perimeter_points(c + ring, ring, ring, int(p["bolt_hole_count"]))
    flat = a - rc                     # half-length of the straight long sides
    n = int(p["boss_count"])
    bosses = []
    for side, count in ((1.0, (n + 1) // 2), (-1.0, n // 2)):
        for j in range(count):
            bosses.append((((j + 0.5) / count - 0.5) * 2 * flat, side))
    ear_x = a + p["ear_length"] - 0.5 * p["ear_width"]
    return {
        "a": a, "b": b, "corner_radius": rc,
        "pockets": [(-c, 0.0), (c, 0.0)] if c > 0 else [(0.0, 0.0)],
        "pocket_half_spacing": c,
        "ring_radius": ring,
        "ring_reach": ring + r_h + p["outer_wall"],
        "bolts": bolts,
        "flat": flat,
        "bosses": bosses,
        "boss_z": height - 0.5 * p["pocket_depth"],
        "ear_holes": [(-ear_x, 0.0), (ear_x, 0.0)],
    }


def flange_hole_angles(p: dict[str, float]) -> np.ndarray:
    """Bolt-hole directions around +z from +x (rad): hole 0 on +x."""
    n = int(p["hole_count"])
    return 2 * math.pi * np.arange(n) / n


def flange_stations(p: dict[str, float]) -> dict[str, float]:
    """Heights (z) of the hub end, plate and raised face; the flange rests on its hub."""
    z1 = p["hub_height"]
    z2 = z1 + p["thickness"]
    return {"hub_bottom": 0.0, "plate_bottom": z1, "plate_top": z2,
            "face_top": z2 + p["raised_face_height"]}


def gear_radii(p: dict[str, float]) -> dict[str, float]:
    """Pitch, base, tip, root and rim-inner radii (m) and the pitch angle (rad)."""
    z, m = int(p["teeth"]), p["module"]
    r = 0.5 * m * z
    root = r - 1.25 * m
    return {"pitch": r, "base": r * math.cos(_PRESSURE_ANGLE), "tip": r + m, "root": root,
            "rim_inner": root - _GEAR_RIM * m, "pitch_angle": 2 * math.pi / z}


def gear_outline(p: dict[str, float], flank_points: int = 7) -> np.ndarray:
    """Counter-clockwise involute spur-gear outline (20 deg pressure angle); tooth k on
    angle k * pitch_angle. Below the base circle the flanks run radially to the root."""
    g = gear_radii(p)
    z = int(p["teeth"])

    def inv(a: np.ndarray | float) -> np.ndarray | float:
        return np.tan(a) - a

    psi = math.pi / (2 * z) + inv(_PRESSURE_ANGLE)
    rhos = np.linspace(max(g["base"], g["root"]), g["tip"], flank_points)
    half = psi - inv(np.arccos(np.clip(g["base"] / rhos, -1.0, 1.0)))
    pts: list[tuple[float, float]] = []
    for k in range(z):
        c = k * g["pitch_angle"]
        pts.append(_polar(g["root"], c - 0.5 * g["pitch_angle"]))
        if g["root"] < g["base"]:
            pts.append(_polar(g["root"], c - half[0]))
        pts.extend(_polar(r, c - a) for r, a in zip(rhos, half))
        pts.append(_polar(g["tip"], c))
        pts.extend(_polar(r, c + a) for r, a in zip(rhos[::-1], half[::-1]))
        if g["root"] < g["base"]:
            pts.append(_polar(g["root"], c + half[0]))
    return np.array(pts)


def lightening_hole_centres(p: dict[str, float]) -> tuple[float, np.ndarray]:
    """Radius of the lightening-hole circle and the holes' angles (between hub and rim)."""
    g = gear_radii(p)
    n = int(p["lightening_hole_count"])
    rho = 0.5 * (g["rim_inner"] + 0.5 * p["hub_diameter"])
    return rho, (2 * math.pi * np.arange(n) / max(n, 1) + math.pi / max(n, 1))


def shaft_sections(p: dict[str, float]) -> list[tuple[float, float, float]]:
    """(x0, x1, radius) of every section from -x to +x; the collar is the largest."""
    length, d, q = p["length"], p["diameter"], p["step_ratio"]
    nl, nr = int(p["left_steps"]), int(p["right_steps"])
    xc = -0.5 * length + p["collar_position"] * length
    c0, c1 = xc - 0.5 * p["collar_length"], xc + 0.5 * p["collar_length"]
    out = []
    left = np.linspace(-0.5 * length, c0, nl + 1)
    for i in range(nl):
        out.append((float(left[i]), float(left[i + 1]), 0.5 * d * q ** (nl - i)))
    out.append((c0, c1, 0.5 * d))
    right = np.linspace(c1, 0.5 * length, nr + 1)
    for i in range(nr):
        out.append((float(right[i]), float(right[i + 1]), 0.5 * d * q ** (i + 1)))
    return out


def shaft_keyway(p: dict[str, float]) -> tuple[float, float]:
    """Axial range (x0, x1) of the keyway: on the drive-end section, ending short of the end."""
    x1 = 0.5 * p["length"] - p["chamfer"] - _MARGIN
    return x1 - p["keyway_length"], x1


def cover_layout(p: dict[str, float]) -> dict:
    """Outline sizes, chamfer, rib stations and lug positions of a cover."""
    a, b = 0.5 * p["length"], 0.5 * p["width"]
    rc, rw = p["corner_radius"], p["rim_width"]
    ch = _COVER_CHAMFER * p["wall"]
    n = int(p["rib_count"])
    span = a - rc
    ribs_x = [((k + 0.5) / n - 0.5) * 2 * span for k in range(n)]
    rim_edge, normals = perimeter_points(a + rw, b + rw, rc + rw, int(p["lug_count"]))
    hole_d = p["lug_hole_diameter"]
    lugs = rim_edge + _LUG_OFFSET * hole_d * normals
    return {"a": a, "b": b, "corner_radius": rc, "chamfer": ch, "rim": (a + rw, b + rw, rc + rw),
            "ribs_x": ribs_x, "rib_pitch": 2 * span / n,
            "rib_half_length": b - ch - 1 * _MM, "long_rib_half_length": a - ch - 1 * _MM,
            "lugs": lugs, "lug_normals": normals, "lug_radius": hole_d}


# ---------------------------------------------------------------- extents


def _bracket_extents(p: dict[str, float]) -> tuple[float, float, float]:
    poly = bracket_layout(p)["polygon"]
    span = poly.max(axis=0) - poly.min(axis=0)
    return float(span[0]), p["width"], float(span[1])


def _housing_extents(p: dict[str, float]) -> tuple[float, float, float]:
    lay = housing_layout(p)
    sides = {side for _, side in lay["bosses"]}
    return (2 * (lay["a"] + p["ear_length"]),
            p["body_width"] + len(sides) * p["boss_height"], p["body_height"])


def _flange_extents(p: dict[str, float]) -> tuple[float, float, float]:
    return p["outer_diameter"], p["outer_diameter"], flange_stations(p)["face_top"]


def _gear_extents(p: dict[str, float]) -> tuple[float, float, float]:
    outline = gear_outline(p)
    span = outline.max(axis=0) - outline.min(axis=0)
    return float(span[0]), float(span[1]), p["face_width"] + p["hub_length"]


def _shaft_extents(p: dict[str, float]) -> tuple[float, float, float]:
    return p["length"], p["diameter"], p["diameter"]


def _cover_extents(p: dict[str, float]) -> tuple[float, float, float]:
    lay = cover_layout(p)
    a, b, _ = lay["rim"]
    r = lay["lug_radius"]
    high = np.maximum(lay["lugs"].max(axis=0) + r, (a, b))
    low = np.minimum(lay["lugs"].min(axis=0) - r, (-a, -b))
    top = max(p["rib_height"], p["boss_height"])
    return float(high[0] - low[0]), float(high[1] - low[1]), p["height"] + top


_EXTENTS: dict[str, Callable[[dict[str, float]], tuple[float, float, float]]] = {
    "bracket": _bracket_extents, "housing": _housing_extents, "flange": _flange_extents,
    "gear": _gear_extents, "shaft": _shaft_extents, "cover": _cover_extents,
}


def part_extents(kind: str, params: dict[str, float]) -> tuple[float, float, float]:
    """Bounding-box extents (x, y, z) of the pristine part in metres, from its layout.

    Lugs, ears and bosses that stick out are included, so the size relation is checked on
    what the mesh will measure (to the polygonisation of round outlines).
    """
    return _EXTENTS[kind](params)


# ---------------------------------------------------------------- sampling


class _Infeasible(Exception):
    """Earlier draws left no room for a parameter; the sample is redrawn."""


def _uniform(rng: np.random.Generator, spec: ParameterSpec, low: float = -math.inf,
             high: float = math.inf) -> float:
    """Uniform draw inside the parameter limits narrowed by relation bounds."""
    lo, hi = max(spec.low, low), min(spec.high, high)
    if lo > hi:
        raise _Infeasible(spec.name)
    return float(rng.uniform(lo, hi))


def _integer(rng: np.random.Generator, spec: ParameterSpec, low: float = -math.inf,
             high: float = math.inf) -> float:
    """Whole-number draw inside the (narrowed) limits, returned as a float like the others."""
    lo, hi = int(math.ceil(max(spec.low, low))), int(math.floor(min(spec.high, high)))
    if lo > hi:
        raise _Infeasible(spec.name)
    return float(rng.integers(lo, hi + 1))


def _draw_bracket(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["bracket"]
    p: dict[str, float] = {}
    p["thickness"] = _uniform(rng, s["thickness"])
    t = p["thickness"]
    p["bend_radius"] = _uniform(rng, s["bend_radius"], 0.5 * t, 2.5 * t)
    p["upright_angle"] = (math.radians(90.0) if rng.random() < 0.5
                          else _uniform(rng, s["upright_angle"]))
    p["width"] = _uniform(rng, s["width"])
    p["base_length"] = _uniform(rng, s["base_length"])
    p["upright_height"] = _uniform(rng, s["upright_height"])
    p["gusset_count"] = _integer(rng, s["gusset_count"])
    p["gusset_thickness"] = _uniform(rng, s["gusset_thickness"], 0.5 * t, 1.5 * t)
    beta = math.pi - p["upright_angle"]
    e = (p["bend_radius"] + t) * math.tan(0.5 * beta)
    flats = min(p["base_length"], p["upright_height"]) - e
    p["gusset_leg"] = _uniform(rng, s["gusset_leg"], high=0.6 * flats)
    g_used = p["gusset_leg"] if p["gusset_count"] else 0.0
    p["slot_count"] = _integer(rng, s["slot_count"])
    p["slot_width"] = _uniform(rng, s["slot_width"], high=p["width"] / (2.5 * p["slot_count"]))
    p["slot_length"] = _uniform(rng, s["slot_length"], 1.2 * p["slot_width"],
                                p["base_length"] - e - g_used - _MARGIN - 2 * p["slot_width"])
    p["hole_count"] = _integer(rng, s["hole_count"])
    p["hole_diameter"] = _uniform(
        rng, s["hole_diameter"], high=min(p["width"] / (2 * p["hole_count"]),
                                          0.5 * (p["upright_height"] - e - g_used - _MARGIN)))
    return p


def _draw_housing(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["housing"]
    p: dict[str, float] = {}
    p["body_shape"] = _integer(rng, s["body_shape"])
    p["pocket_count"] = _integer(rng, s["pocket_count"])
    p["pocket_diameter"] = _uniform(rng, s["pocket_diameter"])
    p["pocket_spacing"] = _uniform(rng, s["pocket_spacing"])
    p["bolt_hole_diameter"] = _uniform(rng, s["bolt_hole_diameter"])
    p["pocket_wall"] = _uniform(rng, s["pocket_wall"])
    p["outer_wall"] = _uniform(rng, s["outer_wall"])
    c = 0.5 * p["pocket_spacing"] * p["pocket_diameter"] if p["pocket_count"] == 2 else 0.0
    reach = 0.5 * p["pocket_diameter"] + p["pocket_wall"] + p["bolt_hole_diameter"] + \
        p["outer_wall"]
    p["body_width"] = _uniform(rng, s["body_width"], 2 * reach, 2 * reach + 0.040)
    p["body_height"] = _uniform(rng, s["body_height"])
    h = p["body_height"]
    p["pocket_depth"] = _uniform(rng, s["pocket_depth"], 0.4 * h, h - 6 * _MM)
    p["boss_count"] = _integer(rng, s["boss_count"])
    # the boss sits at mid-depth of the chambers, 2 mm inside top and bottom
    p["boss_diameter"] = _uniform(rng, s["boss_diameter"], high=min(
        p["pocket_depth"] - 4 * _MM, 2 * (h - 0.5 * p["pocket_depth"] - _MARGIN)))
    # obround: the straight sides must carry the bosses, so it is longer than wide
    low_len = 2 * (c + reach)
    if p["body_shape"] == 1:
        per_side = (p["boss_count"] + 1) // 2
        low_len = max(low_len, p["body_width"] + per_side * (p["boss_diameter"] + 2 * _MM))
    p["body_length"] = _uniform(rng, s["body_length"], low_len, low_len + 0.060)
    p["corner_radius"] = _uniform(rng, s["corner_radius"], high=reach)
    p["boss_height"] = _uniform(rng, s["boss_height"])
    p["port_diameter"] = _uniform(rng, s["port_diameter"], high=p["boss_diameter"] - 6 * _MM)
    p["bolt_hole_count"] = _integer(rng, s["bolt_hole_count"])
    p["ear_width"] = _uniform(rng, s["ear_width"], high=0.8 * p["body_width"])
    p["ear_hole_diameter"] = _uniform(rng, s["ear_hole_diameter"], high=p["ear_width"] - 6 * _MM)
    p["ear_length"] = _uniform(rng, s["ear_length"],
                               0.5 * (p["ear_width"] + p["ear_hole_diameter"]) + _MARGIN)
    p["ear_thickness"] = _uniform(rng, s["ear_thickness"], high=0.5 * h)
    return p


def _draw_flange(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["flange"]
    p: dict[str, float] = {}
    p["outer_diameter"] = _uniform(rng, s["outer_diameter"])
    d_o = p["outer_diameter"]
    p["hole_count"] = _integer(rng, s["hole_count"])
    p["hole_diameter"] = _uniform(rng, s["hole_diameter"], high=0.12 * d_o)
    d_h = p["hole_diameter"]
    p["hole_circle_diameter"] = _uniform(rng, s["hole_circle_diameter"],
                                         2.5 * d_h / math.sin(math.pi / p["hole_count"]),
                                         d_o - 1.8 * d_h)
    hcd = p["hole_circle_diameter"]
    p["bore_diameter"] = _uniform(rng, s["bore_diameter"], high=0.75 * (hcd - 1.8 * d_h))
    bore = p["bore_diameter"]
    p["hub_diameter"] = _uniform(rng, s["hub_diameter"], bore + 2 * max(3 * _MM, 0.15 * bore),
                                 hcd - 1.8 * d_h)
    p["raised_face_diameter"] = _uniform(rng, s["raised_face_diameter"], bore + 10 * _MM,
                                         hcd - d_h - _MARGIN)
    p["thickness"] = _uniform(rng, s["thickness"], 0.6 * d_h)
    t = p["thickness"]
    p["hub_height"] = _uniform(rng, s["hub_height"], high=2.5 * t)
    p["raised_face_height"] = _uniform(rng, s["raised_face_height"], high=0.25 * t)
    p["chamfer"] = _uniform(rng, s["chamfer"], high=0.2 * t)
    return p


def _draw_gear(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["gear"]
    p: dict[str, float] = {}
    p["teeth"] = _integer(rng, s["teeth"])
    z = p["teeth"]
    p["module"] = _uniform(rng, s["module"], SIZE_LIMITS[0] / (z + 2), SIZE_LIMITS[1] / (z + 2))
    m = p["module"]
    p["face_width"] = _uniform(rng, s["face_width"], 5 * m, 15 * m)
    root = m * (0.5 * z - 1.25)
    rim_inner = root - _GEAR_RIM * m
    p["bore_diameter"] = _uniform(rng, s["bore_diameter"], high=1.2 * rim_inner)
    bore = p["bore_diameter"]
    p["keyway_width"] = _uniform(rng, s["keyway_width"], 0.2 * bore, 0.32 * bore)
    p["keyway_depth"] = _uniform(rng, s["keyway_depth"], 0.3 * p["keyway_width"],
                                 0.6 * p["keyway_width"])
    p["hub_diameter"] = _uniform(
        rng, s["hub_diameter"], bore + 2 * (p["keyway_depth"] + max(3 * _MM, 0.2 * bore)),
        2 * rim_inner)
    p["hub_length"] = 0.0 if rng.random() < 0.3 else _uniform(rng, s["hub_length"],
                                                              high=p["face_width"])
    web = rim_inner - 0.5 * p["hub_diameter"]
    p["web_recess"] = (_uniform(rng, s["web_recess"], 0.1) if web >= 5 * _MM and
                       rng.random() < 0.5 else 0.0)
    p["lightening_hole_count"] = (_integer(rng, s["lightening_hole_count"], 3)
                                  if web >= 10 * _MM and rng.random() < 0.5 else 0.0)
    hole = s["lightening_hole_diameter"]
    p["lightening_hole_diameter"] = _uniform(rng, hole, high=max(web - 2 * _MARGIN, hole.low))
    return p


def _draw_shaft(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["shaft"]
    p: dict[str, float] = {}
    p["length"] = _uniform(rng, s["length"])
    p["diameter"] = _uniform(rng, s["diameter"], high=p["length"] / 2.5)
    p["left_steps"] = _integer(rng, s["left_steps"])
    p["right_steps"] = _integer(rng, s["right_steps"])
    p["step_ratio"] = _uniform(rng, s["step_ratio"])
    p["collar_position"] = _uniform(rng, s["collar_position"])
    p["collar_length"] = _uniform(rng, s["collar_length"], high=0.25 * p["length"])
    d_end = p["diameter"] * p["step_ratio"] ** p["right_steps"]
    d_min = p["diameter"] * p["step_ratio"] ** max(p["left_steps"], p["right_steps"])
    p["keyway_width"] = _uniform(rng, s["keyway_width"], 0.2 * d_end, 0.32 * d_end)
    p["keyway_depth"] = _uniform(rng, s["keyway_depth"], 0.5 * p["keyway_width"],
                                 min(0.7 * p["keyway_width"], 0.29 * d_end))
    p["chamfer"] = _uniform(rng, s["chamfer"], high=0.1 * d_min)
    p["groove_width"] = _uniform(rng, s["groove_width"])
    p["groove_depth"] = _uniform(rng, s["groove_depth"], high=0.06 * d_min)
    end_len = shaft_sections(p)[-1][1] - shaft_sections(p)[-1][0]
    p["keyway_length"] = _uniform(
        rng, s["keyway_length"], 1.5 * p["keyway_width"],
        end_len - p["chamfer"] - 2 * _MARGIN - p["groove_width"])
    return p


def _draw_cover(rng: np.random.Generator) -> dict[str, float]:
    s = SPECS["cover"]
    p: dict[str, float] = {}
    p["length"] = _uniform(rng, s["length"])
    p["width"] = _uniform(rng, s["width"], high=p["length"])
    p["height"] = _uniform(rng, s["height"])
    p["wall"] = _uniform(rng, s["wall"], high=0.3 * p["height"])
    w = p["wall"]
    p["corner_radius"] = _uniform(rng, s["corner_radius"], w + 1 * _MM, 0.4 * p["width"])
    p["rim_thickness"] = _uniform(rng, s["rim_thickness"], high=0.5 * p["height"])
    p["lug_hole_diameter"] = _uniform(rng, s["lug_hole_diameter"])
    p["rim_width"] = _uniform(rng, s["rim_width"],
                              (0.5 - _LUG_OFFSET) * p["lug_hole_diameter"] + 1.5 * _MM)
    p["lug_count"] = _integer(rng, s["lug_count"])
    p["rib_thickness"] = _uniform(rng, s["rib_thickness"], 0.5 * w, 1.2 * w)
    span = 0.5 * p["length"] - p["corner_radius"]
    p["rib_count"] = _integer(rng, s["rib_count"],
                              high=2 * span / max(3 * p["rib_thickness"], 8 * _MM))
    p["rib_height"] = _uniform(rng, s["rib_height"], high=p["height"])
    p["rib_pattern"] = _integer(rng, s["rib_pattern"])
    p["boss_diameter"] = _uniform(rng, s["boss_diameter"], high=0.7 * min(
        0.5 * p["width"] - _COVER_CHAMFER * w, span))
    p["boss_height"] = _uniform(rng, s["boss_height"])
    return p


DRAWS: dict[str, Callable[[np.random.Generator], dict[str, float]]] = {
    "bracket": _draw_bracket, "housing": _draw_housing, "flange": _draw_flange,
    "gear": _draw_gear, "shaft": _draw_shaft, "cover": _draw_cover,
}
"""One raw draw per kind, in dependency order (relations are checked afterwards)."""


def draw_parameters(kind: str, rng: np.random.Generator) -> dict[str, float]:
    """One raw draw of a kind's parameters, ordered as its table."""
    p = DRAWS[kind](rng)
    return {spec.name: p[spec.name] for spec in PARAMETERS[kind]}
