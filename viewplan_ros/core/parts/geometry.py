"""Geometry: one watertight mesh per part (manifold3d CSG) and the sites of its damage.

Every kind is built as one manifold solid in its *build frame* (z up, resting on z = 0, see
``parameters``); the mesh is then moved so that its bounding-box centre is the origin, with
the shift in ``metadata["build_translation"]``. Damage is CSG on the pristine solid: a chunk
subtracted, a feature left out, a sector cut away, the upright built at another angle.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold, OpType

from .parameters import (
    _MM, _polar, bracket_layout, corner_points, cover_layout, flange_hole_angles,
    flange_stations, gear_outline, gear_radii, housing_layout, lightening_hole_centres,
    rounded_rect, shaft_keyway, shaft_sections,
)
from .relations import check_parameters
from .variants import PartSpec, PartVariant, check_variant

_EPS = 1 * _MM               # how far a cutting tool reaches past the faces it cuts through
_ROUND = 96                  # segments of round outlines and solids of revolution
_HOLE = 48                   # segments of holes and small bosses
_SHALLOW = 0.5 * _MM         # how deep ribs and bosses sit in the face they stand on
_SUNK = 2 * _MM              # how deep a housing's port boss sits in its side

# A fixed irregular convex chunk (icosahedron with uneven vertex radii): what a broken corner
# loses. Its inradius is about 0.6, so a point within 0.35 * size of its centre is removed.
_GOLD = (1 + math.sqrt(5)) / 2
_ICO = np.array([[0, 1, _GOLD], [0, -1, _GOLD], [0, 1, -_GOLD], [0, -1, -_GOLD],
                 [1, _GOLD, 0], [-1, _GOLD, 0], [1, -_GOLD, 0], [-1, -_GOLD, 0],
                 [_GOLD, 0, 1], [-_GOLD, 0, 1], [_GOLD, 0, -1], [-_GOLD, 0, -1]], dtype=float)
_CHUNK = _ICO / np.linalg.norm(_ICO, axis=1, keepdims=True) * np.array(
    [1.0, 0.85, 1.15, 0.9, 1.1, 0.8, 1.2, 0.95, 1.05, 0.9, 1.1, 1.0])[:, None]


# ---------------------------------------------------------------- helpers


def _section(points: np.ndarray | list) -> CrossSection:
    """Polygon -> cross-section, counter-clockwise whatever the input order."""
    pts = np.asarray(points, dtype=np.float64)
    x, y = pts[:, 0], pts[:, 1]
    if np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0:
        pts = pts[::-1]
    return CrossSection([pts.tolist()])


def _prism(section: CrossSection, z0: float, z1: float) -> Manifold:
    """Extrude a cross-section between two heights."""
    return section.extrude(z1 - z0).translate((0.0, 0.0, z0))


def _xz_prism(section: CrossSection, y0: float, y1: float) -> Manifold:
    """Extrude an x-z profile along y from y0 to y1."""
    return section.extrude(y1 - y0).translate((0.0, 0.0, -y1)).rotate((90.0, 0.0, 0.0))


def _disc(radius: float, at: tuple[float, float], segments: int = _HOLE) -> CrossSection:
    return CrossSection.circle(radius, segments).translate(at)


def _rod_z(radius: float, at: tuple[float, float], z0: float, z1: float,
           segments: int = _HOLE) -> Manifold:
    """Cylinder along z (holes, pockets, bosses)."""
    return _prism(_disc(radius, at, segments), z0, z1)


def _stadium(p0: tuple[float, float], p1: tuple[float, float], radius: float,
             segments: int = _HOLE) -> CrossSection:
    """Slot outline: hull of two discs."""
    return CrossSection.batch_hull([_disc(radius, p0, segments), _disc(radius, p1, segments)])


def _chunk(centre: np.ndarray, size: float, index: int) -> Manifold:
    """The broken-off chunk, turned by its feature index so breaks do not all look alike."""
    turn = 0.7 * index
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Manifold.hull_points((_CHUNK @ rot.T) * size + np.asarray(centre, dtype=float))


def _break_beyond(origin: np.ndarray, normal: np.ndarray, half_width: float, reach: float,
                  amplitude: float = 0.6 * _MM) -> CrossSection:
    """Region beyond a line through ``origin`` (across ``normal``), with a zig-zag fracture:
    what a feature broken through its bolt hole loses."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    t = np.array([-n[1], n[0]])
    edge = [origin + s * t + (amplitude if k % 2 else -amplitude) * n
            for k, s in enumerate(np.linspace(-half_width, half_width, 7))]
    far = [origin + half_width * t + reach * n, origin - half_width * t + reach * n]
    return _section(np.vstack([edge, far]))


