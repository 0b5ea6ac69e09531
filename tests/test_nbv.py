"""nbv view-gain policy: slot geometry from the state, labels, a tiny DAgger run, the shipped
checkpoint through the registry, broken checkpoints, and ``viewplan evaluate --policy nbv``."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import yaml
from scipy.spatial import cKDTree

from viewplan_ros.core.coverage import CoverageConfig, GroundTruth
from viewplan_ros.core.policies import PlanningRequest, PolicyOptions, make_policy
from viewplan_ros.core.poses import CameraPose, five_parameter_pose, pose_to_five_parameters
from viewplan_ros.core.sensor import SensorModel
from viewplan_ros.core.visibility import VisibilityCache
from viewplan_ros.learning import nbv
from viewplan_ros.learning.policy_io import CheckpointError
from viewplan_ros.learning.training import ConfigError, RunFolderError

REPO = Path(__file__).resolve().parent.parent
SENSOR = SensorModel()


def test_slot_views_from_the_state_are_the_candidate_layout_of_the_object() -> None:
    spec = nbv.coverage_candidates()
    box = trimesh.creation.box(extents=(0.2, 0.1, 0.06))
    # the box's corners are its vertices: the state-derived slots are the cache's candidates
    np.testing.assert_array_equal(nbv.slot_views(box.vertices, SENSOR, spec),
                                  spec.views(box.vertices, SENSOR))
    # a dense state on a sphere of radius 0.08: r = 0.08 + near + f (far - near), every slot
    xyz = trimesh.creation.icosphere(subdivisions=5, radius=0.08).vertices
    views = nbv.slot_views(xyz, SENSOR, spec)
    assert views.shape == (512, 5) and np.all(views[:, 3:] == 0.0)
    expected = np.tile([0.08 + 0.30 + f * 0.20 for f in spec.range_fractions], 128)
    np.testing.assert_allclose(views[:, 2], expected, atol=2e-3)
    # slot j = direction j // 4, fraction j % 4, in the cache's order
    np.testing.assert_allclose(views[::4, :2], spec.views(box.vertices, SENSOR)[::4, :2])


def test_hidden_point_removal_keeps_the_near_side_of_a_sphere() -> None:
    xyz = trimesh.creation.icosphere(subdivisions=3, radius=0.08).vertices
    camera = np.array([0.0, 0.0, 0.4])
    visible = nbv.hidden_point_removal(xyz, camera, gamma=1.5)
    # exactly visible: the cap inside the tangent cone, p . c / |c| > rho^2 / |c|
    cap = xyz @ camera / 0.4 > 0.08 ** 2 / 0.4
    assert not np.any(visible & (xyz[:, 2] < 0))          # never the far side
    assert np.mean(visible[cap]) > 0.9                    # the cap, nearly all of it
    assert np.mean(visible[~cap]) < 0.1


def _cache(masks: np.ndarray) -> VisibilityCache:
    masks = np.asarray(masks, dtype=bool)
    gt = np.zeros((masks.shape[1], 3))
    return VisibilityCache("k", np.zeros((len(masks), 5)), np.packbits(masks, axis=1), gt, 1e-3)


def test_labels_are_the_gains_on_the_unseen_points_over_the_best() -> None:
    masks = np.zeros((3, 16), dtype=bool)
    masks[0, 0:8] = masks[1, 4:12] = masks[2, 12:16] = True
    cache = _cache(masks)
    seen = np.zeros(16, dtype=bool)
    seen[0:6] = True  # unseen gains: 2, 6, 4
    np.testing.assert_allclose(nbv.gain_targets(cache, seen), [2 / 6, 1.0, 4 / 6])
    assert nbv.gain_targets(cache, np.ones(16, dtype=bool)).tolist() == [0.0, 0.0, 0.0]


def test_slot_geometry_features_of_a_sphere() -> None:
    xyz = trimesh.creation.icosphere(subdivisions=3, radius=0.08).vertices
    spec = nbv.coverage_candidates()
    geometry = nbv.SlotGeometry.of_state(xyz, SENSOR, spec)
    np.testing.assert_array_equal(geometry.views, nbv.slot_views(xyz, SENSOR, spec))
    f = geometry.features.astype(np.float64) / 255.0
    assert f.shape == (512, len(xyz), len(nbv.PAIR_FEATURES))
    assert np.all(f[~geometry.in_range] == 0.0)  # nothing outside the frustum and range
    top = int(np.argmin(geometry.views[:, 1]))  # the slot nearest straight above
    camera = five_parameter_pose(*geometry.views[top]).position
    hpr, front = f[top, :, 0] > 0.5, f[top, :, 2] > 0.5
    for visible in (hpr, front):  # both occlusion tests keep the near side only
        assert visible.sum() > 0.3 * len(xyz) and np.all(xyz[visible, 2] > -0.005)
    # incidence: |cos| between the ray and the radial normal, known exactly on a sphere
    rays = xyz - camera
    exact = np.abs(np.sum(rays / np.linalg.norm(rays, axis=1, keepdims=True) * xyz, axis=1)) / 0.08
    ok = geometry.in_range[top]
    error = np.abs(f[top, ok, 4] - exact[ok])
    assert error.max() < 0.05 and error.mean() < 0.01
    dist = np.linalg.norm(rays, axis=1)[ok]
    np.testing.assert_allclose(f[top, ok, 5], (dist - 0.30) / 0.20, atol=0.005)
    # openness: the share of slots whose hidden point removal keeps the point, same for all
    assert np.ptp(f[:, :, 7].max(axis=0)) < 0.15


def test_denser_occluders_close_the_gaps_a_sparse_state_leaves_in_the_z_buffer() -> None:
    """A plate of state points with a hole two spacings wide, a point under the hole: seen
    through it on the sparse state's z-buffer; hidden where the plate's denser cloud (as a
    2,048-point V2 state has it) is splatted instead, with discs of the same size."""
    g = np.arange(-0.03, 0.0301, 0.005)
    plate = np.array([(x, y, 0.0) for x in g for y in g
                      if max(abs(x), abs(y)) > 0.006])   # the 4 points around the centre gone
    xyz = np.vstack([plate, [[0.0, 0.0, -0.01]]])        # the point under the hole
    fine = np.arange(-0.03, 0.0301, 0.0025)
    dense = np.array([(x, y, 0.0) for x in fine for y in fine])
    pose = five_parameter_pose(0.0, 0.0, 0.4, 0.0, 0.0)  # straight above, looking down
    front = nbv.PAIR_FEATURES.index("zbuffer_front")
    sparse = nbv.SlotGeometry.of_poses(xyz, [pose], SENSOR).features[0, :, front]
    closed = nbv.SlotGeometry.of_poses(xyz, [pose], SENSOR, occluders=dense
                                       ).features[0, :, front]
    assert sparse[-1] == 255 and closed[-1] == 0
    assert np.all(sparse[:-1] == 255) and np.all(closed[:-1] == 255)  # the plate: in front


def test_nbv_splats_its_z_buffer_from_the_whole_state_where_its_network_was_so_trained(
        sphere, tmp_path: Path) -> None:
    """``geometry.occluder_points`` in policy.yaml: the policy subsamples the state to its
    network's points as before, and splats the z-buffer from up to that many of the state
    the request brings; a network described without it keeps to its own points."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=4096))
    state = truth.points[np.random.default_rng(2).choice(len(truth), 2048, replace=False)]
    request = _request(state, state[:, 2] > 0.02)
    shipped = nbv.NBVPolicy()
    assert shipped.occluder_points == 0
    shipped.plan(request)
    run = tmp_path / "occ"
    run.mkdir()
    shutil.copy(nbv.DEFAULT_NBV_CHECKPOINT, run / "policy.pt")
    meta = yaml.safe_load(nbv.DEFAULT_NBV_CHECKPOINT.with_suffix(".yaml").read_text())
    meta["geometry"]["occluder_points"] = 2048
    (run / "policy.yaml").write_text(yaml.safe_dump(meta))
    policy = nbv.NBVPolicy(run / "policy.pt")
    policy.plan(request)
    own, dense = shipped._geometry[1], policy._geometry[1]  # noqa: SLF001
    np.testing.assert_array_equal(own.in_range, dense.in_range)  # the same 512 points
    xyz = state[nbv.state_indices(2048, 512, np.random.default_rng(0))]
    expected = nbv.SlotGeometry.of_state(xyz, request.sensor, policy.spec, occluders=state,
                                         surface=state if policy.surface_feature else None,
                                         **policy.options)
    np.testing.assert_array_equal(dense.features, expected.features)
    assert not np.array_equal(own.features, dense.features)


