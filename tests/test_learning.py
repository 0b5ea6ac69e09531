"""Environments, encoders, training, checkpoints and evaluation (tiny settings)."""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml
import gymnasium as gym
from stable_baselines3 import SAC
from gymnasium.utils.env_checker import check_env

from viewplan_ros.core.coverage import CoverageConfig
from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.learning.encoders import (
    ENCODERS, ball_query, build_encoder, count_parameters, farthest_point_sampling,
)
from viewplan_ros.learning.envs import InspectionEnv
from viewplan_ros.learning.extractors import PointCloudExtractor, summarise_unseen
from viewplan_ros.learning.evaluation import evaluate_policy
from viewplan_ros.learning.objects import ObjectSpec, motor_split, split_of
from viewplan_ros.core.policies import (
    CRITIC_DRAWS, MAX_CRITIC_DRAWS, RL_STALL_CONE_DEG, PlanningRequest, PolicyOptions, make_policy,
)
from viewplan_ros.learning.policy_io import CheckpointError, RLPolicy, draw_actions, load_policy
from viewplan_ros.learning.training import (
    ConfigError, ValidationCallback, acting, export_policy, load_config, train,
)

REPO = Path(__file__).resolve().parent.parent
TINY_TASK = TaskConfig(state_points=64, coverage=CoverageConfig(gt_points=600))
TINY_SIZES = {"mlp1": [16], "mlp2": [32], "tnet_mlp": [16], "tnet_head": [16]}


@pytest.fixture(scope="module")
def motors() -> list[ObjectSpec]:
    return motor_split("train", 2)


@pytest.mark.parametrize("config", [
    TINY_TASK, replace(TINY_TASK, state="v1"),
    TaskConfig.roi_task(2, 40, state_points=128, coverage=CoverageConfig(gt_points=600)),
], ids=["coverage-v2", "coverage-v1", "roi"])
def test_environment_passes_the_checker(motors, config) -> None:
    env = InspectionEnv(motors, config)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape
    if config.task == "roi":
        assert info["views"] == 0 and np.count_nonzero(obs[:, 3] == -1) == 80
    else:
        assert info["views"] == 1 and info["coverage"] > 5.0  # the initial acquisition


def test_environment_is_deterministic_under_a_seed(motors) -> None:
    def rollout() -> list:
        env = InspectionEnv(motors, TINY_TASK)
        obs, _ = env.reset(seed=7)
        out = [obs.copy()]
        rng = np.random.default_rng(3)
        for _ in range(4):
            obs, reward, *_ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            out += [obs.copy(), reward]
        return out

    a, b = rollout(), rollout()
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_episode_ends_at_budget_or_target_with_bonus(motors) -> None:
    env = InspectionEnv(motors, TINY_TASK.with_budget(3))
    env.reset(seed=0)
    far_away = np.array([0.0, 0.0, 1.0], dtype=np.float32)  # r = 1 m: sees nothing
    _, reward, terminated, truncated, _ = env.step(far_away)
    assert reward == 0.0 and not (terminated or truncated)
    _, _, terminated, truncated, info = env.step(far_away)
    assert truncated and not terminated and info["views"] == 3
    easy = InspectionEnv(motors, TINY_TASK.with_target(20.0))
    easy.reset(seed=0)
    _, reward, terminated, _, info = easy.step(np.array([0.5, 0.0, -0.1], dtype=np.float32))
    assert info["coverage"] >= 20.0 and terminated and reward > 1.0


def test_motor_splits_never_overlap() -> None:
    train = {o.index for o in motor_split("train", 70)}
    val = {o.index for o in motor_split("val", 15)}
    test = {o.index for o in motor_split("test", 15)}
    assert not (train & val or train & test or val & test)
    assert all(split_of(i) == "test" for i in test)


