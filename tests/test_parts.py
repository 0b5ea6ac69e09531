"""Tests of the mechanical-part family (viewplan_ros.core.parts), the object-family registry,
augmentation and the shared-mesh guard of the object sets (viewplan_ros.learning.objects)."""
from __future__ import annotations

import json
import math
import time
from functools import lru_cache

import numpy as np
import pytest
import trimesh
from manifold3d import Manifold

from viewplan_ros.core import parts as P
from viewplan_ros.core.motors import motor_seed
from viewplan_ros.learning import objects as O  # noqa: E741 (as P for parts)

MM = 1e-3
UNITS = {"m", "rad", "count", "choice", "1"}


@lru_cache(maxsize=None)
def _pristine(kind: str, seed: int = 0) -> P.PartSpec:
    return P.sample_part_spec(seed, variant_probability=0.0, kind=kind)


@lru_cache(maxsize=None)
def _pristine_mesh(kind: str, seed: int = 0) -> trimesh.Trimesh:
    return P.build_part_mesh(_pristine(kind, seed))


def _damageable(kind: str, damage: str) -> P.PartSpec:
    """The first pristine part of a kind (by seed) that this damage can hit."""
    spec = next(d for d in P.DAMAGES[kind] if d.name == damage)
    for seed in range(200):
        pristine = _pristine(kind, seed)
        if spec.possible(pristine.parameters):
            return pristine
    raise AssertionError(f"no {kind} in 200 seeds that {damage} can hit")


def _with(spec: P.PartSpec, *damages: P.Damage) -> P.PartSpec:
    return P.PartSpec(spec.seed, spec.kind, dict(spec.parameters), P.PartVariant(damages))


def _in_mesh(mesh: trimesh.Trimesh, point: np.ndarray) -> bool:
    return bool(mesh.contains([point + np.asarray(mesh.metadata["build_translation"])])[0])


ALL_DAMAGES = [(kind, d.name) for kind in P.KINDS for d in P.DAMAGES[kind]]


# ---------------------------------------------------------------- tables


def test_tables_cover_every_kind_with_limits_and_units():
    assert len(P.KINDS) >= 5 and len(set(P.KINDS)) == len(P.KINDS)
    for table in (P.PARAMETERS, P.RELATIONS, P.DAMAGES, P.BUILDERS):
        assert tuple(table) == P.KINDS
    counts = {kind: len(P.PARAMETERS[kind]) for kind in P.KINDS}
    assert counts == {"bracket": 14, "housing": 21, "flange": 11, "gear": 11, "shaft": 13,
                      "cover": 15}
    for kind in P.KINDS:
        names = [p.name for p in P.PARAMETERS[kind]]
        assert len(set(names)) == len(names), kind
        for spec in P.PARAMETERS[kind]:
            assert spec.low < spec.high and spec.unit in UNITS and spec.description, spec
            if spec.unit == "m":    # metres, not millimetres: nothing beyond the size limit
                assert 0.0 <= spec.low and spec.high <= P.SIZE_LIMITS[1], spec
            if spec.unit in ("count", "choice"):
                assert spec.low == int(spec.low) and spec.high == int(spec.high), spec
        relation_names = [r.name for r in P.RELATIONS[kind]]
        assert len(relation_names) >= 8 and len(set(relation_names)) == len(relation_names)
        assert "overall_size" in relation_names
        assert len(P.DAMAGES[kind]) >= 2
    assert P.SIZE_LIMITS == (0.060, 0.250)


def test_sampled_parameters_respect_limits_and_relations():
    kinds = []
    for seed in range(200):
        spec = P.sample_part_spec(seed)
        kinds.append(spec.kind)
        limits = {p.name: p for p in P.PARAMETERS[spec.kind]}
        params = spec.parameters
        assert set(params) == set(limits)
        for name, value in params.items():
            assert limits[name].low <= value <= limits[name].high, (seed, name, value)
            if limits[name].unit in ("count", "choice"):
                assert value == round(value), (seed, name, value)
        for relation in P.RELATIONS[spec.kind]:
            assert relation.holds(params), (seed, spec.kind, relation.name)
        assert P.SIZE_LIMITS[0] <= max(P.part_extents(spec.kind, params)) <= P.SIZE_LIMITS[1]
        P.check_parameters(spec.kind, params)
        P.check_variant(spec.kind, spec.variant, params)
    counts = {kind: kinds.count(kind) for kind in P.KINDS}
    assert min(counts.values()) >= 15, counts     # drawn uniformly over the kinds