def test_surface_visibility_hides_what_the_reconstructed_surface_covers() -> None:
    """Ball pivoting over the cloud, then rays: a sphere's near cap is seen from above and its
    far side not; a point under a plate is hidden by the plate's triangles."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.08).vertices
    camera = np.array([[0.0, 0.0, 0.4]])
    seen = nbv.surface_visibility(sphere, sphere, camera, np.ones((1, len(sphere)), bool))[0]
    cap = sphere[:, 2] > 0.08 * 0.08 / 0.4  # inside the tangent cone
    assert np.mean(seen[cap]) > 0.9 and np.mean(seen[sphere[:, 2] < -0.01]) < 0.05
    fine = np.arange(-0.03, 0.0301, 0.0025)
    plate = np.array([(x, y, 0.0) for x in fine for y in fine])
    under = np.array([[0.0, 0.0, -0.02]])
    cloud = np.vstack([plate, under])
    mask = np.ones((1, len(cloud)), bool)
    seen = nbv.surface_visibility(cloud, cloud, camera, mask)[0]
    assert not seen[-1] and np.mean(seen[:-1]) > 0.95
    off = np.zeros_like(mask)
    off[0, :10] = True  # only pairs in range are cast
    assert not nbv.surface_visibility(cloud, cloud, camera, off)[0, 10:].any()
    few = plate[:5]  # too few points for a surface: nothing is known to occlude
    assert nbv.surface_visibility(few, few, camera, np.ones((1, 5), bool)).all()


@pytest.mark.parametrize("shape", ["plane", "line", "one point"])
def test_the_gated_policy_plans_on_states_no_surface_fits(shape: str) -> None:
    """A flat, collinear or coincident state has no surface to reconstruct (open3d's normal
    orientation fails in qhull): the gate then hides nothing and the shipped, gated policy
    plans what the ungated one plans instead of failing the request."""
    rng = np.random.default_rng(4)
    u = rng.uniform(-0.05, 0.05, (2048, 2))
    xyz = {"plane": np.column_stack([u, np.zeros(2048)]),
           "line": np.column_stack([u[:, 0], np.zeros((2048, 2))]),
           "one point": np.tile([[0.01, 0.02, 0.03]], (2048, 1))}[shape]
    request = _request(xyz, rng.random(2048) < 0.5)
    gated, plain = nbv.NBVPolicy(), nbv.NBVPolicy(surface=False)
    assert gated.surface
    np.testing.assert_allclose(gated.plan(request)[0].position, plain.plan(request)[0].position)


def test_the_surface_gate_multiplies_the_visibility_as_policy_yaml_says(
        sphere, tmp_path: Path) -> None:
    """``geometry.surface_gate`` (a serving choice; on as shipped): the predicted visibility
    of every (slot, point) pair times the reconstructed surface's, on the whole state."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=4096))
    state = truth.points[np.random.default_rng(3).choice(len(truth), 2048, replace=False)]
    request = _request(state, state[:, 2] > 0.02)
    gated = nbv.NBVPolicy()
    assert gated.surface and not nbv.NBVPolicy(surface=False).surface
    gated.plan(request)
    run = tmp_path / "ungated"
    run.mkdir()
    shutil.copy(nbv.DEFAULT_NBV_CHECKPOINT, run / "policy.pt")
    meta = yaml.safe_load(nbv.DEFAULT_NBV_CHECKPOINT.with_suffix(".yaml").read_text())
    meta["geometry"]["surface_gate"] = False
    (run / "policy.yaml").write_text(yaml.safe_dump(meta))
    ungated = nbv.NBVPolicy(run / "policy.pt")
    assert not ungated.surface and nbv.NBVPolicy(run / "policy.pt", surface=True).surface
    ungated.plan(request)
    geometry, plain = ungated._geometry[1], ungated._geometry[2]  # noqa: SLF001
    positions = np.array([five_parameter_pose(*v).position for v in geometry.views])
    xyz = state[nbv.state_indices(len(state), 512, np.random.default_rng(0))]
    gate = nbv.surface_visibility(state, xyz, positions, geometry.in_range)
    assert 0.1 < gate[geometry.in_range].mean() < 0.9  # the far side of the sphere is gated
    torch.testing.assert_close(gated._geometry[2],  # noqa: SLF001
                               plain * torch.from_numpy(gate).to(plain.dtype))