@pytest.mark.parametrize("name", sorted(ENCODERS))
def test_encoders_are_permutation_invariant(name) -> None:
    torch.manual_seed(0)
    net = build_encoder(name, 4, "cpu").eval()
    x = torch.randn(2, 256, 4) * 0.1
    perm = torch.randperm(256)
    with torch.no_grad():
        a, b = net(x), net(x[:, perm])
    assert a.shape == (2, net.out_features)
    if name == "pointnet2":  # FPS starts at point 0: a permutation changes the centres
        assert torch.isfinite(a).all()
    else:
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)


def test_paper_sizes_keep_the_papers_weight_ratio() -> None:
    pointnet = count_parameters(build_encoder("pointnet", 4, "paper"))
    pcn = count_parameters(build_encoder("pcn", 4, "paper"))
    assert 2.5 < pointnet / pcn < 4.5  # "about 3x the weights of its PCN"
    assert count_parameters(build_encoder("pcn", 4, "cpu")) < pcn / 5


def test_farthest_point_sampling_and_ball_query() -> None:
    xyz = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [0.01, 0, 0], [0, 1, 0]]])
    idx = farthest_point_sampling(xyz, 3)
    assert idx[0].tolist() == [0, 1, 3]
    groups = ball_query(xyz, xyz[:, :1], radius=0.05, k=3)
    assert set(groups[0, 0].tolist()) == {0, 2}  # padded with the nearest point


def test_unseen_summary_known_answer_and_v1_refusal() -> None:
    """Centroid and direction of the d = -1 points, seen centroid, unseen fraction."""
    state = torch.tensor([[[0.1, 0, 0, -1], [0.3, 0, 0, -1], [0, 0.2, 0, 1], [0, 0, 0, 0]]])
    torch.testing.assert_close(summarise_unseen(state), torch.tensor(
        [[0.2, 0, 0, 1, 0, 0, 0, 0.2, 0, 0.5]]))
    assert torch.all(summarise_unseen(state[:, 2:])[0, :6] == 0)  # nothing unseen: zeros
    space = gym.spaces.Box(-2, 2, (32, 4), np.float32)
    extractor = PointCloudExtractor(space, sizes=TINY_SIZES, unseen_summary=True)
    assert extractor(torch.zeros(2, 32, 4)).shape == (2, extractor.features_dim)
    with pytest.raises(ValueError, match="d column"):
        PointCloudExtractor(gym.spaces.Box(-2, 2, (32, 3), np.float32), unseen_summary=True)