def _union(parts: list[Manifold]) -> Manifold:
    return Manifold.batch_boolean(parts, OpType.Add) if len(parts) > 1 else parts[0]


def _cut(solid: Manifold, tools: list[Manifold]) -> Manifold:
    return solid - _union(tools) if tools else solid


def _to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    mesh = solid.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(vertices=verts, faces=faces, process=False)


# ---------------------------------------------------------------- bracket


def _bent_angle(variant: PartVariant) -> float:
    return sum(d.size if d.index == 0 else -d.size for d in variant.of("bent_upright"))


def _bracket_corners(p: dict[str, float], lay: dict) -> list[np.ndarray]:
    """Free corners (x, y, z) at mid-thickness: base end at -y, +y; upright top at -y, +y."""
    t, w = p["thickness"], p["width"]
    top = lay["up_start"] + lay["upright_flat"] * lay["up_dir"]
    return [np.array([p["base_length"], -0.5 * w, 0.5 * t]),
            np.array([p["base_length"], 0.5 * w, 0.5 * t]),
            np.array([top[0], -0.5 * w, top[1]]), np.array([top[0], 0.5 * w, top[1]])]


def _bracket(p: dict[str, float], variant: PartVariant) -> Manifold:
    t, w = p["thickness"], p["width"]
    lay = bracket_layout(p, _bent_angle(variant))
    parts = [_xz_prism(_section(lay["polygon"]), -0.5 * w, 0.5 * w)]
    delta = min(0.5 * _MM, 0.25 * t)
    g = p["gusset_leg"]
    phi_mid = 0.5 * (-0.5 * math.pi + lay["phi_end"])
    down = np.array([0.0, -delta])
    gusset = CrossSection.hull_points([
        lay["inner_base"] + down, lay["inner_base"] + (g, 0.0) + down,
        lay["centre"] + (p["bend_radius"] + delta) * np.array([math.cos(phi_mid),
                                                               math.sin(phi_mid)]),
        lay["inner_up"] + delta * lay["radial_end"],
        lay["inner_up"] + g * lay["up_dir"] + delta * lay["radial_end"]])
    missing = {d.index for d in variant.of("missing_gusset")}
    gt = p["gusset_thickness"]
    for i, y in enumerate(lay["gusset_y"]):
        if i not in missing:
            parts.append(_xz_prism(gusset, y - 0.5 * gt, y + 0.5 * gt))
    solid = _union(parts)
    half = 0.5 * (p["slot_length"] - p["slot_width"])
    tools = [_prism(_stadium((lay["slot_x"] - half, y), (lay["slot_x"] + half, y),
                             0.5 * p["slot_width"]), -_EPS, t + _EPS) for y in lay["slot_y"]]
    hole_xz = lay["up_start"] + lay["hole_s"] * lay["up_dir"]
    tilt = math.degrees(math.atan2(lay["up_normal"][0], lay["up_normal"][1]))
    for y in lay["hole_y"]:
        rod = Manifold.cylinder(3 * t, 0.5 * p["hole_diameter"], 0.5 * p["hole_diameter"],
                                _HOLE, True)
        tools.append(rod.rotate((0.0, tilt, 0.0)).translate((hole_xz[0], y, hole_xz[1])))
    corners = _bracket_corners(p, lay)
    tools += [_chunk(corners[d.index], d.size, d.index) for d in variant.of("broken_corner")]
    return _cut(solid, tools)