def test_the_surface_feature_is_the_surface_visibility_after_the_other_inputs(sphere) -> None:
    """``surface=``: one more input per pair, the reconstructed surface's visibility, after
    PAIR_FEATURES (which stay as they were); 0 outside a slot's frustum and range."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=4096))
    cloud = truth.points[np.random.default_rng(5).choice(len(truth), 2048, replace=False)]
    xyz = cloud[:256]
    spec = nbv.coverage_candidates()
    plain = nbv.SlotGeometry.of_state(xyz, SENSOR, spec)
    with_surface = nbv.SlotGeometry.of_state(xyz, SENSOR, spec, surface=cloud)
    k = len(nbv.PAIR_FEATURES)
    assert with_surface.features.shape == (*plain.features.shape[:2], k + 1)
    np.testing.assert_array_equal(with_surface.features[:, :, :k], plain.features)
    positions = np.array([five_parameter_pose(*v).position for v in plain.views])
    expected = nbv.surface_visibility(cloud, xyz, positions, plain.in_range) & plain.in_range
    np.testing.assert_array_equal(with_surface.features[:, :, k], 255 * expected)
    assert 0.1 < expected[plain.in_range].mean() < 0.9  # the sphere's far side is hidden


TINY = {"motors": {"train": 1}, "parts": {"train": 1}, "state_points": 128,
        "candidates": {"directions": 16},
        "labels": {"sensor_scale": 0.2, "gt_points": 1024},
        "geometry": {"zbuffer_width": 48},
        "net": {"head": [32, 16], "visibility": [16, 8]},
        "dagger": {"rounds": 1, "episodes_per_object": 6, "subsets": 2, "random_action": 0.3},
        "train": {"epochs": 20, "subsets_per_batch": 1, "learning_rate": 0.003}}


def _tiny(run: Path) -> dict:
    """TINY with its label caches in the run folder (not the user's cache folder)."""
    cfg = json.loads(json.dumps(TINY))
    cfg["labels"]["cache_dir"] = str(run / "cache")
    return cfg


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """One DAgger round, then --resume to a second (the config may add rounds)."""
    run = tmp_path_factory.mktemp("nbv_run")
    cfg = _tiny(run)
    nbv.train_nbv(cfg, run, progress=False)
    with pytest.raises(RunFolderError, match="--resume"):
        nbv.train_nbv(cfg, run, progress=False)
    more = json.loads(json.dumps(cfg))
    more["dagger"]["rounds"] = 2
    other = json.loads(json.dumps(more))
    other["net"] = {**other.get("net", {}), "head": [8]}  # another network: refused
    with pytest.raises(RunFolderError, match=r"these keys differ: net\.head\. Only dagger"):
        nbv.train_nbv(other, run, resume=True, progress=False)
    nbv.train_nbv(more, run, resume=True, progress=False)
    return run


def test_an_nbv_overwrite_that_cannot_start_leaves_the_earlier_run(tmp_path) -> None:
    """--overwrite removed the earlier run's policy, log and DAgger rounds before a config
    value that cannot be read failed: the old run was gone and no new one there."""
    (tmp_path / "dagger").mkdir()
    for name in ("config.yaml", "policy.pt", "policy.yaml", "validation.csv"):
        (tmp_path / name).write_text("old\n")
    (tmp_path / "dagger" / "state.json").write_text("{}\n")
    before = sorted((p.name, p.read_text()) for p in tmp_path.rglob("*") if p.is_file())
    cfg = _tiny(tmp_path)
    cfg["candidates"]["directions"] = "many"
    with pytest.raises(ValueError, match="candidates.directions must be a whole number >= 1"):
        nbv.train_nbv(cfg, tmp_path, overwrite=True, progress=False)
    cfg = _tiny(tmp_path)
    cfg["meshes"] = ["/nowhere.stl"]  # a problem only the objects show
    with pytest.raises(ValueError, match="mesh file not found: /nowhere.stl"):
        nbv.train_nbv(cfg, tmp_path, overwrite=True, progress=False)
    assert sorted((p.name, p.read_text()) for p in tmp_path.rglob("*") if p.is_file()) == before


@pytest.fixture(scope="module")
def tiny_surface_run(tmp_path_factory) -> Path:
    """One DAgger round of TINY with the surface input (``geometry.surface_feature``)."""
    run = tmp_path_factory.mktemp("nbv_surface_run")
    cfg = _tiny(run)
    cfg["geometry"]["surface_feature"] = True
    cfg["dagger"]["episodes_per_object"] = 2
    nbv.train_nbv(cfg, run, progress=False)
    return run


def test_a_network_trained_with_the_surface_input_is_served_with_it(
        tiny_surface_run: Path, sphere) -> None:
    """policy.yaml names the 9th input; the policy computes it from the request's whole state
    for coverage and RoI plans alike, and its gate reuses that input's ray casting."""
    net, meta = nbv.load_nbv(tiny_surface_run / "policy.pt")
    assert meta["geometry"]["pair_features"] == [*nbv.PAIR_FEATURES, nbv.SURFACE_FEATURE]
    assert net.pair_mlp[0].in_features == len(nbv.PAIR_FEATURES) + 1
    agg = nbv.Aggregate.load(tiny_surface_run / "dagger" / "dataset.npz", 128)
    column = np.concatenate([s.geometry.features[:, :, -1][s.geometry.in_range]
                             for s in agg.subsets])
    assert 0.0 < np.mean(column == 255) < 1.0  # trained on both values
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=4096))
    state = truth.points[np.random.default_rng(3).choice(len(truth), 2048, replace=False)]
    request = _request(state, state[:, 2] > 0.02)
    for gate in (False, True):
        policy = nbv.NBVPolicy(tiny_surface_run / "policy.pt", surface=gate)
        assert policy.surface_feature and policy.surface == gate
        policy.plan(request)
        geometry, visibility = policy._geometry[1], policy._geometry[2]  # noqa: SLF001
        xyz = state[nbv.state_indices(len(state), 128, np.random.default_rng(0))]
        positions = np.array([five_parameter_pose(*v).position for v in geometry.views])
        seen = nbv.surface_visibility(state, xyz, positions, geometry.in_range)
        np.testing.assert_array_equal(geometry.features[:, :, -1], 255 * (seen
                                                                          & geometry.in_range))
        with torch.no_grad():
            plain = net.visibility(*geometry.tensors())
        torch.testing.assert_close(visibility, plain * torch.from_numpy(seen).to(plain.dtype)
                                   if gate else plain)
    d = np.where(np.linalg.norm(state - state[0], axis=1) < 0.03, -1.0, 0.0)
    roi = PlanningRequest(state=np.column_stack([state, d]))
    pose = nbv.NBVPolicy(tiny_surface_run / "policy.pt").plan(roi)[0]
    assert np.all(np.isfinite(pose.position))


