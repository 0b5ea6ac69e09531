"""SL: dataset round trip, metric known answers, a tiny training run, multi-RoI planning."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
import torch

from viewplan_ros.core.coverage import CoverageConfig, seen_mask
from viewplan_ros.core.poses import five_parameter_pose, spherical_pose
from viewplan_ros.core.trajectory import nearest_neighbour_order, order_views, path_length
from viewplan_ros.learning.objects import motor_split, object_assets
from viewplan_ros.learning.sl_dataset import (
    LABEL_BOX, DatasetConfig, generate_dataset, load_dataset,
)
from viewplan_ros.core.coverage import chamfer
from viewplan_ros.learning.sl_policy import SLPolicy
from viewplan_ros.learning.sl_training import pose_errors, predict, train_sl, load_regressor

CFG = DatasetConfig(motors=2, samples=120, shard_size=40, state_points=256)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sl_data")
    generate_dataset(out, CFG, workers=1, progress=False)
    return out


def _rescanned_d(data: dict, i: int, cfg: DatasetConfig) -> np.ndarray:
    """Sample i's label pose scanned again: the seen flags it gives are the stored d."""
    scanner, truth = object_assets(cfg.objects()[int(data["motors"][i])], cfg.sensor,
                                   CoverageConfig(cfg.gt_points))
    params = LABEL_BOX.to_params(data["labels"][i].astype(np.float64))
    scan = scanner.scan(five_parameter_pose(*params), images=False).points
    d = seen_mask(scan, data["clouds"][i, :, :3].astype(np.float64),
                  float(data["seen_thresholds"][i]))
    assert np.array_equal(d, data["clouds"][i, :, 3] > 0.5)
    return d


def test_dataset_round_trip_rescan_reproduces_d(dataset) -> None:
    data = load_dataset(dataset)
    assert data["clouds"].shape == (120, 256, 4) and data["labels"].shape == (120, 5)
    assert np.all(np.abs(data["labels"]) <= 1.0)
    assert [o.name for o in CFG.objects()] == [o.name for o in motor_split("train", 2)]
    for i in (0, 37, 119):
        assert _rescanned_d(data, i, CFG).sum() > 0  # the skip rule: no empty targets


def test_more_points_than_the_dataset_holds_are_refused(dataset, tmp_path) -> None:
    """``points: 1000`` on 256-point clouds trained on all 256 without a word."""
    with pytest.raises(ValueError, match="points: 1000 asked, but the clouds of .* hold 256"):
        train_sl(dataset, "pointnet", tmp_path / "run", {"points": 1000}, progress=False)
    assert not (tmp_path / "run").exists()