def _bracket_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    lay = bracket_layout(p, _bent_angle(variant))
    sites = []
    for d in variant.damages:
        if d.name == "broken_corner":
            corner = _bracket_corners(p, lay)[d.index]
            inward_y = 0.25 * d.size * (1.0 if corner[1] < 0 else -1.0)
            if d.index < 2:
                sites.append(corner + np.array([-0.25 * d.size, inward_y, 0.0]))
            else:
                back = -0.25 * d.size * lay["up_dir"]
                sites.append(corner + np.array([back[0], inward_y, back[1]]))
        elif d.name == "missing_gusset":
            y = lay["gusset_y"][d.index]
            g = p["gusset_leg"]
            tri = np.array([lay["inner_base"] + (0.6 * g, 0.0),
                            lay["inner_up"] + 0.6 * g * lay["up_dir"], lay["inner_base"]])
            xz = tri.mean(axis=0)
            sites.append(np.array([xz[0], y, xz[1]]))
        elif d.name == "bent_upright":
            pristine = bracket_layout(p)
            s = pristine["upright_flat"] - 1 * _MM
            mid = pristine["up_start"] + s * pristine["up_dir"]
            moved = lay["up_start"] + s * lay["up_dir"]
            shift = float(np.dot(moved - mid, pristine["up_normal"]))
            xz = mid - math.copysign(0.5 * p["thickness"] - 0.3 * _MM, shift) * \
                pristine["up_normal"]
            sites.append(np.array([xz[0], 0.0, xz[1]]))
    return sites


# ---------------------------------------------------------------- housing


def _housing(p: dict[str, float], variant: PartVariant) -> Manifold:
    lay = housing_layout(p)
    a, b, rc, h = lay["a"], lay["b"], lay["corner_radius"], p["body_height"]
    outline = _section(rounded_rect(a, b, rc, 16))
    parts = [_prism(outline, 0.0, h)]
    ear_r = 0.5 * p["ear_width"]
    for x, _ in lay["ear_holes"]:
        inner = math.copysign(a - rc, x)
        ear = CrossSection.batch_hull([_disc(ear_r, (x, 0.0), 48), _disc(ear_r, (inner, 0.0), 48)])
        parts.append(_prism(ear, 0.0, p["ear_thickness"]))
    r_b = 0.5 * p["boss_diameter"]
    missing = {d.index for d in variant.of("missing_boss")}
    for i, (x, side) in enumerate(lay["bosses"]):
        if i in missing:
            continue
        boss = Manifold.cylinder(p["boss_height"] + _SUNK, r_b, r_b, 48)
        boss = boss.rotate((-90.0, 0.0, 0.0))          # along +y
        y0 = b - _SUNK if side > 0 else -(b + p["boss_height"])
        parts.append(boss.translate((x, y0, lay["boss_z"])))
    solid = _union(parts)
    r_p = 0.5 * p["pocket_diameter"]
    tools = [_rod_z(r_p, c, h - p["pocket_depth"], h + _EPS, _ROUND) for c in lay["pockets"]]
    bolt_depth = min(2.5 * p["bolt_hole_diameter"], h - 3 * _MM)
    tools += [_rod_z(0.5 * p["bolt_hole_diameter"], tuple(c), h - bolt_depth, h + _EPS)
              for c in lay["bolts"]]
    tools += [_rod_z(0.5 * p["ear_hole_diameter"], c, -_EPS, p["ear_thickness"] + _EPS)
              for c in lay["ear_holes"]]
    r_port = 0.5 * p["port_diameter"]
    for x, side in lay["bosses"]:
        port = Manifold.cylinder(b + p["boss_height"] + _EPS, r_port, r_port, _HOLE)
        port = port.rotate((-90.0, 0.0, 0.0) if side > 0 else (90.0, 0.0, 0.0))
        tools.append(port.translate((x, 0.0, lay["boss_z"])))
    for d in variant.of("broken_ear"):
        x = lay["ear_holes"][d.index][0]
        region = _break_beyond(np.array([x, 0.0]), np.array([math.copysign(1.0, x), 0.0]),
                               ear_r + _EPS, p["ear_length"] + _EPS)
        tools.append(_prism(region, -_EPS, p["ear_thickness"] + _EPS))
    corners, _ = corner_points(a, b, rc)
    tools += [_chunk(np.array([*corners[d.index], h]), d.size, d.index)
              for d in variant.of("chipped_edge")]
    return _cut(solid, tools)