def test_tiny_dagger_run_learns_and_beats_random_slots_on_its_states(tiny_run: Path) -> None:
    facts = json.loads((tiny_run / "training.json").read_text())
    assert [h["round"] for h in facts["history"]] == [0, 1]
    assert facts["history"][1]["samples"] > facts["history"][0]["samples"]  # aggregated
    losses = [row["epoch_losses"] for row in facts["history"]]
    assert all(loss[-1] < 0.9 * loss[0] for loss in losses)  # every round improves its fit
    assert losses[-1][-1] < 0.5 * losses[0][0]
    net, meta = nbv.load_nbv(tiny_run / "policy.pt")
    assert meta["state_points"] == 128 and meta["training"]["states"] == facts["states"]
    assert meta["geometry"]["surface_gate"] is False  # TINY's default; a serving choice
    agg = nbv.Aggregate.load(tiny_run / "dagger" / "dataset.npz", 128)
    objects = _label_objects(tiny_run)
    chosen, random_choice = [], []
    with torch.no_grad():
        for s, seen, label in agg.samples:
            subset = agg.subsets[s]
            state = nbv.subset_state(objects[subset.obj], subset, None, seen)
            scores = net(torch.from_numpy(state)[None],
                         net.visibility(*subset.geometry.tensors())[None])[0]
            chosen.append(float(label[int(scores.argmax())]))
            random_choice.append(float(np.mean(label)))  # a slot drawn at random, expected
    assert np.mean(chosen) > 0.8 and np.mean(chosen) > np.mean(random_choice) + 0.3


def _label_objects(run: Path) -> list:
    """The tiny run's training objects with their caches (read back from the run)."""
    from viewplan_ros.learning.training import object_list

    cfg = nbv.full_config(_tiny(run))
    sensor, coverage, candidates = nbv.label_setup(cfg)
    return [nbv.label_object(spec, sensor, coverage, candidates, cfg["labels"]["cache_dir"])
            for spec in object_list(cfg, "train")]


def _request(xyz: np.ndarray, seen: np.ndarray) -> PlanningRequest:
    return PlanningRequest(state=np.column_stack([xyz, np.where(seen, 1.0, -1.0)]))


def test_shipped_checkpoint_plans_valid_distinct_views_through_the_registry(sphere) -> None:
    policy = make_policy("nbv", PolicyOptions())
    assert policy.label == "nbv"
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    request = _request(xyz, xyz[:, 2] > 0.02)  # the top seen: look at the rest
    first = policy.plan(request)
    assert len(first) == 1
    pose = first[0]
    r = float(np.linalg.norm(pose.position))
    assert 0.08 + SENSOR.near - 1e-6 <= r <= 0.08 + SENSOR.far + 1e-6
    np.testing.assert_allclose(pose.optical_axis, -pose.position / r, atol=1e-9)  # look-at
    assert pose.position[2] < 0.06  # not from straight above, where everything is seen
    second = policy.plan(request)[0]
    assert not np.allclose(second.position, pose.position)  # a proposed slot is not repeated
    policy.reset()
    np.testing.assert_allclose(policy.plan(request)[0].position, pose.position)
    views = nbv.slot_views(xyz, SENSOR, nbv.coverage_candidates())
    assert any(np.allclose(five_parameter_pose(*v).position, pose.position) for v in views)
    with pytest.raises(ValueError, match="V2"):
        policy.plan(PlanningRequest(state=xyz))


def test_roi_state_aims_at_the_unseen_roi_and_keeps_its_points(sphere) -> None:
    """RoI task: only the RoI's unseen points count (d = 0 elsewhere), and a state larger
    than the network's keeps every RoI point when it is subsampled."""
    policy = nbv.NBVPolicy(refine=False)  # the slot alone; the refinement: the test below
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])):
        directions = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
        roi = np.argsort(-(directions @ axis))[:150]  # a cap of 150 of 2048 points
        d = np.zeros(len(xyz))
        d[roi] = -1.0
        policy.reset()
        pose = policy.plan(PlanningRequest(state=np.column_stack([xyz, d])))[0]
        facing = pose.position / np.linalg.norm(pose.position)
        assert facing @ axis > math.cos(math.radians(45.0)), (axis, facing)
        key = policy._geometry[0]  # noqa: SLF001: begins with the kept points' bytes
        kept = np.frombuffer(key[:policy.points * 3 * 8], dtype=np.float64).reshape(-1, 3)
        distance, _ = cKDTree(kept).query(xyz[roi])
        assert np.all(distance < 1e-12)  # every RoI point among the 512 the network sees
        # RoI gains are the visibility model's alone (the coverage-trained head left out)
        _, source = cKDTree(xyz).query(kept)
        geometry, visibility = policy._geometry[1], policy._geometry[2]  # noqa: SLF001
        state = torch.tensor(np.column_stack([kept, d[source]]), dtype=torch.float32)[None]
        with torch.no_grad():
            expected = policy.net.expected(state, visibility[None])[0].numpy()
        best = five_parameter_pose(*geometry.views[int(np.argmax(expected))])
        np.testing.assert_allclose(pose.position, best.position, atol=1e-9)


def _edit_geometry(folder: Path, **values) -> None:
    meta = yaml.safe_load((folder / "policy.yaml").read_text())
    meta["geometry"].update(values)
    (folder / "policy.yaml").write_text(yaml.safe_dump(meta))