def _tiny_config(run_steps: int) -> dict:
    cfg = load_config("sac_coverage_v2.yaml")
    cfg.update(n_envs=1, total_timesteps=run_steps, checkpoint_every=10**6, torch_threads=1,
               bf16=False, save_replay_buffer=False, net_arch=[32, 32])
    cfg["task"] = {"task": "coverage", "state": "v2", "state_points": 64, "gt_points": 600,
                   "max_views": 3}
    cfg["motors"] = {"set_seed": 0, "train": 1, "val": 0}
    cfg["encoder"] = {"name": "pointnet", "sizes": TINY_SIZES}
    cfg["sac"].update(learning_starts=100, buffer_size=2000, batch_size=32,
                      learning_rate=3e-3, use_sde=False)
    return cfg


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A short real SAC run on one motor (a few hundred steps)."""
    run = tmp_path_factory.mktemp("run")
    train(_tiny_config(700), run, device="cpu", progress=False)
    return run


def test_short_training_beats_random(trained, motors) -> None:
    """Three views: a random agent wastes about half of them beyond the far bound."""
    objects = motor_split("train", 1)
    config = TaskConfig(state_points=64, coverage=CoverageConfig(gt_points=600)).with_budget(3)
    learned = evaluate_policy("rl", objects, config, 6, seed=5,
                              checkpoint=str(trained / "final" / "policy.pt"))
    random = evaluate_policy("random", objects, config, 6, seed=5)
    assert learned["mean_final_coverage"] > random["mean_final_coverage"] + 5.0, (
        learned["mean_final_coverage"], random["mean_final_coverage"])
    assert (trained / "progress.csv").exists() and (trained / "training.json").exists()


def test_policy_seed_draws_again_on_the_same_episodes(trained) -> None:
    """``policy_seed`` (``viewplan evaluate --policy-seed``): the same episodes (objects,
    first view) with the policy's own draws from another seed; by default the episodes'."""
    objects = motor_split("train", 1)
    config = TINY_TASK.with_budget(3)

    def run(**kwargs) -> dict:
        return evaluate_policy("rl", objects, config, 2, seed=5, action_mode="sample",
                               checkpoint=str(trained / "final" / "policy.pt"), **kwargs)

    base, same, other = run(), run(policy_seed=5), run(policy_seed=6)
    assert [r["actions"] for r in base["rows"]] == [r["actions"] for r in same["rows"]]
    assert [r["actions"] for r in base["rows"]] != [r["actions"] for r in other["rows"]]
    assert ([r["coverage_per_view"][0] for r in base["rows"]]
            == [r["coverage_per_view"][0] for r in other["rows"]])


def test_training_resumes_from_its_checkpoint(trained) -> None:
    before = json.loads((trained / "training.json").read_text())["timesteps"]
    train(_tiny_config(before + 50), trained, device="cpu", resume=True, progress=False)
    assert json.loads((trained / "training.json").read_text())["timesteps"] == before + 50


def test_validation_after_resume_continues_where_it_stopped(tmp_path) -> None:
    """Resumed at 6,000 steps: next evaluation at 7,000, and the best score so far comes from
    eval.csv, so a worse policy does not replace best/."""
    (tmp_path / "best").mkdir()
    (tmp_path / "eval.csv").write_text("timesteps,success_rate,mean_views,final_coverage\n"
                                       "5000,0.7,3.9,90.4\n6000,0.6,4.0,91.0\n")
    callback = ValidationCallback(None, tmp_path, every=1000, episodes=1, export=None)
    callback.model = SimpleNamespace(num_timesteps=6000)
    callback._on_training_start()
    assert callback.next_at == 7000 and callback.best == (0.7, -3.9, 90.4)


def test_critic_serving_validation_in_training_and_after(tmp_path) -> None:
    """eval.action_mode: critic validates as rl is served and names the mode in best/;
    ``viewplan validate`` re-scores every saved checkpoint of a run the same way."""
    cfg = _tiny_config(300)
    cfg.update(checkpoint_every=150)
    cfg["motors"] = {"set_seed": 0, "train": 1, "val": 1}
    cfg["eval"] = {"every": 150, "episodes": 2, "action_mode": "critic"}
    run = tmp_path / "run"
    train(cfg, run, device="cpu", progress=False)
    assert yaml.safe_load((run / "best" / "policy.yaml").read_text())["action_mode"] == "critic"
    assert RLPolicy(run / "best" / "policy.pt").label == "rl-critic"
    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "validate", "--run-dir",
                          str(run), "--action-mode", "critic", "--quiet"], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = (run / "validation_critic.csv").read_text().splitlines()
    assert rows[0] == "timesteps,success_rate,mean_views,final_coverage"
    assert [r.split(",")[0] for r in rows[1:]] == ["150", "300"]
    # the same episodes, seeds and draws as the training's own critic validation (the
    # last zip is the final model, saved after one more gradient step than step 300's)
    trained_rows = (run / "eval.csv").read_text().splitlines()[1:]
    assert [float(v) for v in rows[1].split(",")] == [
        float(v) for v in trained_rows[0].split(",")]
    assert (run / "best_critic" / "policy.pt").is_file()
    # a second validation in that mode would replace the pick: refused unless --overwrite
    picked_before = (run / "best_critic" / "policy.pt").read_bytes()
    again = [sys.executable, "-m", "viewplan_ros.cli", "validate", "--run-dir", str(run),
             "--action-mode", "critic", "--episodes", "1", "--quiet"]
    refused = subprocess.run(again, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and ("already holds a critic validation (validation_critic"
                                        ".csv, best_critic): --overwrite") in refused.stderr
    assert (run / "best_critic" / "policy.pt").read_bytes() == picked_before
    assert (run / "validation_critic.csv").read_text().splitlines() == rows
    redone = subprocess.run(again + ["--overwrite"], cwd=REPO, capture_output=True, text=True,
                            timeout=300)
    assert redone.returncode == 0, redone.stderr
    # validation acts exactly as the planner serves the exported policy, not as the mean
    model = SAC.load(run / "checkpoints" / "sac_150_steps.zip", device="cpu")
    export_policy(model, tmp_path / "served", cfg)
    served = RLPolicy(tmp_path / "served" / "policy.pt", seed=0)
    validating, mean = acting(model, "critic"), acting(model, "mean")
    rng = np.random.default_rng(0)
    states = [np.column_stack([rng.uniform(-0.1, 0.1, (64, 3)), rng.choice([-1.0, 1.0], 64)])
              .astype(np.float32) for _ in range(5)]
    picked = [validating(state) for state in states]
    np.testing.assert_allclose(picked, [served.action(state) for state in states], atol=1e-6)
    assert any(not np.allclose(p, mean(state)) for p, state in zip(picked, states))
    bad = dict(cfg, eval={"every": 150, "episodes": 2, "action_mode": "greedy"})
    with pytest.raises(ConfigError, match="eval.action_mode"):
        train(bad, tmp_path / "bad", device="cpu", progress=False)
    missing = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "validate",
                              "--run-dir", str(tmp_path / "nothing")], cwd=REPO,
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode != 0 and "config.yaml" in missing.stderr


def test_checkpoints_load_safely_and_fail_clearly(trained, tmp_path) -> None:
    policy = RLPolicy(trained / "final" / "policy.pt")
    state = np.random.default_rng(0).uniform(-0.1, 0.1, (300, 4)).astype(np.float32)
    state[:, 3] = -1
    a, b = policy.action(state), policy.action(state)
    assert a.shape == (3,) and np.array_equal(a, b) and np.all(np.abs(a) <= 1)
    with pytest.raises(ValueError, match="columns"):
        policy.action(state[:, :3])
    bad = tmp_path / "corrupt"
    bad.mkdir()
    (bad / "policy.pt").write_bytes(b"not a torch file")
    (bad / "policy.yaml").write_text((trained / "final" / "policy.yaml").read_text())
    with pytest.raises(CheckpointError, match="corrupt"):
        load_policy(bad / "policy.pt")
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    (wrong / "policy.pt").write_bytes((trained / "final" / "policy.pt").read_bytes())
    meta = yaml.safe_load((trained / "final" / "policy.yaml").read_text())
    meta["net_arch"] = [64, 64]
    (wrong / "policy.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(CheckpointError, match="does not match"):
        load_policy(wrong / "policy.pt")
    for key, value in (("encoder", "pointnet"), ("net_arch", 256)):  # hand-edited
        (wrong / "policy.yaml").write_text(yaml.safe_dump({**meta, key: value}))
        with pytest.raises(CheckpointError, match="policy.yaml does not describe a policy"):
            load_policy(wrong / "policy.pt")
    for key, value, message in (  # said naming the file, before any view is taken
            ("observation_shape", [-256, 4], "observation_shape must be two whole numbers"),
            ("observation_shape", [0, 4], "observation_shape must be two whole numbers"),
            ("task", "roi", "task must be a mapping"),  # skipped the trained-task check
            ("action_mode", 3, "action_mode must be one of")):
        (wrong / "policy.yaml").write_text(yaml.safe_dump({**meta, key: value}))
        with pytest.raises(CheckpointError, match=f"policy.yaml: {message}"):
            load_policy(wrong / "policy.pt")
    with pytest.raises(CheckpointError, match="not found"):
        load_policy(tmp_path / "missing" / "policy.pt")
    # a checkpoint is served only for the task it was trained for
    task = yaml.safe_load((trained / "final" / "policy.yaml").read_text())["task"]["task"]
    other = "roi" if task == "coverage" else "coverage"
    with pytest.raises(CheckpointError, match=f"trained for the {task} task, not {other}"):
        RLPolicy(trained / "final" / "policy.pt", task=other)


def test_critic_mode_picks_a_valued_candidate_reproducibly(trained) -> None:
    """Best of the mean and 16 samples by the twin critics: in bounds, repeatable under a
    seed, and never valued below the mean action it also considered."""
    checkpoint = trained / "final" / "policy.pt"
    state = np.random.default_rng(1).uniform(-0.1, 0.1, (64, 4)).astype(np.float32)
    state[:, 3] = np.where(state[:, 0] > 0, -1, 1)
    first, second = (RLPolicy(checkpoint, seed=3, mode="critic") for _ in range(2))
    a = first.action(state)
    assert np.array_equal(a, second.action(state)) and np.all(np.abs(a) <= 1)
    policy = first.policy
    obs, _ = policy.obs_to_tensor(state)
    with torch.no_grad():
        def value(action):
            q = policy.critic(obs, torch.as_tensor(action, dtype=torch.float32)[None])
            return float(torch.min(torch.cat(q, dim=1)))
        assert value(a) >= value(RLPolicy(checkpoint, mode="mean").action(state)) - 1e-5
        # the same seed draws the same 16 candidates: the choice is the best valued of them
        replay = RLPolicy(checkpoint, seed=3, mode="critic")
        candidates = draw_actions(replay.policy, obs, replay.candidates, replay.generator)
        assert value(a) >= max(value(c.numpy()) for c in candidates) - 1e-5
    with pytest.raises(ValueError, match="unknown action mode"):
        RLPolicy(checkpoint, mode="greedy")


def test_critic_draws_come_from_the_caller_the_checkpoint_or_the_default(trained, tmp_path
                                                                         ) -> None:
    """How many actor draws critic serving ranks: the caller's number, else policy.yaml's
    ``critic_draws``, else CRITIC_DRAWS; the choice is the best valued of exactly that many
    seeded draws and the mean. A bad number in either place is refused, named."""
    checkpoint = trained / "final" / "policy.pt"
    assert RLPolicy(checkpoint, mode="critic").candidates == CRITIC_DRAWS
    assert make_policy("rl", PolicyOptions(checkpoint=str(checkpoint), action_mode="critic",
                                           critic_draws=5)).candidates == 5
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    (shipped / "policy.pt").write_bytes(checkpoint.read_bytes())
    meta = yaml.safe_load((trained / "final" / "policy.yaml").read_text())
    (shipped / "policy.yaml").write_text(yaml.safe_dump({**meta, "critic_draws": 48}))
    many = RLPolicy(shipped / "policy.pt", seed=3, mode="critic")
    assert many.candidates == 48
    assert RLPolicy(shipped / "policy.pt", mode="critic", candidates=7).candidates == 7
    state = np.random.default_rng(1).uniform(-0.1, 0.1, (64, 4)).astype(np.float32)
    state[:, 3] = np.where(state[:, 0] > 0, -1, 1)
    chosen = many.action(state)
    replay = RLPolicy(shipped / "policy.pt", seed=3, mode="critic")
    obs, _ = replay.policy.obs_to_tensor(state)
    with torch.no_grad():
        mean = replay.policy.actor(obs, deterministic=True)
        offered = torch.cat([mean, draw_actions(replay.policy, obs, 48, replay.generator)])
        q = torch.cat(replay.policy.critic(obs.expand(len(offered), -1, -1), offered), dim=1)
    np.testing.assert_allclose(chosen, offered[int(q.min(dim=1).values.argmax())].numpy(),
                               atol=1e-5)
    for bad in (0, -3, 4096, 2.5, "many", True):
        (shipped / "policy.yaml").write_text(yaml.safe_dump({**meta, "critic_draws": bad}))
        with pytest.raises(ValueError, match="policy.yaml.*critic_draws|critic_draws"):
            RLPolicy(shipped / "policy.pt", mode="critic")
    with pytest.raises(ValueError, match="critic draws"):
        RLPolicy(checkpoint, mode="critic", candidates=MAX_CRITIC_DRAWS + 1)


def test_critic_draws_for_a_policy_not_served_by_its_critics_are_refused(trained) -> None:
    """A run's final/ validated in mean mode serves its mean action: draws asked of it
    would go unused and its figures read as critic serving's (an evaluation did). Refused
    with the mode and where it came from, at the planner node's interface too."""
    checkpoint = trained / "final" / "policy.pt"
    assert "action_mode" not in yaml.safe_load((trained / "final" / "policy.yaml").read_text())
    with pytest.raises(ValueError, match=r"64 critic draws.*'mean'.*as its policy.yaml says"):
        RLPolicy(checkpoint, candidates=64)
    with pytest.raises(ValueError, match=r"critic draws.*'sample'"):
        make_policy("rl", PolicyOptions(checkpoint=str(checkpoint), action_mode="sample",
                                        critic_draws=8))
    assert RLPolicy(checkpoint).label == "rl-mean"  # no draws asked: served as it says