def _housing_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    lay = housing_layout(p)
    sites = []
    for d in variant.damages:
        if d.name == "missing_boss":
            x, side = lay["bosses"][d.index]
            z = lay["boss_z"] + 0.25 * (p["boss_diameter"] + p["port_diameter"])
            sites.append(np.array([x, side * (lay["b"] + 0.5 * p["boss_height"]), z]))
        elif d.name == "broken_ear":
            x = lay["ear_holes"][d.index][0]
            reach = 0.5 * (0.5 * p["ear_hole_diameter"] + 0.5 * p["ear_width"])
            sites.append(np.array([x + math.copysign(reach, x), 0.0,
                                   0.5 * p["ear_thickness"]]))
        elif d.name == "chipped_edge":
            corners, normals = corner_points(lay["a"], lay["b"], lay["corner_radius"])
            inset = min(0.2 * d.size, 0.5 * p["outer_wall"])
            xy = corners[d.index] - inset * normals[d.index]
            sites.append(np.array([xy[0], xy[1], p["body_height"] - 0.2 * d.size]))
    return sites


# ---------------------------------------------------------------- flange


def _flange(p: dict[str, float], variant: PartVariant) -> Manifold:
    st = flange_stations(p)
    r_b, r_h = 0.5 * p["bore_diameter"], 0.5 * p["hub_diameter"]
    r_o, r_f, c = 0.5 * p["outer_diameter"], 0.5 * p["raised_face_diameter"], p["chamfer"]
    z1, z2, z3 = st["plate_bottom"], st["plate_top"], st["face_top"]
    fillet = min(0.3 * p["hub_height"], 3 * _MM, 0.5 * (r_o - c - r_h))
    profile = [(r_b, 0.0), (r_h, 0.0), (r_h, z1 - fillet), (r_h + fillet, z1), (r_o - c, z1),
               (r_o, z1 + c), (r_o, z2 - c), (r_o - c, z2), (r_f, z2), (r_f, z3), (r_b, z3)]
    solid = _section(profile).revolve(128)
    r_hole = 0.5 * p["hole_diameter"]
    r_hc = 0.5 * p["hole_circle_diameter"]
    angles = flange_hole_angles(p)
    tools = [_rod_z(r_hole, _polar(r_hc, a), z1 - _EPS, z2 + _EPS) for a in angles]
    n = len(angles)
    for d in variant.damages:
        if d.name == "chipped_rim":
            a = angles[d.index] + math.pi / n
            tools.append(_chunk(np.array([*_polar(r_o - 0.5 * c, a), z2 - 0.5 * c]), d.size,
                                d.index))
        elif d.name == "torn_hole":
            a = angles[d.index]
            notch = _stadium(_polar(r_hc, a), _polar(r_o + p["hole_diameter"], a), 0.8 * r_hole)
            tools.append(_prism(notch, z1 - _EPS, z2 + _EPS))
        elif d.name == "gouged_face":
            a = angles[d.index]
            g = 1.5 * d.size
            z = z3 + g - d.size
            ends = [Manifold.sphere(g, 16).translate((*_polar(r, a), z))
                    for r in (r_b + 1.5 * _MM, r_f - 1.5 * _MM)]
            tools.append(Manifold.batch_hull(ends))
    return _cut(solid, tools)