def test_broken_checkpoints_are_checkpoint_errors(tmp_path: Path) -> None:
    shipped = nbv.DEFAULT_NBV_CHECKPOINT
    with pytest.raises(CheckpointError, match="not found"):
        nbv.load_nbv(tmp_path / "policy.pt")
    cases = {
        "garbage weights": lambda d: (d / "policy.pt").write_bytes(b"not a torch file"),
        "broken yaml": lambda d: (d / "policy.yaml").write_text("kind: [nbv\n"),
        "wrong kind": lambda d: (d / "policy.yaml").write_text("kind: sac\n"),
        "missing net": lambda d: (d / "policy.yaml").write_text("kind: nbv\n"),
        "other sizes": lambda d: (d / "policy.yaml").write_text(
            (d / "policy.yaml").read_text().replace("visibility:\n  - ", "visibility:\n  - 1")),
        "gate as text": lambda d: (d / "policy.yaml").write_text((d / "policy.yaml").read_text(
            ).replace("  surface_gate: true", "  surface_gate: 'false'")),
        "unknown inputs": lambda d: (d / "policy.yaml").write_text(
            (d / "policy.yaml").read_text().replace("  - openness", "  - openness\n  - colour")),
        "negative occluders": lambda d: _edit_geometry(d, occluder_points=-5),
        "surface input as text": lambda d: _edit_geometry(d, pair_features="surface"),
        "evidence as text": lambda d: _edit_geometry(d, evidence_deg="wide"),
        "evidence past 180": lambda d: _edit_geometry(d, evidence_deg=200.0),
        "serve points as text": lambda d: _edit_geometry(d, serve_points="all"),
        "negative serve points": lambda d: _edit_geometry(d, serve_points=-1),
    }
    for name, damage in cases.items():
        folder = tmp_path / name.replace(" ", "_")
        folder.mkdir()
        shutil.copy(shipped, folder / "policy.pt")
        shutil.copy(shipped.with_suffix(".yaml"), folder / "policy.yaml")
        damage(folder)
        with pytest.raises(CheckpointError):
            nbv.load_nbv(folder / "policy.pt")
        with pytest.raises(CheckpointError):
            make_policy("nbv", PolicyOptions(checkpoint=str(folder / "policy.pt")))


def test_each_task_is_served_its_shipped_network_unless_one_is_given() -> None:
    """Coverage: the network with the surface input; RoIs: the one without, which kept a
    higher success on the validation RoIs (README: Surface input); a checkpoint given is
    served for both tasks. Each shipped folder's config remakes it (reproduce_results.sh)."""
    coverage = make_policy("nbv", PolicyOptions(task="coverage"))
    roi = make_policy("nbv", PolicyOptions(task="roi"))
    assert coverage.surface_feature and not roi.surface_feature
    given = make_policy("nbv", PolicyOptions(task="roi",
                                             checkpoint=str(nbv.DEFAULT_NBV_CHECKPOINT)))
    assert given.surface_feature
    for name in ("nbv_coverage", "nbv_roi"):
        folder = nbv.CHECKPOINT_DIR / name
        shipped = nbv.full_config(yaml.safe_load((folder / "config.yaml").read_text()))
        config = nbv.full_config(nbv.load_nbv_config(f"{name}.yaml"))
        for serving in ("surface_gate", "evidence_deg", "serve_points"):  # policy.yaml's
            shipped["geometry"].pop(serving)
            config["geometry"].pop(serving)
        assert shipped == config, name


def test_config_refuses_unknown_keys(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("dagger: {rounds: 2, betas: [1.0]}\n")
    with pytest.raises(ConfigError, match="dagger.betas.*dagger.beta"):
        nbv.load_nbv_config(bad)
    bad.write_text("geometry: {surface_gate: 'no'}\n")  # text would be served as on
    with pytest.raises(ConfigError, match="geometry.surface_gate must be true or false"):
        nbv.load_nbv_config(bad)
    bad.write_text("geometry: {surface_feature: 1}\n")
    with pytest.raises(ConfigError, match="geometry.surface_feature must be true or false"):
        nbv.load_nbv_config(bad)
    for bad_width in ("'wide'", "-1", "true"):
        bad.write_text(f"geometry: {{evidence_deg: {bad_width}}}\n")
        with pytest.raises(ConfigError, match="geometry.evidence_deg must be a number"):
            nbv.load_nbv_config(bad)
    for bad_points in ("'all'", "-1", "true", "1.5"):
        bad.write_text(f"geometry: {{serve_points: {bad_points}}}\n")
        with pytest.raises(ConfigError, match="geometry.serve_points must be a whole number"):
            nbv.load_nbv_config(bad)
    for dagger, message in (("{beta: 0.5}", "dagger.beta must be a non-empty list"),
                            ("{beta: []}", "dagger.beta must be a non-empty list"),
                            ("{beta: [1.0, 2]}", "dagger.beta must be a non-empty list"),
                            ("{rounds: 0}", "dagger.rounds must be a whole number >= 1"),
                            ("{subsets: 1.5}", "dagger.subsets must be a whole number >= 1"),
                            ("{random_action: 3}",
                             r"dagger.random_action must be a number in \[0, 1\]")):
        bad.write_text(f"dagger: {dagger}\n")  # read only after the label caches are built
        with pytest.raises(ConfigError, match=message):
            nbv.load_nbv_config(bad)
    for text, message in (("state_points: 0", "state_points must be a whole number >= 1"),
                          ("labels: {gt_points: lots}", "labels.gt_points must be a whole"),
                          ("candidates: {range_fractions: [0.5, 2]}",
                           r"candidates.range_fractions must be a list of fractions in \[0, 1\]"),
                          ("train: {epochs: 0}", "train.epochs must be a whole number >= 1"),
                          ("net: {head: 64}", "net.head must be a list of layer widths"),
                          ("parts: {train: -1}", "parts.train must be a whole number >= 0")):
        bad.write_text(text + "\n")
        with pytest.raises(ConfigError, match=message):
            nbv.load_nbv_config(bad)
    for shipped in ("nbv_coverage.yaml", "nbv_roi.yaml", "nbv_coverage_occluders.yaml",
                    "nbv_coverage_parts48.yaml"):
        nbv.load_nbv_config(shipped)  # every shipped config passes
    assert nbv.load_nbv_config("nbv_coverage.yaml")["net"]["encoder"] == "pointnet"
    # the shipped network is served as its config says (reproduce_results.sh copies it)
    config = nbv.full_config(nbv.load_nbv_config("nbv_coverage.yaml"))
    _, meta = nbv.load_nbv(nbv.DEFAULT_NBV_CHECKPOINT)
    assert nbv.whole_state_options(meta) == (0, config["geometry"]["surface_gate"]) == (0, True)
    assert nbv.evidence_deg(meta["geometry"]) == config["geometry"]["evidence_deg"] == 35.0
    roi = nbv.full_config(nbv.load_nbv_config("nbv_roi.yaml"))
    _, meta = nbv.load_nbv(nbv.DEFAULT_NBV_ROI_CHECKPOINT)
    assert nbv.evidence_deg(meta["geometry"]) == roi["geometry"]["evidence_deg"] == 60.0
    assert nbv.serve_points(meta["geometry"]) == roi["geometry"]["serve_points"] == 2048
    assert config["geometry"]["serve_points"] == 0  # coverage: the trained 512


def test_the_roi_network_is_served_on_the_whole_state_up_to_its_serve_points(sphere) -> None:
    """policy.yaml's serve_points: the RoI network sees all of a 2,048-point state, a
    smaller state as it is (not resampled up), a state with repeated rows once each, and
    with 0 the trained 512 as before."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points
    d = np.where(xyz[:, 0] > 0.05, -1.0, 0.0)
    served = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT)
    trained = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT)
    trained.serve_points = 0
    repeats = np.concatenate([np.arange(1024), np.arange(1024)])  # 150 of 1,024: repeats
    for policy, rows, points in ((served, np.arange(2048), 2048), (served, np.arange(300), 300),
                                 (served, repeats, 1024), (trained, np.arange(2048), 512)):
        state, keep = xyz[rows], d[rows]
        policy.plan(PlanningRequest(state=np.column_stack([state, keep])))
        geometry = policy._geometry[1]  # noqa: SLF001: the state the network saw
        assert geometry.in_range.shape[1] == points


@pytest.mark.parametrize("task", ["coverage", "roi"])
def test_viewplan_evaluate_serves_nbv(task: str) -> None:
    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "evaluate", "--policy",
                          "nbv", "--task", task, "--motors", "1", "--episodes", "1", "--json"],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)["results"][0]
    assert result["policy"] == "nbv" and result["episodes"] == 1 and result["task"] == task
    assert 1 <= result["rows"][0]["views"] <= result["max_views"]
    assert math.isfinite(result["mean_final_coverage"])


def test_roi_view_is_refined_around_the_best_slot_by_the_same_model(sphere) -> None:
    """RoI task as served: the view taken is the best slot's or one aimed at the unseen RoI
    points near it, and the visibility model expects it to see at least as many of them."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(1).choice(len(truth), 512, replace=False)]
    directions = xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    d = np.zeros(len(xyz))
    d[np.argsort(-(directions @ np.array([0.6, 0.0, 0.8])))[:40]] = -1.0  # a small cap
    request = PlanningRequest(state=np.column_stack([xyz, d]))
    slot = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT, refine=False).plan(request)[0]
    policy = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT)  # as served for RoIs
    pose = policy.plan(request)[0]
    target = xyz[d < 0].mean(axis=0)
    towards = (target - pose.position) / np.linalg.norm(target - pose.position)
    assert np.allclose(pose.position, slot.position) or pose.optical_axis @ towards > 0.9999
    geometry = policy._geometry[1]  # noqa: SLF001
    both = nbv.SlotGeometry.of_poses(xyz, [slot, pose], request.sensor,
                                     openness=geometry.openness, **policy.options)
    state = torch.tensor(np.column_stack([xyz, d]), dtype=torch.float32)[None]
    with torch.no_grad():
        gains = policy.net.expected(state, policy.net.visibility(*both.tensors())[None])[0]
    assert float(gains[1]) >= float(gains[0])
    assert not np.allclose(pose.position, slot.position), "nothing better around the slot"