def test_dataset_resumes_and_refuses_other_settings(dataset) -> None:
    shard = dataset / "shard_00001.npz"
    before = load_dataset(dataset)["clouds"]
    shard.unlink()
    generate_dataset(dataset, CFG, workers=1, progress=False)  # rewrites only the gap
    assert np.array_equal(load_dataset(dataset)["clouds"], before)
    whole = shard.read_bytes()  # a shard cut short (a copy): named, then made again
    shard.write_bytes(whole[:len(whole) // 2])
    with pytest.raises(ValueError, match=r"dataset shard .*shard_00001\.npz is unreadable .*"
                                         r"'viewplan dataset' with the same arguments"):
        load_dataset(dataset)
    generate_dataset(dataset, CFG, workers=1, progress=False)
    assert np.array_equal(load_dataset(dataset)["clouds"], before)
    with pytest.raises(ValueError, match="other settings"):
        generate_dataset(dataset, DatasetConfig(motors=3, samples=120, shard_size=40),
                         workers=1, progress=False)


@pytest.mark.parametrize("text", ['[{"seed": 1}]', "{not json"])
def test_dataset_refuses_a_folder_whose_manifest_is_not_a_dataset_s(tmp_path, text) -> None:
    """A generate-motors folder (its manifest a list) or a broken manifest: named, kept."""
    (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(ValueError, match="manifest.json is not a dataset manifest"):
        generate_dataset(tmp_path, CFG, workers=1, progress=False)
    assert (tmp_path / "manifest.json").read_text() == text


def test_dataset_over_motors_and_parts_labels_each_object(tmp_path) -> None:
    """The wider set: samples cycle through the motors, then the parts; every label is the
    pose whose scan of that object gives the stored d."""
    cfg = DatasetConfig(motors=1, parts=2, samples=6, shard_size=3, state_points=128)
    manifest = generate_dataset(tmp_path, cfg, workers=1, progress=False)
    used = json.loads(manifest.read_text())["objects_used"]
    assert len(used) == 3 and used[0].startswith("motor_") and used[1].startswith("part_")
    data = load_dataset(tmp_path)
    assert list(data["motors"]) == [0, 1, 2, 0, 1, 2]
    for i in (1, 5):
        _rescanned_d(data, i, cfg)
    with pytest.raises(ValueError, match="other settings"):  # a parts-free set stays apart
        generate_dataset(tmp_path, DatasetConfig(motors=1, samples=6, shard_size=3,
                                                 state_points=128), workers=1, progress=False)


def test_pose_metric_known_answers() -> None:
    unit = LABEL_BOX.to_unit(np.array([1.0, 1.2, 0.3, 0.1, -0.1]))
    e_t, e_r = pose_errors(unit[None], unit[None])
    assert e_t[0] == pytest.approx(0.0, abs=1e-9) and e_r[0] == pytest.approx(0.0, abs=1e-6)
    a = spherical_pose(0.0, math.pi / 2, 0.4)
    b = spherical_pose(math.pi / 2, math.pi / 2, 0.4)
    from viewplan_ros.core.poses import position_error, rotation_error

    assert rotation_error(a, b) == pytest.approx(math.pi / 2)
    assert position_error(a, b) == pytest.approx(0.4 * math.sqrt(2))
    cloud = np.random.default_rng(0).uniform(size=(50, 3))
    assert chamfer(cloud, cloud) == 0.0
    assert chamfer(cloud, cloud + [0.01, 0, 0]) == pytest.approx(0.02, rel=0.3)


def test_tiny_training_beats_predicting_the_mean(dataset, tmp_path) -> None:
    metrics = train_sl(dataset, "pcn", tmp_path, {"epochs": 80, "val_fraction": 0.1,
                                                  "torch_threads": 1}, progress=False)
    model, _ = load_regressor(tmp_path / "model.pt")
    data = load_dataset(dataset)
    pred = predict(model, torch.from_numpy(data["clouds"]))
    mean = np.repeat(data["labels"].mean(0, keepdims=True), len(pred), axis=0)
    err_model = np.abs(pred - data["labels"]).mean()
    err_mean = np.abs(mean - data["labels"]).mean()
    assert err_model < 0.9 * err_mean, (err_model, err_mean)
    assert metrics["parameters"] > 0 and (tmp_path / "log.csv").exists()


def test_train_sl_keeps_a_trained_model_unless_told_to_overwrite(dataset, tmp_path) -> None:
    """A second run into a folder with a model is refused naming what is there, before
    anything is touched; with overwrite it replaces those files only, and no partial
    weights are left behind."""
    run = tmp_path / "run"
    tiny = {"epochs": 1, "torch_threads": 1}
    train_sl(dataset, "pcn", run, tiny, progress=False)
    (run / "notes.txt").write_text("mine\n")
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    with pytest.raises(ValueError, match=r"already holds results \(model\.pt, model\.yaml"):
        train_sl(dataset, "pointnet", run, tiny, progress=False)
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    train_sl(dataset, "pointnet", run, tiny, progress=False, overwrite=True)
    assert yaml.safe_load((run / "model.yaml").read_text())["encoder"] == "pointnet"
    assert (run / "notes.txt").read_text() == "mine\n" and not (run / "model.pt.part").exists()
    load_regressor(run / "model.pt")


def test_nearest_neighbour_and_two_opt_order() -> None:
    pts = np.array([[0, 0, 0], [3, 0, 0], [1, 0, 0], [2, 0, 0]], dtype=float)
    assert nearest_neighbour_order(pts, start=np.array([-1.0, 0, 0])) == [0, 2, 3, 1]
    order, length = order_views(pts, start=np.array([-1.0, 0, 0]))
    assert length == pytest.approx(4.0) and order == [0, 2, 3, 1]
    crossing = np.array([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    order, length = order_views(crossing)
    assert length <= path_length(crossing, [0, 1, 2, 3]) and length == pytest.approx(3.0)


def test_sl_planner_returns_an_ordered_multi_pose_path(dataset, tmp_path) -> None:
    train_sl(dataset, "pcn", tmp_path, {"epochs": 2, "torch_threads": 1}, progress=False)
    from viewplan_ros.core.inspection import InspectionEpisode, TaskConfig
    from viewplan_ros.core.runner import planning_request

    objects = motor_split("test", 1)
    config = TaskConfig.roi_task(3, 60, state_points=256)
    _, truth = object_assets(objects[0], config.sensor, config.coverage)
    episode = InspectionEpisode(truth, config)
    episode.reset(seed=3)
    policy = SLPolicy(tmp_path / "model.pt")
    poses = policy.plan(planning_request(episode))
    assert len(poses) == 3
    positions = np.array([p.position for p in poses])
    best = min(path_length(positions, list(o)) for o in __import__("itertools").permutations(
        range(3)))
    assert policy.last_path_length == pytest.approx(best)
    assert all(np.all(np.isfinite(p.position)) for p in poses)


def _shipped_roi_episodes(count: int, n_rois: int = 1):
    """RoI episodes of test motors as ``viewplan evaluate`` plans them (planning requests)."""
    from viewplan_ros.core.inspection import TaskConfig
    from viewplan_ros.learning.envs import InspectionEnv

    objects = motor_split("test", count)
    env = InspectionEnv(objects, TaskConfig.roi_task(n_rois, 150))
    for k in range(count):
        env.reset(seed=k, options={"object_index": k})
        yield env


def test_sl_modes_search_sees_more_of_the_roi_than_the_regressed_pose() -> None:
    """On test motors the served search mode's first view sees clearly more of the RoI (true
    rescan) than the pose as regressed, and its views look at the RoI; unknown modes are
    refused by name."""
    from viewplan_ros.core.runner import planning_request

    with pytest.raises(ValueError, match="unknown sl mode 'best'.*regress"):
        SLPolicy(mode="best")
    policies = {m: SLPolicy(mode=m) for m in ("regress", "aim", "search")}
    assert policies["search"].label == "sl" and policies["regress"].label == "sl-regress"
    coverage = {m: [] for m in policies}
    for env in _shipped_roi_episodes(4):
        episode, truth = env.episode, env.episode.ground_truth
        roi = episode.rois[0]
        for mode, policy in policies.items():
            (pose,) = policy.plan(planning_request(episode))
            seen = seen_mask(env.scanner.scan(pose, images=False).points, truth.points,
                             truth.seen_threshold)
            coverage[mode].append(100.0 * seen[roi].mean())
            if mode != "regress":
                towards = truth.points[roi].mean(axis=0) - pose.position
                angle = math.degrees(math.acos(np.clip(
                    pose.optical_axis @ towards / np.linalg.norm(towards), -1, 1)))
                assert angle < 5.0  # aimed at the RoI's (state) centroid
    means = {m: float(np.mean(v)) for m, v in coverage.items()}
    assert means["search"] >= means["regress"] + 5.0, means


def test_sl_plans_in_the_object_frame_wherever_the_object_is() -> None:
    """The regressor learnt object-centred clouds: an object placed elsewhere (a turntable)
    gets the same views, moved with it."""
    from dataclasses import replace

    from viewplan_ros.core.runner import planning_request

    policy = SLPolicy()
    env = next(_shipped_roi_episodes(1))
    request = planning_request(env.episode)
    shift = np.array([0.4, -0.2, 0.1])
    state = np.array(request.state, dtype=np.float64)
    state[:, :3] += shift
    moved = replace(request, state=state, centre=np.asarray(request.centre) + shift,
                    rois=[np.asarray(r) + shift for r in request.rois])
    (here,), (there,) = policy.plan(request), policy.plan(moved)
    assert np.allclose(there.position, here.position + shift, atol=1e-6)
    assert np.allclose(there.rotation, here.rotation, atol=1e-6)