def _flange_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    st = flange_stations(p)
    r_o, c = 0.5 * p["outer_diameter"], p["chamfer"]
    angles = flange_hole_angles(p)
    sites = []
    for d in variant.damages:
        if d.name == "chipped_rim":
            a = angles[d.index] + math.pi / len(angles)
            r = r_o - 0.5 * c - 0.25 * d.size
            sites.append(np.array([*_polar(r, a), st["plate_top"] - 0.5 * c - 0.25 * d.size]))
        elif d.name == "torn_hole":
            r = 0.5 * (0.5 * p["hole_circle_diameter"] + 0.5 * p["hole_diameter"] + r_o)
            sites.append(np.array([*_polar(r, angles[d.index]),
                                   0.5 * (st["plate_bottom"] + st["plate_top"])]))
        elif d.name == "gouged_face":
            r = 0.25 * (p["bore_diameter"] + p["raised_face_diameter"])
            sites.append(np.array([*_polar(r, angles[d.index]), st["face_top"] - 0.5 * d.size]))
    return sites


# ---------------------------------------------------------------- gear


def _sector(centre: float, half: float, r_in: float, r_out: float, zigzag: float = 0.0
            ) -> CrossSection:
    """Annular sector around angle ``centre``; its inner edge zig-zags by ``zigzag``."""
    inner = [_polar(r_in + (zigzag if k % 2 else -zigzag), a)
             for k, a in enumerate(np.linspace(centre - half, centre + half, 9))]
    outer = [_polar(r_out / math.cos(half / 8), a)
             for a in np.linspace(centre + half, centre - half, 9)]
    return _section(inner + outer)


def _gear(p: dict[str, float], variant: PartVariant) -> Manifold:
    g = gear_radii(p)
    b, hub_len = p["face_width"], p["hub_length"]
    r_hub, r_rim, r_out = 0.5 * p["hub_diameter"], g["rim_inner"], g["tip"] + 0.5 * p["module"]
    recess = p["web_recess"] * b
    top = b + hub_len
    if recess > 0:
        profile = [(0.0, 0.0), (r_hub, 0.0), (r_hub, recess), (r_rim, recess), (r_rim, 0.0),
                   (r_out, 0.0), (r_out, b), (r_rim, b), (r_rim, b - recess),
                   (r_hub, b - recess), (r_hub, top), (0.0, top)]
    elif hub_len > 0:
        profile = [(0.0, 0.0), (r_out, 0.0), (r_out, b), (r_hub, b), (r_hub, top), (0.0, top)]
    else:
        profile = [(0.0, 0.0), (r_out, 0.0), (r_out, b), (0.0, b)]
    blank = _section(profile).revolve(_ROUND)
    teeth = _prism(_section(gear_outline(p)), -_EPS, top + _EPS)
    solid = blank ^ teeth
    r_bore = 0.5 * p["bore_diameter"]
    key = CrossSection.square((r_bore + p["keyway_depth"], p["keyway_width"])).translate(
        (0.0, -0.5 * p["keyway_width"]))
    tools = [_prism(_disc(r_bore, (0.0, 0.0), 64) + key, -_EPS, top + _EPS)]
    rho, angles = lightening_hole_centres(p)
    if int(p["lightening_hole_count"]):
        tools += [_rod_z(0.5 * p["lightening_hole_diameter"], _polar(rho, a), -_EPS, b + _EPS,
                         48) for a in angles]
    pitch, depth = g["pitch_angle"], g["tip"] - g["root"]
    for d in variant.damages:
        centre = d.index * pitch
        if d.name == "broken_tooth":
            cut = _sector(centre, 0.49 * pitch, g["tip"] - d.size * depth, g["tip"] + 2 * _EPS,
                          zigzag=0.08 * p["module"])
        else:   # worn_tips
            cut = _sector(centre, 2.5 * pitch, g["tip"] - d.size * p["module"],
                          g["tip"] + 2 * _EPS)
        tools.append(_prism(cut, -_EPS, b + _EPS))
    return _cut(solid, tools)