def _view_direction(policy: RLPolicy, state: np.ndarray) -> np.ndarray:
    pose = policy.plan(PlanningRequest(state=state))[0]
    return pose.position / np.linalg.norm(pose.position)


@pytest.mark.parametrize("mode", ["mean", "critic"])
def test_a_view_that_gained_nothing_is_not_planned_again(trained, mode) -> None:
    """The state does not record the views taken: after a view that saw nothing new the
    policy meets the state it planned that view from. The stall rule keeps the next view
    out of that view's cone; a view that gained keeps nothing out; reset() forgets."""
    checkpoint = trained / "final" / "policy.pt"
    state = np.random.default_rng(1).uniform(-0.1, 0.1, (64, 4)).astype(np.float32)
    state[:, 3] = np.where(state[:, 0] > 0, -1, 1)
    policy = RLPolicy(checkpoint, seed=3, mode=mode)
    first = _view_direction(policy, state)
    again = _view_direction(policy, state)  # the same state: the first view gained nothing
    assert len(policy.stalled) == 1 and np.allclose(policy.stalled[0], first)
    assert float(first @ again) <= np.cos(np.radians(RL_STALL_CONE_DEG)) + 1e-9
    gained = state.copy()
    gained[:, 3] = 1.0  # every point seen since: that view gained
    _view_direction(policy, gained)
    assert len(policy.stalled) == 1  # the view planned from `state` again gained
    policy.reset()
    after = _view_direction(policy, state)
    assert policy.stalled == [] and (mode != "mean" or np.allclose(after, first))
    off = RLPolicy(checkpoint, seed=3, mode=mode, stall_cone_deg=0.0)
    off_first = _view_direction(off, state)
    if mode == "mean":  # without the rule the same state gives the same view again
        assert np.allclose(_view_direction(off, state), off_first) and off.stalled == []
    with pytest.raises(ValueError, match="stall rule"):
        RLPolicy(checkpoint, stall_cone_deg=95.0)