def test_under_a_cell_nbv_takes_its_best_reachable_slot(sphere) -> None:
    """restrict(): slots the cell does not reach are skipped in score order, not moved."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    request = _request(xyz, xyz[:, 2] > 0.02)
    free = make_policy("nbv", PolicyOptions()).plan(request)[0]

    class NotBelow:  # a stand-in for FeasibleCandidates: nothing below z = 0 is reachable
        asked = 0

        def allows(self, pose) -> bool:
            NotBelow.asked += 1
            return bool(pose.position[2] >= 0.0)

    policy = make_policy("nbv", PolicyOptions())
    assert policy.restrict(NotBelow())
    chosen = policy.plan(request)[0]
    assert free.position[2] < 0.0 <= chosen.position[2]
    assert 1 < NotBelow.asked < 512


def test_fixture_visibility_hides_what_a_cells_body_covers() -> None:
    """A plate between camera and point hides it; a point on the plate's top face or beside
    it is seen; pairs out of range are never seen."""
    plate = trimesh.creation.box(extents=(0.2, 0.2, 0.02))  # top face at z = 0.01
    points = np.array([[0.0, 0.0, -0.05], [0.0, 0.0, 0.01], [0.3, 0.0, -0.05]])
    cameras = np.array([[0.0, 0.0, 0.4], [0.0, 0.0, -0.4]])
    seen = nbv.fixture_visibility(plate, points, cameras, np.ones((2, 3), bool))
    np.testing.assert_array_equal(seen, [[False, True, True], [True, False, True]])
    off = np.array([[True, False, False], [False, False, False]])
    np.testing.assert_array_equal(nbv.fixture_visibility(plate, points, cameras, off),
                                  [[False, False, False], [False, False, False]])


def test_under_a_cell_nbv_knows_its_turntable_hides_what_it_covers(sphere) -> None:
    """restrict() with a cell's candidates: the turntable (``Cell.occluders``, in the state's
    frame) zeroes the visibility of every pair whose ray crosses it, and of no other; free
    space keeps the network's. Views from below the plate's top see only what it leaves."""
    from viewplan_ros.core.cell_planning import CellPolicy, FeasibleCandidates, load_cell

    cell = load_cell("default").with_object(sphere)
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    centre = np.array([0.01, -0.02, 0.03])  # the state frame is the object frame less it
    free = nbv.NBVPolicy()
    assert free.fixture(centre) is None
    policy = nbv.NBVPolicy()
    policy.restrict(FeasibleCandidates(cell, sphere, ""))
    body = policy.fixture(centre)
    np.testing.assert_allclose(body.bounds, cell.occluders().bounds - centre, atol=1e-9)
    # the object rests on the plate (rest: true): its top is the object's lowest point
    assert body.bounds[1, 2] == pytest.approx(sphere.bounds[0, 2] - centre[2], abs=1e-6)
    served = nbv.NBVPolicy()  # as evaluate and the planner node wrap it
    CellPolicy(served, cell, FeasibleCandidates(cell, sphere, ""))
    assert served.fixture(centre) is not None
    geometry, plain = free.geometry(xyz, SENSOR, free.spec.max_radius, surface=xyz)
    _, gated = policy.geometry(xyz, SENSOR, policy.spec.max_radius, surface=xyz,
                               fixture=body)
    clear = nbv.fixture_visibility(body, xyz, nbv._view_positions(geometry.views),  # noqa
                                   geometry.in_range)
    hidden = geometry.in_range & ~clear
    assert hidden.sum() > 1000  # views from below look through the plate
    assert float(gated.numpy()[hidden].max()) == 0.0
    np.testing.assert_allclose(gated.numpy()[clear], plain.numpy()[clear], atol=1e-6)
    below = geometry.directions[:, 2] < -0.5
    assert gated[below].sum() < 0.5 * plain[below].sum()
    # plan() serves it: a request in the object frame, the same points less its centre
    state = np.column_stack([xyz + centre, np.where(xyz[:, 2] > 0.02, 1.0, -1.0)])
    policy.plan(PlanningRequest(state=state, centre=centre))
    served = policy._geometry[2].numpy()  # noqa: SLF001
    assert float(served[hidden].max()) == 0.0 and float(served[clear].sum()) > 0.0


def test_cavity_axis_is_the_axis_the_wall_normals_are_perpendicular_to() -> None:
    rng = np.random.default_rng(0)
    angle = rng.uniform(0.0, 2.0 * math.pi, 200)
    walls = np.column_stack([np.cos(angle), np.sin(angle), 0.1 * rng.normal(size=200)])
    walls /= np.linalg.norm(walls, axis=1, keepdims=True)  # a bore along z, a little noise
    axis = nbv.cavity_axis(walls)
    assert axis is not None and abs(axis[2]) > 0.99
    sphere = rng.normal(size=(200, 3))
    assert nbv.cavity_axis(sphere / np.linalg.norm(sphere, axis=1, keepdims=True)) is None
    assert nbv.cavity_axis(walls[:nbv.CAVITY_MIN_POINTS - 1]) is None  # too few to tell
    directions = np.array([[0.0, 0.0, 1.0], [0.0, 0.2, -0.98], [1.0, 0.0, 0.0],
                           [0.0, 0.1, 0.995]])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_array_equal(nbv.cavity_slots(directions, z, np.zeros((0, 3))), [0, 1, 3])
    # a direction within CAVITY_NEW_DIRECTION_DEG of one taken is not a new one
    np.testing.assert_array_equal(nbv.cavity_slots(directions, z, directions[:1]), [1])


def test_after_a_stall_without_a_bore_nbv_looks_away_from_the_stalled_view(sphere) -> None:
    """Unseen points with no axis (a cap of a sphere): after a view that gained nothing of
    what the model expected, no slot within STALL_CONE_DEG of that view's direction is taken
    in the rest of the inspection (without the rule the model looks there again); reset()
    forgets it. Seen on a validation part: six views from one side, each gaining nothing."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    cap = xyz[:, 0] > 0.05
    assert nbv.cavity_axis(nbv.state_normals(xyz)[0][cap]) is None

    def after(views: int) -> PlanningRequest:
        return replace(_request(xyz, ~cap), views_taken=views)

    def direction(pose: CameraPose) -> np.ndarray:
        return pose.position / np.linalg.norm(pose.position)

    cone = math.cos(math.radians(nbv.STALL_CONE_DEG))
    policy, plain = nbv.NBVPolicy(), nbv.NBVPolicy(cavity=False)
    stalled = direction(policy.plan(after(1))[0])
    np.testing.assert_allclose(direction(plain.plan(after(1))[0]), stalled)
    assert direction(plain.plan(after(2))[0]) @ stalled > cone  # the model: same side again
    taken = [direction(policy.plan(after(2))[0])]
    assert policy.stalls == 1 and taken[0] @ stalled < cone
    taken.append(direction(policy.plan(after(3))[0]))  # the second stalled too: both banned
    assert policy.stalls == 2
    assert taken[1] @ stalled < cone and taken[1] @ taken[0] < cone
    policy.reset()
    assert policy.stalls == 0 and policy.stalled == []
    np.testing.assert_allclose(direction(policy.plan(after(1))[0]), stalled)