def _gear_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    g = gear_radii(p)
    sites = []
    for d in variant.damages:
        if d.name == "broken_tooth":
            r = g["tip"] - 0.2 * d.size * (g["tip"] - g["root"])
        else:
            r = g["tip"] - 0.4 * d.size * p["module"]
        sites.append(np.array([*_polar(r, d.index * g["pitch_angle"]), 0.5 * p["face_width"]]))
    return sites


# ---------------------------------------------------------------- shaft


def _shaft_profile(p: dict[str, float]) -> list[tuple[float, float]]:
    """(radius, axial) outline: end chamfers, shoulder chamfers, relief grooves in the smaller
    section at every shoulder."""
    sections = shaft_sections(p)
    c, gw, gd = p["chamfer"], p["groove_width"], p["groove_depth"]
    x_start, r0 = sections[0][0], sections[0][2]
    pts = [(0.0, x_start), (r0 - c, x_start), (r0, x_start + c)]
    for (_, x_s, r_a), (_, _, r_b) in zip(sections[:-1], sections[1:]):
        cs = min(c, 0.4 * abs(r_b - r_a))
        if r_b > r_a:       # stepping up towards the collar: groove in the section before
            pts += [(r_a, x_s - gw), (r_a - gd, x_s - gw), (r_a - gd, x_s), (r_b - cs, x_s),
                    (r_b, x_s + cs)]
        else:               # stepping down: groove in the section after
            pts += [(r_a, x_s - cs), (r_a - cs, x_s), (r_b - gd, x_s), (r_b - gd, x_s + gw),
                    (r_b, x_s + gw)]
    x_end, r_n = sections[-1][1], sections[-1][2]
    pts += [(r_n, x_end - c), (r_n - c, x_end), (0.0, x_end)]
    return pts


def _shaft(p: dict[str, float], variant: PartVariant) -> Manifold:
    sections = shaft_sections(p)
    solid = _section(_shaft_profile(p)).revolve(_ROUND)
    solid = solid.rotate((0.0, 90.0, 0.0))            # axis z -> x
    # rotate((0, 90, 0)) maps (x, y, z) -> (z, y, -x): the profile's axial coordinate is now x
    r_end = sections[-1][2]
    k0, k1 = shaft_keyway(p)
    kw, kd = p["keyway_width"], p["keyway_depth"]
    key = _stadium((k0 + 0.5 * kw, 0.0), (k1 - 0.5 * kw, 0.0), 0.5 * kw)
    tools = [_prism(key, r_end - kd, r_end + _EPS)]
    for d in variant.damages:
        if d.name == "worn_journal":
            x0, x1, r = sections[d.index]
            mid, half = 0.5 * (x0 + x1), 0.2 * (x1 - x0)
            ring = (CrossSection.circle(r + _EPS, _ROUND)
                    - CrossSection.circle(r - d.size, _ROUND)).extrude(2 * half)
            tools.append(ring.translate((0.0, 0.0, -half)).rotate((0.0, 90.0, 0.0))
                         .translate((mid, 0.0, 0.0)))
        elif d.name == "chipped_end":
            x = sections[0][0] if d.index == 0 else sections[-1][1]
            r = sections[0][2] if d.index == 0 else r_end
            inward = 1.0 if d.index == 0 else -1.0
            centre = np.array([x + inward * 0.5 * p["chamfer"], r - 0.5 * p["chamfer"], 0.0])
            tools.append(_chunk(centre, d.size, d.index))
        elif d.name == "wallowed_keyway":
            side = 1.0 if d.index == 1 else -1.0
            y0, y1 = sorted((side * (0.5 * kw - 0.1 * _MM), side * (0.5 * kw + d.size)))
            box = CrossSection.square((k1 - k0 - kw, y1 - y0)).translate((k0 + 0.5 * kw, y0))
            tools.append(_prism(box, r_end - 0.7 * kd, r_end + _EPS))
    return _cut(solid, tools)