@pytest.mark.parametrize("mode", ["sample", "critic"])
def test_an_inspection_plans_the_same_views_whatever_came_before(trained, mode) -> None:
    """reset() starts the policy's draws again from its seed: an object inspected after
    another is planned as when it comes first (a planner serves many inspections; an
    evaluation's episodes must not depend on their order). Without a reset the draws go
    on, so the same state gets other views."""
    rng = np.random.default_rng(4)
    first, other = (rng.uniform(-0.1, 0.1, (64, 4)).astype(np.float32) for _ in range(2))
    for state in (first, other):
        state[:, 3] = np.where(state[:, 0] > 0, -1, 1)
    policy = RLPolicy(trained / "final" / "policy.pt", seed=7, mode=mode, stall_cone_deg=0.0)
    alone = [_view_direction(policy, first) for _ in range(3)]
    assert not all(np.allclose(v, alone[0]) for v in alone[1:])  # the draws went on
    policy.reset()
    _view_direction(policy, other)
    policy.reset()
    np.testing.assert_allclose([_view_direction(policy, first) for _ in range(3)], alone)
    reseeded = RLPolicy(trained / "final" / "policy.pt", seed=8, mode=mode,
                        stall_cone_deg=0.0)
    assert not np.allclose([_view_direction(reseeded, first) for _ in range(3)], alone)