def test_after_a_stall_nbv_looks_along_the_bore(sphere) -> None:
    """A tube whose bore walls are the unseen points: a view that gains nothing of what the
    model expected is a stall, and from then on the views lie along the bore's axis; a view
    that gains is no stall, nor is a plan asked again without a view taken, and reset()
    forgets them."""
    tube = trimesh.creation.annulus(r_min=0.02, r_max=0.05, height=0.06)
    truth = GroundTruth.from_mesh(tube, CoverageConfig(gt_points=4096))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    bore = (np.linalg.norm(xyz[:, :2], axis=1) < 0.021) & (np.abs(xyz[:, 2]) < 0.029)

    def after(views: int, seen: np.ndarray) -> PlanningRequest:
        return replace(_request(xyz, seen), views_taken=views)

    policy = nbv.NBVPolicy()
    first = policy.plan(after(1, ~bore))[0]
    half = ~bore | (xyz[:, 2] > 0.0)  # half of the bore seen: no stall
    plain = nbv.NBVPolicy(cavity=False)
    plain.plan(after(1, ~bore))
    for _ in range(2):  # asked again without a view taken (a refused view): no stall either
        np.testing.assert_allclose(policy.plan(after(2, half))[0].position,
                                   plain.plan(after(2, half))[0].position)
    assert policy.stalls == 0
    unseen = ~half
    estimated = nbv.cavity_axis(nbv.state_normals(xyz)[0][unseen])
    assert estimated is not None and abs(estimated[2]) > math.cos(math.radians(20.0))
    for views in (3, 4):  # a view taken and nothing gained
        pose = policy.plan(after(views, half))[0]
        assert policy.stalls >= 1
        along = pose.position / np.linalg.norm(pose.position) @ estimated
        assert abs(along) >= math.cos(math.radians(nbv.CAVITY_CONE_DEG)), along
    policy.reset()
    assert policy.stalls == 0
    np.testing.assert_allclose(policy.plan(after(1, ~bore))[0].position, first.position)


def _cap_request(sphere) -> tuple[np.ndarray, PlanningRequest]:
    """512 sphere points, the cap facing +x unseen, one view taken."""
    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=2048))
    xyz = truth.points[np.random.default_rng(0).choice(len(truth), 512, replace=False)]
    return xyz, replace(_request(xyz, xyz[:, 0] <= 0.05), views_taken=1)