def test_kind_is_drawn_from_the_seed_or_forced():
    drawn = P.sample_part_spec(12)
    assert P.sample_part_spec(12, kind=drawn.kind).to_dict() == drawn.to_dict()
    assert {P.sample_part_spec(12, kind=k).kind for k in P.KINDS} == set(P.KINDS)
    assert P.sample_part_spec(5).to_dict() == P.sample_part_spec(5).to_dict()
    assert P.sample_part_spec(9, 0.0).parameters == P.sample_part_spec(9, 1.0).parameters
    damaged = [not P.sample_part_spec(s, 0.5).variant.is_pristine for s in range(60)]
    assert 10 < sum(damaged) < 50
    assert not any(P.sample_part_spec(s, 1.0).variant.is_pristine for s in range(20))
    with pytest.raises(ValueError, match="variant_probability"):
        P.sample_part_spec(1, 1.5)
    with pytest.raises(ValueError, match="kind"):
        P.sample_part_spec(1, kind="sprocket")


# ---------------------------------------------------------------- meshes


@pytest.mark.parametrize("kind", P.KINDS)
def test_pristine_parts_are_watertight_centred_and_in_size(kind):
    for seed in range(4):
        spec = _pristine(kind, seed)
        start = time.perf_counter()
        mesh = P.build_part_mesh(spec)
        assert time.perf_counter() - start < 0.5
        assert mesh.is_watertight and mesh.is_volume and mesh.body_count == 1
        assert mesh.volume > 0
        assert np.allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
        assert np.allclose(mesh.extents, P.part_extents(kind, spec.parameters), atol=1e-6)
        assert P.SIZE_LIMITS[0] - 1e-6 <= mesh.extents.max() <= P.SIZE_LIMITS[1] + 1e-6
        assert 500 <= len(mesh.faces) <= 60_000
        assert mesh.metadata["kind"] == kind


@pytest.mark.parametrize("kind,damage", ALL_DAMAGES)
def test_every_damage_builds_and_removes_what_it_says(kind, damage):
    pristine = _damageable(kind, damage)
    spec = next(d for d in P.DAMAGES[kind] if d.name == damage)
    low, high = spec.size_range(pristine.parameters)
    count = spec.count(pristine.parameters)
    whole = P.build_part_mesh(pristine)
    for index, size in ((0, low), (count - 1, high)):
        damaged = _with(pristine, P.Damage(damage, index, size))
        start = time.perf_counter()
        mesh = P.build_part_mesh(damaged)
        assert time.perf_counter() - start < 0.5
        assert mesh.is_watertight and mesh.is_volume and mesh.body_count == 1, (index, size)
        assert 0.8 * P.SIZE_LIMITS[0] <= mesh.extents.max() <= P.SIZE_LIMITS[1]
        if damage == "bent_upright":        # bent, not broken: the volume stays
            assert mesh.volume == pytest.approx(whole.volume, rel=0.05)
            assert not np.allclose(mesh.extents, whole.extents, atol=1e-4)
        else:
            assert mesh.volume < whole.volume - 1e-10
        (site,) = P.damage_sites(damaged)
        assert _in_mesh(whole, site), (index, size)       # material there before ...
        assert not _in_mesh(mesh, site), (index, size)    # ... and gone with the damage