def test_critic_serving_keeps_to_the_allowed_actions(trained) -> None:
    """Critic serving with an ``allowed`` test: the best valued allowed candidate (redrawn
    and then uniform where the actor's draws are all refused); where nothing is allowed,
    still a valid action."""
    policy = RLPolicy(trained / "final" / "policy.pt", seed=3, mode="critic")
    state = np.random.default_rng(1).uniform(-0.1, 0.1, (64, 4)).astype(np.float32)
    state[:, 3] = np.where(state[:, 0] > 0, -1, 1)
    free = policy.action(state)
    side = float(np.sign(free[0]) or 1.0)
    other = policy.action(state, allowed=lambda a: np.sign(a[:, 0]) == -side)
    assert np.sign(other[0]) == -side
    narrow = policy.action(state, allowed=lambda a: np.abs(a[:, 2] + 0.9) < 0.1)
    assert abs(narrow[2] + 0.9) < 0.1
    none = policy.action(state, allowed=lambda a: np.zeros(len(a), dtype=bool))
    assert np.all(np.isfinite(none)) and np.all(np.abs(none) <= 1)


def test_evaluate_command_json_shape(tmp_path) -> None:
    """... and with --overwrite, evaluate and plot replace the files an earlier run left
    (without it they refuse: test_registry's table)."""
    result, figure = tmp_path / "result.json", tmp_path / "figure.png"
    result.write_text("an earlier result")
    figure.write_text("an earlier figure")
    out = subprocess.run(
        [sys.executable, "-m", "viewplan_ros.cli", "evaluate", "--policy", "random", "--policy",
         "heuristic", "--motors", "1", "--episodes", "2", "--gt-points", "600",
         "--state-points", "64", "--json", "--out", str(result), "--overwrite"],
        capture_output=True, text=True, timeout=300, cwd=REPO)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert json.loads(result.read_text()) == data
    plot = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "plot", "--evals",
                           str(result), "--out", str(figure), "--overwrite"],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert plot.returncode == 0, plot.stderr
    assert figure.read_bytes().startswith(b"\x89PNG")
    assert [r["policy"] for r in data["results"]] == ["random", "heuristic"]
    for r in data["results"]:
        assert {"success_rate", "mean_views", "median_views", "mean_coverage_per_view",
                "rows"} <= set(r)
        assert len(r["rows"]) == 2 and len(r["mean_coverage_per_view"]) == 10
        index = int(r["objects"][0].rsplit("_", 1)[1])
        assert len(r["objects"]) == 1 and split_of(index) == "test"  # never a training motor