def test_evidence_discounts_the_slots_near_a_view_by_what_it_missed(sphere) -> None:
    """A view taken is predicted as a slot would be: from a slot's own pose, the same
    visibility. Every slot's visibility is then multiplied by 1 - kernel x that, per view
    taken: at the view's own direction by 1 - p, far from it by 1; the same view twice (a
    plan asked again) counts once; reset() forgets the views."""
    xyz, _ = _cap_request(sphere)
    policy = nbv.NBVPolicy(evidence=35.0)
    geometry, visibility = policy.geometry(xyz, SENSOR, policy.spec.max_radius, surface=xyz)
    slot = int(np.argmax(visibility.sum(dim=1).numpy()))
    position = five_parameter_pose(*geometry.views[slot]).position
    out = policy.with_evidence(visibility, geometry, xyz, SENSOR, position, surface=xyz,
                               gate=True)
    ((direction, seen),) = policy._seen_from.values()  # noqa: SLF001
    np.testing.assert_allclose(seen.numpy(), visibility[slot].numpy(), atol=1e-6)
    np.testing.assert_allclose(out[slot].numpy(),
                               (visibility[slot] * (1.0 - visibility[slot])).numpy(), atol=1e-6)
    far = geometry.directions @ direction < math.cos(math.radians(120.0))
    assert far.sum() > 50
    np.testing.assert_allclose(out[far].numpy(), visibility[far].numpy(), atol=1e-4)
    assert bool((out <= visibility + 1e-7).all()) and float((visibility - out).sum()) > 1.0
    again = policy.with_evidence(visibility, geometry, xyz, SENSOR, position, surface=xyz,
                                 gate=True)
    assert len(policy._seen_from) == 1  # noqa: SLF001
    np.testing.assert_allclose(again.numpy(), out.numpy())
    policy.geometry(xyz[:400], SENSOR, policy.spec.max_radius, surface=xyz[:400])
    assert policy._seen_from == {}  # noqa: SLF001: another state, another object's views
    policy.with_evidence(visibility, geometry, xyz, SENSOR, position, surface=xyz, gate=True)
    policy.reset()
    assert policy._seen_from == {}  # noqa: SLF001


def test_after_a_view_that_missed_points_nbv_looks_at_them_from_farther_away(sphere) -> None:
    """The cap facing +x still unseen after the view the model likes best for it: the model
    alone takes the next slot near that view; with the evidence the next view is farther
    from it. Evidence 0 keeps no views; a plan asked again adds none."""
    xyz, request = _cap_request(sphere)

    def direction(pose: CameraPose) -> np.ndarray:
        return pose.position / np.linalg.norm(pose.position)

    plain, policy = nbv.NBVPolicy(evidence=0.0), nbv.NBVPolicy()  # shipped: policy.yaml's
    assert policy.evidence_deg == 35.0
    taken = plain.plan(request)[0]
    request = replace(request, start_position=taken.position)
    near = float(direction(plain.plan(request)[0]) @ direction(taken))
    assert near > math.cos(math.radians(30.0))  # the model: next to the view that missed
    assert float(direction(policy.plan(request)[0]) @ direction(taken)) < near - 0.05
    assert len(policy._seen_from) == 1 and plain._seen_from == {}  # noqa: SLF001
    policy.plan(request)  # asked again (a view the cell refused): the same view taken
    assert len(policy._seen_from) == 1  # noqa: SLF001
    with pytest.raises(ValueError, match="evidence_deg"):
        nbv.NBVPolicy(evidence=-3.0)


def test_after_a_view_that_missed_the_roi_nbv_looks_at_it_from_farther_away(sphere) -> None:
    """The RoI network as served (evidence on in its policy.yaml): before any view there is
    no evidence (an RoI inspection has no fixed first view, and the camera's start is no
    view taken); after a view that saw none of the RoI, the next view (refined around the
    best slot) is far from it, where without the evidence it stays next to it."""
    xyz, _ = _cap_request(sphere)
    request = PlanningRequest(state=np.column_stack([xyz, np.where(xyz[:, 0] > 0.05, -1.0,
                                                                   0.0)]))
    plain = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT, evidence=0.0)
    policy = nbv.NBVPolicy(nbv.DEFAULT_NBV_ROI_CHECKPOINT)
    assert policy.evidence_deg == 60.0
    taken = policy.plan(replace(request, start_position=np.array([0.0, 0.0, 0.4])))[0]
    assert policy._seen_from == {}  # noqa: SLF001: views_taken 0, the start is no view
    np.testing.assert_allclose(plain.plan(request)[0].position, taken.position)
    missed = replace(request, views_taken=1, start_position=taken.position)
    unit = [pose.position / np.linalg.norm(pose.position)
            for pose in (taken, plain.plan(missed)[0], policy.plan(missed)[0])]
    cos = [float(unit[0] @ unit[1]), float(unit[0] @ unit[2])]
    assert cos[0] > math.cos(math.radians(30.0)) and cos[1] < math.cos(math.radians(40.0)), cos
    assert len(policy._seen_from) == 1  # noqa: SLF001
    # the refinement too: around the view taken, that view itself without the evidence, an
    # aimed neighbour away from it with the evidence
    around = [float(v) for v in pose_to_five_parameters(taken)[:3]]
    geometry = policy._geometry[1]  # noqa: SLF001: this state's slots
    d = missed.state[:, 3]
    kept = policy.refined(taken, around, xyz, d, missed, geometry)
    moved = policy.refined(taken, around, xyz, d, missed, geometry, evidence=True)
    np.testing.assert_allclose(kept.position, taken.position, atol=1e-9)
    assert np.linalg.norm(moved.position - taken.position) > 0.05


@pytest.mark.parametrize("key, value", [("evidence_deg", "wide"), ("serve_points", -512)])
def test_the_planner_node_reports_a_bad_serving_choice_and_keeps_answering(
        key: str, value, make_graph, tmp_path: Path) -> None:
    """A policy.yaml whose evidence_deg is no angle, or whose serve_points is no count: each
    next_view answers a plan error naming the key (the node stays up), and the user's files
    are left as they were."""
    from viewplan_ros.nodes import interfaces as ifc
    from viewplan_ros.nodes.planner_node import PlannerNode

    folder = tmp_path / "bad"
    folder.mkdir()
    shutil.copy(nbv.DEFAULT_NBV_CHECKPOINT, folder / "policy.pt")
    shutil.copy(nbv.DEFAULT_NBV_CHECKPOINT.with_suffix(".yaml"), folder / "policy.yaml")
    _edit_geometry(folder, **{key: value})
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    graph = make_graph({"policy": "nbv", "checkpoint": str(folder / "policy.pt")}, PlannerNode)
    for _ in range(2):
        plan = graph.next_view()
        assert not plan.poses and plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
        assert key in plan.header.frame_id
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
