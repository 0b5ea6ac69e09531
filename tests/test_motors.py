"""Tests of the procedural starter-motor generator (viewplan_ros.core.motors)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from viewplan_ros.core import motors as M

SEED = 11


def _pristine(seed: int = SEED) -> M.MotorSpec:
    return M.sample_motor_spec(seed, variant_probability=0.0)


def _with_variant(variant: M.MotorVariant, seed: int = SEED) -> M.MotorSpec:
    return M.MotorSpec(seed=seed, parameters=dict(_pristine(seed).parameters), variant=variant)


def _assembly_point(mesh: trimesh.Trimesh, point: np.ndarray) -> np.ndarray:
    """Map an assembly-frame point into the centred motor mesh."""
    return point + np.asarray(mesh.metadata["assembly_translation"])


@pytest.fixture(scope="module")
def pristine_mesh() -> trimesh.Trimesh:
    return M.build_motor_mesh(_pristine())


def test_counts_of_parameters_and_components():
    names = [p.name for p in M.PARAMETERS]
    assert len(names) == 28 and len(set(names)) == 28
    assert len(M.COMPONENTS) == 9 and len(set(M.COMPONENTS)) == 9
    assert set(M.MISSABLE_COMPONENTS) <= set(M.COMPONENTS)
    assert "yoke" not in M.MISSABLE_COMPONENTS
    for spec in M.PARAMETERS:
        assert spec.low < spec.high and spec.unit and spec.description


def test_sampled_parameters_respect_limits_and_relations():
    limits = {p.name: p for p in M.PARAMETERS}
    for seed in range(200):
        spec = M.sample_motor_spec(seed)
        params = spec.parameters
        assert set(params) == set(limits)
        for name, value in params.items():
            assert limits[name].low <= value <= limits[name].high, (seed, name, value)
        assert params["pinion_teeth"] == round(params["pinion_teeth"])
        assert params["flange_ear_count"] in (2.0, 3.0)
        for relation in M.RELATIONS:
            assert relation.holds(params), (seed, relation.name)
        assert 0.150 <= M.overall_length(params) <= 0.250
        assert params["solenoid_diameter"] < params["yoke_diameter"]
        assert params["pinion_tip_diameter"] < params["nose_diameter"]
        assert params["flange_bolt_hole_diameter"] < params["flange_ear_width"]
        M.check_parameters(params)
        M.check_variant(spec.variant, params)


def test_sampling_is_deterministic_and_draws_variants():
    assert M.sample_motor_spec(5).to_dict() == M.sample_motor_spec(5).to_dict()
    damaged = [not M.sample_motor_spec(s, 0.5).variant.is_pristine for s in range(60)]
    assert 10 < sum(damaged) < 50
    assert all(M.sample_motor_spec(s, 0.0).variant.is_pristine for s in range(20))
    assert not any(M.sample_motor_spec(s, 1.0).variant.is_pristine for s in range(20))
    # parameters do not depend on the variant probability
    assert M.sample_motor_spec(9, 0.0).parameters == M.sample_motor_spec(9, 1.0).parameters
    with pytest.raises(ValueError, match="variant_probability"):
        M.sample_motor_spec(1, 1.5)


def test_same_seed_gives_identical_mesh():
    a, spec_a = M.generate_motor(21, variant_probability=1.0)
    b, spec_b = M.generate_motor(21, variant_probability=1.0)
    assert spec_a.to_dict() == spec_b.to_dict()
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.faces, b.faces)


def test_different_seeds_give_different_meshes():
    a, _ = M.generate_motor(1, variant_probability=0.0)
    b, _ = M.generate_motor(2, variant_probability=0.0)
    assert a.vertices.shape != b.vertices.shape or not np.allclose(a.vertices, b.vertices)
    assert not np.allclose(a.extents, b.extents)


@pytest.mark.parametrize("seed", [0, 3, 8, 14, 27, 33, 40, 51, 66, 72, 85, 99])
def test_mesh_watertight_centred_and_realistic(seed):
    mesh, spec = M.generate_motor(seed, variant_probability=0.5)
    assert mesh.is_watertight and mesh.is_volume
    assert mesh.body_count == 1
    assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
    x_len, width, height = mesh.extents
    assert 0.150 <= x_len <= 0.250
    yoke_d = spec.parameters["yoke_diameter"]
    assert 0.070 <= yoke_d <= 0.100
    assert yoke_d <= width <= 0.25 and yoke_d <= height <= 0.25
    assert 5_000 <= len(mesh.faces) <= 60_000
    # the motor axis is +x: the yoke cross-section is a circle in the y-z plane
    yoke = M.build_component_meshes(spec)["yoke"]
    assert yoke.extents[0] == pytest.approx(spec.parameters["yoke_length"] + 1e-3, rel=1e-6)


def test_component_meshes_are_volumes_and_probes_are_inside_their_part():
    spec = _pristine()
    parts = M.build_component_meshes(spec)
    assert tuple(parts) == M.COMPONENTS
    probes = M.probe_points(spec.parameters)
    for name, part in parts.items():
        assert part.is_volume, name
    for key, point in probes.items():
        owner = key if key in parts else "mounting_flange"
        inside = {name: bool(part.contains([point])[0]) for name, part in parts.items()}
        assert inside[owner], key
        assert sum(inside.values()) == 1, (key, inside)


@pytest.mark.parametrize("missing", [
    ("solenoid", "terminal_studs"), ("terminal_studs",), ("pinion",), ("through_bolts",),
    ("brush_holder_cover",),
])
def test_missing_parts_are_really_absent(missing, pristine_mesh):
    spec = _with_variant(M.MotorVariant(missing=missing))
    parts = M.build_component_meshes(spec)
    assert not set(missing) & set(parts)
    assert len(parts) == 9 - len(missing)
    mesh = M.build_motor_mesh(spec)
    assert mesh.is_watertight
    assert mesh.volume < pristine_mesh.volume
    probes = M.probe_points(spec.parameters)
    for name in missing:
        assert pristine_mesh.contains([_assembly_point(pristine_mesh, probes[name])])[0]
        assert not mesh.contains([_assembly_point(mesh, probes[name])])[0], name
    for name in parts:  # everything else is still there
        assert mesh.contains([_assembly_point(mesh, probes[name])])[0], name


def test_broken_flange_ear_removes_geometry(pristine_mesh):
    params = _pristine().parameters
    ears = int(params["flange_ear_count"])
    spec = _with_variant(M.MotorVariant(broken_flange_ears=(0,)))
    mesh = M.build_motor_mesh(spec)
    assert mesh.is_watertight
    probes = M.probe_points(params)
    for i in range(ears):
        point = probes[f"mounting_flange_ear_{i}"]
        assert pristine_mesh.contains([_assembly_point(pristine_mesh, point)])[0]
        assert mesh.contains([_assembly_point(mesh, point)])[0] == (i != 0), i
    flange = M.build_component_meshes(spec)["mounting_flange"]
    whole = M.build_component_meshes(_pristine())["mounting_flange"]
    assert flange.volume < whole.volume - 1e-7
    assert flange.is_volume


def test_dents_move_yoke_vertices_inward(pristine_mesh):
    params = _pristine().parameters
    r_y = params["yoke_diameter"] / 2
    x_frac, angle, depth, radius = 0.5, -math.pi / 2, 0.003, 0.012
    spec = _with_variant(M.MotorVariant(dents=((x_frac, angle, depth, radius),)))
    yoke = M.build_component_meshes(spec)["yoke"]
    plain = M.build_component_meshes(_pristine())["yoke"]
    assert len(plain.vertices) >= 5000  # dense enough to carry a dent
    assert np.array_equal(yoke.faces, plain.faces)
    r_new = np.hypot(yoke.vertices[:, 1], yoke.vertices[:, 2])
    r_old = np.hypot(plain.vertices[:, 1], plain.vertices[:, 2])
    moved = r_old - r_new
    assert moved.min() >= -1e-12  # never outward
    assert moved.max() == pytest.approx(depth, rel=0.1)
    centre_x = -params["yoke_length"] + x_frac * params["yoke_length"]
    deepest = yoke.vertices[np.argmax(moved)]
    assert deepest[0] == pytest.approx(centre_x, abs=3e-3)
    assert math.atan2(deepest[2], deepest[1]) == pytest.approx(angle, abs=0.05)
    far = np.abs(plain.vertices[:, 0] - centre_x) > radius + 1e-6
    assert np.all(moved[far] == 0)
    # the merged mesh shows the dent too
    mesh = M.build_motor_mesh(spec)
    assert mesh.is_watertight

    def near_dent_radii(m: trimesh.Trimesh) -> np.ndarray:
        v = m.vertices - np.asarray(m.metadata["assembly_translation"])
        close = (np.abs(v[:, 0] - centre_x) < radius) & (
            np.abs(np.arctan2(v[:, 2], v[:, 1]) - angle) < radius / r_y)
        return np.hypot(v[close, 1], v[close, 2])

    assert near_dent_radii(mesh).min() < r_y - 0.8 * depth
    assert near_dent_radii(pristine_mesh).min() > r_y - 1e-4


def test_check_parameters_rejects_violations():
    good = dict(_pristine().parameters)
    M.check_parameters(good)
    bad = dict(good)
    bad["flange_ear_width"] = 0.014
    bad["flange_bolt_hole_diameter"] = 0.0135  # within its limits, but wider than ear - 6 mm
    failing = [r.name for r in M.RELATIONS if not r.holds(bad)]
    assert "bolt_hole_in_ear" in failing
    with pytest.raises(ValueError, match=failing[0]):
        M.check_parameters(bad)
    for seed in range(100):  # a cap longer than a quarter of the solenoid, alone
        only = dict(_pristine(seed).parameters)
        only["solenoid_cap_length"] = 0.26 * only["solenoid_length"]
        if only["solenoid_cap_length"] <= 0.020:
            break
    else:
        pytest.fail("no seed with a short enough solenoid")
    assert [r.name for r in M.RELATIONS if not r.holds(only)] == ["solenoid_cap_short"]
    with pytest.raises(ValueError, match="solenoid_cap_short"):
        M.check_parameters(only)
    with pytest.raises(ValueError, match="yoke_diameter"):
        M.check_parameters({**good, "yoke_diameter": 0.2})
    with pytest.raises(ValueError, match="pinion_teeth"):
        M.check_parameters({**good, "pinion_teeth": 10.5})
    missing = dict(good)
    del missing["nose_length"]
    with pytest.raises(ValueError, match="nose_length"):
        M.check_parameters(missing)


def test_check_parameters_names_overall_length():
    for seed in range(100):
        stretched = {**_pristine(seed).parameters, "nose_length": 0.040, "pinion_length": 0.025,
                     "end_cap_length": 0.030, "brush_cover_length": 0.020}
        failing = [r.name for r in M.RELATIONS if not r.holds(stretched)]
        if failing == ["overall_length"]:
            assert M.overall_length(stretched) > 0.250
            with pytest.raises(ValueError, match="overall_length"):
                M.check_parameters(stretched)
            return
    pytest.fail("no seed gave a motor that could be stretched past 250 mm alone")


def test_variant_validation():
    params = _pristine().parameters
    with pytest.raises(ValueError, match="yoke"):
        M.check_variant(M.MotorVariant(missing=("yoke",)), params)
    with pytest.raises(ValueError, match="terminal_studs"):
        M.check_variant(M.MotorVariant(missing=("solenoid",)), params)
    with pytest.raises(ValueError, match="ear"):
        M.check_variant(M.MotorVariant(broken_flange_ears=(5,)), params)
    with pytest.raises(ValueError, match="depth"):
        M.check_variant(M.MotorVariant(dents=((0.5, 0.0, 0.02, 0.01),)), params)
    with pytest.raises(ValueError, match="yoke"):
        M.build_motor_mesh(_with_variant(M.MotorVariant(missing=("yoke",))))


def test_spec_round_trips_through_json():
    spec = M.sample_motor_spec(4, variant_probability=1.0)
    text = json.dumps(spec.to_dict())
    back = M.MotorSpec.from_dict(json.loads(text))
    assert back == spec
    assert isinstance(back.variant.missing, tuple)
    assert all(isinstance(d, tuple) for d in back.variant.dents)


def test_write_motor_set(tmp_path):
    manifest_path = M.write_motor_set(tmp_path / "set", count=3, seed=7, progress=False)
    assert manifest_path == tmp_path / "set" / "manifest.json"
    records = json.loads(manifest_path.read_text())
    assert [r["file"] for r in records] == ["motor_0000.stl", "motor_0001.stl", "motor_0002.stl"]
    assert sorted(p.name for p in manifest_path.parent.glob("*.stl")) == [
        r["file"] for r in records]
    assert len({r["seed"] for r in records}) == 3
    for index, record in enumerate(records):
        assert record["seed"] == M.motor_seed(7, index)
        raw = (manifest_path.parent / record["file"]).read_bytes()
        assert not raw.startswith(b"solid")  # binary STL
        loaded = trimesh.load(manifest_path.parent / record["file"], force="mesh")
        assert len(loaded.faces) == record["triangle_count"]
        assert np.allclose(loaded.extents, record["extents"], atol=1e-6)
        spec = M.MotorSpec.from_dict(record)
        assert spec.to_dict() == M.sample_motor_spec(record["seed"], 0.3).to_dict()
        rebuilt = M.build_motor_mesh(spec)
        assert len(rebuilt.faces) == record["triangle_count"]
    with pytest.raises(ValueError, match="count"):
        M.write_motor_set(tmp_path / "none", count=0, seed=1, progress=False)