def test_roi_evaluation_reports_first_view_cloud_metrics(motors) -> None:
    """Every policy gets SL's single-shot metrics on the same RoIs; greedy's first view sees
    most of a single RoI, so its Chamfer distance is small and its coverage high."""
    config = TaskConfig.roi_task(1, 40, state_points=64, coverage=CoverageConfig(gt_points=400))
    greedy = evaluate_policy("greedy", motors, config, 2, seed=3)
    random = evaluate_policy("random", motors, config, 2, seed=3)
    for result in (greedy, random):
        assert {"first_view_roi_coverage", "first_view_chamfer_mm"} <= set(result["rows"][0])
    assert greedy["mean_first_view_roi_coverage"] >= 80.0
    assert greedy["mean_first_view_chamfer_mm"] < 40.0
    assert [r["rois"] for r in greedy["rows"]] == [1, 1]


# -- the planner node serving a checkpoint -----------------------------------------------------
from test_nodes_inprocess import FAST_TRACKER, _capture_into_tracker  # noqa: E402
from viewplan_ros.nodes import interfaces as ifc  # noqa: E402
from viewplan_ros.nodes.conversions import msg_to_pose  # noqa: E402
from viewplan_ros.nodes.planner_node import PlannerNode  # noqa: E402
from viewplan_ros.nodes.tracker_node import TrackerNode  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