def _shaft_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    sections = shaft_sections(p)
    k0, k1 = shaft_keyway(p)
    sites = []
    for d in variant.damages:
        if d.name == "worn_journal":
            x0, x1, r = sections[d.index]
            sites.append(np.array([0.5 * (x0 + x1), -(r - 0.5 * d.size), 0.0]))
        elif d.name == "chipped_end":
            x = sections[0][0] if d.index == 0 else sections[-1][1]
            r = sections[0][2] if d.index == 0 else sections[-1][2]
            inward = 1.0 if d.index == 0 else -1.0
            off = 0.5 * p["chamfer"] + 0.25 * d.size
            sites.append(np.array([x + inward * off, r - off, 0.0]))
        elif d.name == "wallowed_keyway":
            side = 1.0 if d.index == 1 else -1.0
            sites.append(np.array([0.5 * (k0 + k1), side * (0.5 * p["keyway_width"]
                                                            + 0.5 * d.size),
                                   sections[-1][2] - 0.35 * p["keyway_depth"]]))
    return sites


# ---------------------------------------------------------------- cover


def _cover(p: dict[str, float], variant: PartVariant) -> Manifold:
    lay = cover_layout(p)
    a, b, rc, ch = lay["a"], lay["b"], lay["corner_radius"], lay["chamfer"]
    h, w, rim_t = p["height"], p["wall"], p["rim_thickness"]
    lower = _prism(_section(rounded_rect(a, b, rc)), 0.5 * rim_t, h - ch)
    upper = _prism(_section(rounded_rect(a - ch, b - ch, rc - ch)), h - ch, h)
    parts = [Manifold.batch_hull([lower, upper])]
    r_lug = lay["lug_radius"]
    rim = _section(rounded_rect(*lay["rim"]))
    for centre, normal in zip(lay["lugs"], lay["lug_normals"]):
        rim = rim + CrossSection.batch_hull([_disc(r_lug, tuple(centre), 48),
                                             _disc(r_lug, tuple(centre - 1.5 * r_lug * normal),
                                                   48)])
    parts.append(_prism(rim, 0.0, rim_t))
    missing = {d.index for d in variant.of("missing_rib")}
    rt, n = p["rib_thickness"], int(p["rib_count"])
    z0, z_rib = h - _SHALLOW, h + p["rib_height"]
    for k, x in enumerate(lay["ribs_x"]):
        if k not in missing:
            half = lay["rib_half_length"]
            rib = CrossSection.square((rt, 2 * half)).translate((x - 0.5 * rt, -half))
            parts.append(_prism(rib, z0, z_rib))
    if int(p["rib_pattern"]) == 1 and n not in missing:
        half = lay["long_rib_half_length"]
        rib = CrossSection.square((2 * half, rt)).translate((-half, -0.5 * rt))
        parts.append(_prism(rib, z0, z_rib))
    parts.append(_rod_z(0.5 * p["boss_diameter"], (0.0, 0.0), z0, h + p["boss_height"], 48))
    solid = _union(parts)
    tools = [_prism(_section(rounded_rect(a - w, b - w, rc - w)), -_EPS, h - w)]
    tools.append(_rod_z(0.35 * p["boss_diameter"], (0.0, 0.0), h - w - _EPS,
                        h + p["boss_height"] + _EPS))
    tools += [_rod_z(0.5 * p["lug_hole_diameter"], tuple(c), -_EPS, rim_t + _EPS)
              for c in lay["lugs"]]
    for d in variant.of("broken_lug"):
        region = _break_beyond(lay["lugs"][d.index], lay["lug_normals"][d.index], r_lug + _EPS,
                               2 * r_lug)
        tools.append(_prism(region, -_EPS, rim_t + _EPS))
    corners, _ = corner_points(a - 0.5 * ch, b - 0.5 * ch, rc - 0.5 * ch)
    tools += [_chunk(np.array([*corners[d.index], h - 0.5 * ch]), d.size, d.index)
              for d in variant.of("chipped_edge")]
    return _cut(solid, tools)