def test_broken_tooth_takes_material_at_that_tooth_only():
    pristine = _pristine("gear", 3)
    p = pristine.parameters
    teeth, module = int(p["teeth"]), p["module"]
    tip = 0.5 * module * (teeth + 2)
    broken = _with(pristine, P.Damage("broken_tooth", 2, 0.9))

    def near(spec: P.PartSpec, tooth: int) -> float:
        angle = 2 * math.pi * tooth / teeth
        ball = Manifold.sphere(1.5 * module, 24).translate(
            (tip * math.cos(angle), tip * math.sin(angle), 0.5 * p["face_width"]))
        return (P.build_part_solid(spec) ^ ball).volume()

    assert near(broken, 2) < 0.5 * near(pristine, 2)
    for other in (0, teeth // 2):
        assert near(broken, other) == pytest.approx(near(pristine, other), rel=1e-9)


def test_combined_damage_stays_one_watertight_volume():
    for seed in range(30):
        mesh, spec = P.generate_part(seed, variant_probability=1.0)
        assert not spec.variant.is_pristine
        assert mesh.is_watertight and mesh.is_volume and mesh.body_count == 1, (
            seed, spec.kind, spec.variant.to_dict())


def test_same_seed_gives_identical_mesh_and_different_seeds_differ():
    a, spec_a = P.generate_part(21, variant_probability=1.0)
    b, spec_b = P.generate_part(21, variant_probability=1.0)
    assert spec_a.to_dict() == spec_b.to_dict()
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    for kind in ("gear", "housing"):
        c, _ = P.generate_part(1, 0.0, kind=kind)
        d, _ = P.generate_part(2, 0.0, kind=kind)
        assert c.vertices.shape != d.vertices.shape or not np.allclose(c.vertices, d.vertices)
        assert not np.allclose(c.extents, d.extents)


def test_check_parameters_names_limits_and_relations():
    good = dict(_pristine("flange").parameters)
    P.check_parameters("flange", good)
    crowded = {**good, "hole_count": 12.0}
    crowded["hole_diameter"] = 0.5 * crowded["hole_circle_diameter"] * math.sin(math.pi / 12)
    assert "hole_ligament" in [r.name for r in P.RELATIONS["flange"] if not r.holds(crowded)]
    with pytest.raises(ValueError, match="relation"):
        P.check_parameters("flange", crowded)
    shaft = dict(_pristine("shaft").parameters)
    deep = {**shaft, "keyway_depth": 0.7 * shaft["keyway_width"] + 1e-6}
    assert [r.name for r in P.RELATIONS["shaft"] if not r.holds(deep)] == [
        "keyway_depth_to_width"]
    with pytest.raises(ValueError, match="keyway_depth_to_width"):
        P.check_parameters("shaft", deep)
    with pytest.raises(ValueError, match="outer_diameter"):
        P.check_parameters("flange", {**good, "outer_diameter": 0.4})
    with pytest.raises(ValueError, match="whole number"):
        P.check_parameters("flange", {**good, "hole_count": 6.5})
    missing = dict(good)
    del missing["chamfer"]
    with pytest.raises(ValueError, match="chamfer"):
        P.check_parameters("flange", missing)
    with pytest.raises(ValueError, match="unknown"):
        P.check_parameters("flange", {**good, "teeth": 20.0})
    with pytest.raises(ValueError, match="kind"):
        P.check_parameters("sprocket", good)


def test_variant_validation():
    gear = _pristine("gear").parameters
    teeth = int(gear["teeth"])
    with pytest.raises(ValueError, match="unknown damage"):
        P.check_variant("gear", P.PartVariant((P.Damage("dent"),)), gear)
    with pytest.raises(ValueError, match="index"):
        P.check_variant("gear", P.PartVariant((P.Damage("broken_tooth", teeth, 0.5),)), gear)
    with pytest.raises(ValueError, match="size"):
        P.check_variant("gear", P.PartVariant((P.Damage("broken_tooth", 0, 1.5),)), gear)
    with pytest.raises(ValueError, match="twice"):
        P.check_variant("gear", P.PartVariant((P.Damage("broken_tooth", 1, 0.5),
                                               P.Damage("broken_tooth", 1, 0.6))), gear)
    gusseted = next(s for s in range(100)
                    if _pristine("bracket", s).parameters["gusset_count"] > 0)
    with pytest.raises(ValueError, match="apply"):
        P.check_variant("bracket", P.PartVariant((P.Damage("bent_upright", 0, 0.1),)),
                        _pristine("bracket", gusseted).parameters)
    with pytest.raises(ValueError, match="size"):
        P.build_part_mesh(_with(_pristine("gear"), P.Damage("worn_tips", 0, 2.0)))


def test_spec_round_trips_through_json():
    spec = P.sample_part_spec(4, variant_probability=1.0)
    back = P.PartSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec
    assert all(isinstance(d, P.Damage) for d in back.variant.damages)


# ---------------------------------------------------------------- sets on disk, CLI


def test_generate_parts_cli_writes_stls_and_a_manifest(tmp_path):
    from viewplan_ros.cli import main

    out = tmp_path / "parts"
    assert main(["generate-parts", "--count", "3", "--seed", "7", "--out", str(out),
                 "--quiet"]) == 0
    records = json.loads((out / "manifest.json").read_text())
    assert [r["file"] for r in records] == ["part_0000.stl", "part_0001.stl", "part_0002.stl"]
    assert sorted(p.name for p in out.glob("*.stl")) == [r["file"] for r in records]
    for index, record in enumerate(records):
        assert record["seed"] == P.part_seed(7, index)
        assert record["kind"] in P.KINDS and record["watertight"]
        raw = (out / record["file"]).read_bytes()
        assert not raw.startswith(b"solid")  # binary STL
        loaded = trimesh.load(out / record["file"], force="mesh")
        assert len(loaded.faces) == record["triangle_count"]
        assert np.allclose(loaded.extents, record["extents"], atol=1e-6)
        spec = P.PartSpec.from_dict(record)
        assert spec.to_dict() == P.sample_part_spec(record["seed"], 0.3).to_dict()
    assert main(["generate-parts", "--count", "2", "--out", str(tmp_path / "g"), "--kind",
                 "gear", "--variant-probability", "1", "--quiet"]) == 0
    gears = json.loads((tmp_path / "g" / "manifest.json").read_text())
    assert [r["kind"] for r in gears] == ["gear", "gear"]
    assert all(r["variant"]["damages"] for r in gears)
    assert main(["generate-parts", "--count", "1", "--out", str(tmp_path / "x"), "--kind",
                 "sprocket"]) == 2
    assert main(["generate-parts", "--count", "1", "--out", str(tmp_path / "x"),
                 "--variant-probability", "1.5"]) == 2
    with pytest.raises(SystemExit):
        main(["generate-parts", "--count", "0", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match="count"):
        P.write_part_set(tmp_path / "none", count=0, seed=1, progress=False)
    # a folder with a set in it (here the motors' manifest) is kept unless --overwrite
    (tmp_path / "motors").mkdir()
    (tmp_path / "motors" / "manifest.json").write_text("[]\n")
    argv = ["generate-parts", "--count", "1", "--out", str(tmp_path / "motors"), "--quiet"]
    assert main(argv) == 2 and (tmp_path / "motors" / "manifest.json").read_text() == "[]\n"
    assert not (tmp_path / "motors" / "part_0000.stl").exists()
    assert main(argv + ["--overwrite"]) == 0
    assert len(json.loads((tmp_path / "motors" / "manifest.json").read_text())) == 1
    # a smaller set over a larger one leaves none of the larger one's files
    assert main(["generate-parts", "--count", "1", "--seed", "7", "--out", str(out),
                 "--quiet", "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "part_0000.stl"]
    (tmp_path / "bare").mkdir()
    (tmp_path / "bare" / "motor_0000.stl").write_bytes(b"a motor")  # a set without manifest
    assert main(["generate-parts", "--count", "1", "--out", str(tmp_path / "bare"),
                 "--quiet"]) == 2
    # --overwrite replaces a set, never a user's own meshes nor another kind of manifest
    mine = tmp_path / "mine"
    mine.mkdir()
    for name in ("teapot_2024.stl", "riser_0001.stl"):
        (mine / name).write_bytes(b"my mesh")
    assert main(["generate-parts", "--count", "1", "--out", str(mine), "--quiet",
                 "--overwrite"]) == 0
    assert sorted(p.name for p in mine.iterdir()) == [
        "manifest.json", "part_0000.stl", "riser_0001.stl", "teapot_2024.stl"]
    dataset = tmp_path / "dataset"
    dataset.mkdir()
    (dataset / "manifest.json").write_text('{"samples": 8}\n')  # an SL dataset's
    with pytest.raises(ValueError, match="is not the manifest of a motor or part set"):
        P.write_part_set(dataset, count=1, seed=1, progress=False, overwrite=True)
    assert (dataset / "manifest.json").read_text() == '{"samples": 8}\n'


def test_part_seeds_are_stable_and_apart_from_motor_seeds():
    assert P.part_seed(0, 5) == P.part_seed(0, 5)
    seeds = {P.part_seed(0, i) for i in range(50)}
    assert len(seeds) == 50
    assert not seeds & {motor_seed(0, i) for i in range(50)}


# ---------------------------------------------------------------- object sets


def test_families_split_by_index_without_overlap_and_stably():
    assert set(O.FAMILIES) == {"motor", "part"}
    for fam in O.FAMILIES:
        train = O.object_split(fam, "train", 70)
        val = O.object_split(fam, "val", 15)
        test = O.object_split(fam, "test", 15)
        indices = [{o.index for o in s} for s in (train, val, test)]
        assert all(len(i) == n for i, n in zip(indices, (70, 15, 15)))
        assert not (indices[0] & indices[1] or indices[0] & indices[2] or indices[1] & indices[2])
        for split, specs in zip(O.SPLITS, (train, val, test)):
            assert all(O.split_of(o.index) == split and o.family == fam for o in specs)
        assert O.object_split(fam, "val", 15) == val
        assert O.object_split(fam, "val", 5) == val[:5]    # a set extends, never reshuffles
    assert O.motor_split("test", 3) == O.object_split("motor", "test", 3)
    assert [o.name for o in O.motor_split("val", 2, set_seed=4)] == ["motor_4_0014",
                                                                     "motor_4_0015"]
    assert [o.name for o in O.object_split("part", "train", 2, 3)] == ["part_3_0000",
                                                                       "part_3_0001"]
    part = O.object_split("part", "test", 1)[0].load()
    reference, _ = P.generate_part(P.part_seed(0, 17))
    assert np.array_equal(part.vertices, reference.vertices)
    with pytest.raises(ValueError, match="family"):
        O.object_split("robot", "train", 1)
    with pytest.raises(ValueError, match="split"):
        O.object_split("part", "holdout", 1)


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation R with b ~ a @ R.T (both centred on their means)."""
    a, b = a - a.mean(axis=0), b - b.mean(axis=0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def test_augmentation_is_deterministic_limited_centred_and_turns_the_part():
    mesh = _pristine_mesh("housing")
    aug = O.Augmentation(max_tilt_deg=8.0, scale_range=(0.85, 1.15))
    a, b = aug.apply(mesh, 11), aug.apply(mesh, 11)
    assert np.array_equal(a.vertices, b.vertices)
    assert not np.allclose(aug.apply(mesh, 12).vertices, a.vertices)
    assert a.is_watertight and a.is_volume
    assert np.allclose(a.bounds.mean(axis=0), 0.0, atol=1e-9)
    assert np.array_equal(mesh.vertices, _pristine_mesh("housing").vertices)  # input untouched
    for seed in range(50):
        draw = aug.draw(seed)
        assert all(0.85 <= s <= 1.15 for s in draw.scale)
        assert 0.0 <= draw.tilt <= math.radians(8.0) and 0.0 <= draw.pose_quantile < 1.0
    assert len({aug.draw(s).scale for s in range(10)}) == 10
    # yaw and scale alone: z keeps its scale exactly, the volume scales by the product
    flat = O.Augmentation(max_tilt_deg=0.0, resting_poses=False)
    turned = flat.apply(mesh, 3)
    sx, sy, sz = flat.draw(3).scale
    assert turned.extents[2] == pytest.approx(sz * mesh.extents[2], rel=1e-9)
    assert turned.volume == pytest.approx(sx * sy * sz * mesh.volume, rel=1e-9)
    # a rigid augmentation turns the part: recover the rotation from the vertices
    rigid = O.Augmentation(max_tilt_deg=10.0, scale_range=(1.0, 1.0), resting_poses=False)
    rot = _kabsch(mesh.vertices, rigid.apply(mesh, 5).vertices)
    draw = rigid.draw(5)
    tilt = math.degrees(math.acos(np.clip(rot[2, 2], -1.0, 1.0)))
    assert tilt == pytest.approx(math.degrees(draw.tilt), abs=1e-6) and tilt <= 10.0
    axis = [math.cos(draw.tilt_axis), math.sin(draw.tilt_axis), 0.0]
    expected = (trimesh.transformations.rotation_matrix(draw.yaw, [0.0, 0.0, 1.0])
                @ trimesh.transformations.rotation_matrix(draw.tilt, axis))[:3, :3]
    assert np.allclose(rot, expected, atol=1e-9)    # tilted, then turned about the vertical
    assert math.acos(np.clip((np.trace(rot) - 1) / 2, -1.0, 1.0)) > math.radians(1.0)
    with pytest.raises(ValueError, match="scale_range"):
        O.Augmentation(scale_range=(1.2, 0.9))
    with pytest.raises(ValueError, match="max_tilt_deg"):
        O.Augmentation(max_tilt_deg=120.0)


def test_resting_poses_put_the_part_on_a_stable_face():
    from scipy.spatial import Delaunay

    mesh = _pristine_mesh("bracket")
    downs = set()
    for seed in range(12):
        rested = O.Augmentation(max_tilt_deg=0.0, scale_range=(1.0, 1.0)).apply(mesh, seed)
        rot = _kabsch(mesh.vertices, rested.vertices)
        downs.add(tuple(np.round(rot.T @ np.array([0.0, 0.0, -1.0]), 3)))
        low = rested.vertices[:, 2].min()
        contact = rested.vertices[rested.vertices[:, 2] < low + 1e-7, :2]
        # at rest on a face: the centre of mass lies over the contact polygon
        assert Delaunay(contact).find_simplex(rested.center_mass[:2]) >= 0, seed
    assert len(downs) >= 2      # more than the one pose it was built in
    plain = O.Augmentation(max_tilt_deg=0.0, scale_range=(1.0, 1.0), resting_poses=False)
    rot = _kabsch(mesh.vertices, plain.apply(mesh, 4).vertices)
    assert rot[2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)     # only turned about z


def test_augmented_object_sets():
    aug = O.Augmentation()
    specs = O.object_split("part", "train", 2, augment=aug, copies=2)
    assert [s.name for s in specs] == ["part_0_0000_aug0", "part_0_0000_aug1",
                                       "part_0_0001_aug0", "part_0_0001_aug1"]
    assert len({s.augment_seed for s in specs}) == 4 and all(s.augment_seed >= 0 for s in specs)
    assert O.object_split("part", "train", 2, augment=aug, copies=2) == specs
    assert len({hash(s) for s in specs}) == 4
    plain = O.object_split("part", "train", 1)[0]
    assert plain.augment_seed == -1
    first = specs[0].load()
    assert first.is_watertight and not np.allclose(first.extents, plain.load().extents)
    motor = O.object_split("motor", "val", 1, augment=aug)[0]
    assert motor.name.startswith("motor_0_0014_aug0") and motor.load().is_watertight


def test_shared_meshes_are_refused_for_training(tmp_path):
    shared = sorted(p for p in O.SHARED_MESHES.glob("*") if p.suffix.lower() in (".stl",))
    if not shared:
        pytest.skip(f"no shared meshes at {O.SHARED_MESHES}")
    paths = [str(p) for p in shared]
    with pytest.raises(ValueError, match="validation only"):
        O.mesh_objects(paths, split="train")
    assert len(O.mesh_objects(paths, split="val")) == len(paths)
    assert len(O.mesh_objects(paths)) == len(paths)
    copy = tmp_path / "renamed.stl"
    copy.write_bytes(shared[0].read_bytes())
    link = tmp_path / "link.stl"
    link.symlink_to(shared[-1])
    for sneaky in (copy, link):
        with pytest.raises(ValueError, match=sneaky.name if sneaky == copy else "link"):
            O.mesh_objects([str(sneaky)], split="train")
    own = tmp_path / "own.stl"
    _pristine_mesh("flange").export(own)
    assert [o.name for o in O.mesh_objects([str(own)], split="train")] == ["own"]
    O.assert_not_shared([str(own)])
    with pytest.raises(ValueError, match="split"):
        O.mesh_objects([str(own)], split="training")


# ---------------------------------------------------------------- scanning


def test_parts_of_every_kind_can_be_scanned():
    from viewplan_ros.core.coverage import CoverageConfig, GroundTruth
    from viewplan_ros.core.poses import spherical_pose
    from viewplan_ros.core.scanner import Scanner

    for kind in P.KINDS:
        mesh = _pristine_mesh(kind)
        scan = Scanner(mesh).scan(spherical_pose(0.6, 0.9, 0.40), images=False)
        assert scan.num_points > 500, kind
        assert np.abs(scan.points).max() <= 0.5 * mesh.extents.max() * math.sqrt(3) + 1e-3
        truth = GroundTruth.from_mesh(mesh, CoverageConfig(gt_points=512), seed=0)
        assert len(truth) >= 256 and truth.spacing > 0, kind
    spec = O.object_split("part", "train", 1, augment=O.Augmentation())[0]
    scanner, truth = O.object_assets(spec, Scanner(_pristine_mesh("gear")).sensor,
                                     CoverageConfig(gt_points=512))
    assert scanner.scan(spherical_pose(1.0, 1.0, 0.4), images=False).num_points > 500
    assert len(truth) >= 256