def test_planner_serves_an_rl_checkpoint_through_next_view(make_graph, sphere_path, trained
                                                           ) -> None:
    checkpoint = str(trained / "final" / "policy.pt")
    graph = make_graph({"mesh": sphere_path, "policy": "rl", "checkpoint": checkpoint,
                        **FAST_TRACKER}, TrackerNode, PlannerNode)
    _capture_into_tracker(graph, sphere_path)
    plan = graph.next_view()
    assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1
    pose = msg_to_pose(plan.poses[0].pose)
    expected = RLPolicy(checkpoint)
    assert np.all(np.isfinite(pose.position)) and np.linalg.norm(pose.position) <= 1.0 + 1e-6
    assert expected.max_radius == 1.0


def test_planner_refuses_an_unknown_action_mode_and_keeps_serving(make_graph, trained
                                                                  ) -> None:
    checkpoint = str(trained / "final" / "policy.pt")
    graph = make_graph({"policy": "rl", "checkpoint": checkpoint}, PlannerNode)
    planner = graph.nodes[0]
    served = planner.policy
    result = planner.set_parameters([Parameter("action_mode", value="telepathy")])[0]
    assert not result.successful and "telepathy" in result.reason
    assert planner.policy is served and planner.policy.mode == "mean"
    assert planner.set_parameters([Parameter("action_mode", value="critic")])[0].successful
    assert planner.policy.mode == "critic"
    # the stall rule's parameters rebuild the policy with them (0 degrees: no rule)
    assert planner.policy.cos_stall == pytest.approx(np.cos(np.radians(RL_STALL_CONE_DEG)))
    assert planner.set_parameters([Parameter("rl_stall_cone_deg", value=30.0),
                                   Parameter("rl_stall_gain", value=0.05)])[0].successful
    assert planner.policy.cos_stall == pytest.approx(np.cos(np.radians(30.0)))
    assert planner.policy.stall_gain == 0.05
    assert planner.set_parameters([Parameter("rl_stall_cone_deg", value=0.0)])[0].successful
    assert planner.policy.cos_stall is None
    # critic_draws rebuilds it with that many draws; 0 is the checkpoint's (here the default)
    assert planner.policy.candidates == CRITIC_DRAWS
    assert planner.set_parameters([Parameter("critic_draws", value=40)])[0].successful
    assert planner.policy.candidates == 40
    served = planner.policy  # draws asked of a mean-serving policy: refused, it keeps serving
    result = planner.set_parameters([Parameter("action_mode", value="mean")])[0]
    assert not result.successful and "critic draws" in result.reason
    assert planner.policy is served and planner.get_parameter("action_mode").value == "critic"
    assert planner.set_parameters([Parameter("critic_draws", value=0)])[0].successful
    assert planner.policy.candidates == CRITIC_DRAWS


def test_planner_reports_a_missing_checkpoint(make_graph, tmp_path) -> None:
    graph = make_graph({"policy": "rl", "checkpoint": str(tmp_path / "nope.pt")}, PlannerNode)
    plan = graph.next_view()
    assert not plan.poses and plan.header.frame_id.startswith(ifc.PLAN_ERROR_PREFIX)
    assert "nope.pt" in plan.header.frame_id


def test_training_under_a_robot_cell(tmp_path) -> None:
    """``cell:`` in a training config: the env makes every view feasible in the cell (as the
    planner serves them); a cell that does not load or an unknown mode is a ConfigError."""
    cfg = _tiny_config(40)
    cfg["sac"].update(learning_starts=20)
    cfg["cell"] = "default"
    train(cfg, tmp_path / "run", device="cpu", progress=False)
    assert json.loads((tmp_path / "run" / "training.json").read_text())["timesteps"] == 40
    from viewplan_ros.learning.training import ConfigError, validate_config

    with pytest.raises(ConfigError, match="cell: .*not_a_cell.yaml"):
        validate_config({**cfg, "cell": str(tmp_path / "not_a_cell.yaml")})
    with pytest.raises(ConfigError, match="infeasible"):
        validate_config({**cfg, "infeasible": "ignore"})