def _cover_sites(p: dict[str, float], variant: PartVariant) -> list[np.ndarray]:
    lay = cover_layout(p)
    h, n, r_boss = p["height"], int(p["rib_count"]), 0.5 * p["boss_diameter"]
    z_rib = h + 0.5 * p["rib_height"]
    sites = []
    for d in variant.damages:
        if d.name == "broken_lug":
            xy = lay["lugs"][d.index] + 0.75 * lay["lug_radius"] * lay["lug_normals"][d.index]
            sites.append(np.array([xy[0], xy[1], 0.5 * p["rim_thickness"]]))
        elif d.name == "missing_rib" and d.index < n:
            y = 0.5 * (lay["rib_half_length"] + r_boss)
            sites.append(np.array([lay["ribs_x"][d.index], y, z_rib]))
        elif d.name == "missing_rib":
            x_last = lay["ribs_x"][-1] + 0.5 * p["rib_thickness"]
            sites.append(np.array([0.5 * (x_last + lay["long_rib_half_length"]), 0.0, z_rib]))
        elif d.name == "chipped_edge":
            ch = lay["chamfer"]
            corners, normals = corner_points(lay["a"] - 0.5 * ch, lay["b"] - 0.5 * ch,
                                             lay["corner_radius"] - 0.5 * ch)
            off = min(0.2 * d.size, 0.25 * p["wall"])
            xy = corners[d.index] - off * normals[d.index]
            sites.append(np.array([xy[0], xy[1], h - 0.5 * ch - off]))
    return sites


# ---------------------------------------------------------------- public builders

BUILDERS: dict[str, Callable[[dict[str, float], PartVariant], Manifold]] = {
    "bracket": _bracket, "housing": _housing, "flange": _flange, "gear": _gear,
    "shaft": _shaft, "cover": _cover,
}
"""One solid builder per kind: (parameters, variant) -> manifold in the build frame."""

_SITES: dict[str, Callable[[dict[str, float], PartVariant], list[np.ndarray]]] = {
    "bracket": _bracket_sites, "housing": _housing_sites, "flange": _flange_sites,
    "gear": _gear_sites, "shaft": _shaft_sites, "cover": _cover_sites,
}


def damage_sites(spec: PartSpec) -> list[np.ndarray]:
    """One point per damage (build frame) that the pristine part holds and the damage takes
    away: inside the chunk, tooth, lug, boss or rib that is gone, or (bent upright) inside
    the upright where it stood. Tests use it to check each damage is where it says."""
    check_parameters(spec.kind, spec.parameters)
    check_variant(spec.kind, spec.variant, spec.parameters)
    return _SITES[spec.kind](spec.parameters, spec.variant)


def build_part_solid(spec: PartSpec) -> Manifold:
    """The part as one manifold solid in its build frame (checked parameters and damage)."""
    check_parameters(spec.kind, spec.parameters)
    check_variant(spec.kind, spec.variant, spec.parameters)
    return BUILDERS[spec.kind](spec.parameters, spec.variant)


def build_part_mesh(spec: PartSpec) -> trimesh.Trimesh:
    """The part as one watertight mesh, bounding-box centre at the origin.

    ``metadata["build_translation"]`` holds the shift applied to the build frame (add it to
    a damage site to find it in the mesh); ``metadata["seed"]`` and ``["kind"]`` name it.
    """
    mesh = _to_trimesh(build_part_solid(spec))
    shift = -mesh.bounds.mean(axis=0)
    mesh.apply_translation(shift)
    mesh.metadata["build_translation"] = shift.tolist()
    mesh.metadata["seed"] = int(spec.seed)
    mesh.metadata["kind"] = spec.kind
    return mesh
