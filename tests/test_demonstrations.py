"""RL from demonstrations: the cache oracle's episodes, cloning, critic pre-training, the
training hook and its config (tiny settings: one motor, 16 candidates, a small ground truth)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from viewplan_ros.core.coverage import CoverageConfig
from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.core.poses import spherical_pose
from viewplan_ros.learning import demonstrations as demo
from viewplan_ros.learning.envs import InspectionEnv
from viewplan_ros.learning.objects import motor_split
from viewplan_ros.learning.training import (
    ConfigError, load_config, policy_kwargs, train, validate_config,
)

TINY_TASK = TaskConfig(state_points=64, coverage=CoverageConfig(gt_points=600)).with_budget(4)
TINY_SIZES = {"mlp1": [16], "mlp2": [32], "tnet_mlp": [16], "tnet_head": [16]}


def _settings(cache: Path, **kwargs) -> demo.DemoSettings:
    base = dict(episodes_per_object=3, epsilon=0.0, counterfactuals=4, directions=16,
                range_fractions=(0.35,),
                cache_dir=str(cache), bc_epochs=40, bc_batch_size=8, bc_learning_rate=3e-3)
    return demo.DemoSettings(**{**base, **kwargs})


@pytest.fixture(scope="module")
def rollout(tmp_path_factory):
    """Oracle episodes on one training motor, its caches in a temporary folder."""
    folder = tmp_path_factory.mktemp("demo_cache")
    objects = motor_split("train", 1)
    settings = _settings(folder)
    demos = demo.collect_demonstrations(objects, TINY_TASK, settings, seed=3)
    oracle = demo.CacheOracle.for_object(objects[0], TINY_TASK,
                                         settings.candidates(TINY_TASK.max_radius), folder)
    return objects, settings, demos, oracle


def test_oracle_actions_lie_in_the_box_and_take_the_oracles_view(rollout) -> None:
    objects, _, demos, oracle = rollout
    kinds = np.bincount(demos.kind, minlength=3)
    assert kinds[demo.ORACLE] >= 3 and kinds[demo.RANDOM] == 0 and demos.meta["episodes"] == 3
    assert kinds[demo.COUNTERFACTUAL] == 4 * kinds[demo.ORACLE]
    assert np.all(np.abs(demos.actions) <= 1.0)
    env = InspectionEnv(objects, TINY_TASK)
    env.reset(seed=3 * 100_003, options={"object_index": 0})
    for action, candidate in zip(demos.actions, demos.candidate):
        pose = spherical_pose(*env.box.to_params(action), env.episode.centre)
        want = oracle.cache.pose(int(candidate))
        np.testing.assert_allclose(pose.position, want.position, atol=1e-5)
        np.testing.assert_allclose(pose.rotation, want.rotation, atol=1e-5)
    # replayed in the env, each action sees what the cache says its candidate sees, and a
    # cache-labelled branch is the step the env takes
    taken = demos.kind == demo.ORACLE
    first = taken & (demos.episode == 0)
    for action, candidate in zip(demos.actions[first], demos.candidate[first]):
        tracker = env.episode.tracker
        expected = tracker.seen | oracle.cache.seen(int(candidate))[oracle.index]
        branch_obs, branch_reward, *branch_ends = oracle.branch(int(candidate), env)
        obs, reward, *ends, _ = env.step(action)
        assert np.mean(tracker.seen != expected) < 0.005
        assert np.mean(obs != branch_obs) < 0.01 and ends == branch_ends
        assert reward == pytest.approx(branch_reward, abs=0.02)
    np.testing.assert_array_equal(obs, demos.next_obs[first][-1])
    ends = np.flatnonzero(taken)[np.r_[np.diff(demos.episode[taken]) != 0, True]]
    assert np.all(demos.dones[ends])  # every episode ends in its last taken step


def test_roi_demonstrations_are_greedy_on_the_unseen_roi_points(rollout, tmp_path) -> None:
    """RoI task: each episode draws its number of RoIs (and budget); the oracle takes the
    candidate that sees most unseen RoI points, and its branches are the env's steps."""
    objects, settings, _, oracle = rollout
    task = TaskConfig.roi_task(1, 60, state_points=64, sensor=TINY_TASK.sensor,
                               coverage=TINY_TASK.coverage)
    settings = _settings(Path(settings.cache_dir), episodes_per_object=6)
    demos = demo.collect_demonstrations(objects, task, settings, seed=5, roi_counts=(1, 2))
    assert demos.meta["episodes"] == 6 and demos.meta["oracle_success_rate"] > 0.5
    assert demo.demo_key(objects, task, settings, 5, (1, 2)) != demo.demo_key(
        objects, task, settings, 5)
    env = InspectionEnv(objects, task, roi_counts=(1, 2))
    counts = set()
    for e in range(demos.meta["episodes"]):
        env.reset(seed=5 * 100_003 + e, options={"object_index": 0})
        counts.add(len(env.episode.rois))
        assert env.episode.config.reward.max_views == 4 + 2 * (len(env.episode.rois) - 1)
        mine = (demos.episode == e) & (demos.kind == demo.ORACLE)
        for obs, action, candidate in zip(demos.obs[mine], demos.actions[mine],
                                          demos.candidate[mine]):
            np.testing.assert_array_equal(obs, env._obs())
            tracker = env.episode.tracker
            wanted = tracker.required & ~tracker.seen
            gains = [np.count_nonzero(oracle.cache.seen(j)[oracle.index] & wanted)
                     for j in range(oracle.cache.views.shape[0])]
            assert gains[int(candidate)] == max(gains) > 0
            assert not np.all(tracker.required)   # RoI points, not the whole surface
            branch = oracle.branch(int(candidate), env)
            step = env.step(action)
            assert step[2:4] == branch[2:4] and step[1] == pytest.approx(branch[1], abs=0.05)
    assert counts == {1, 2}
    for bad in ([0, 2], [], [1.5], "1-3"):  # refused with the key before anything is written
        with pytest.raises(ConfigError, match="task.roi_counts"):
            validate_config({"task": {"task": "roi", "roi_counts": bad}})


def test_behaviour_cloning_fits_the_oracles_actions(rollout) -> None:
    objects, settings, demos, _ = rollout
    env = DummyVecEnv([lambda: InspectionEnv(objects, TINY_TASK)])
    cfg = {"encoder": {"name": "pointnet", "sizes": TINY_SIZES}, "net_arch": [32, 32],
           "share_features_extractor": False}
    model = SAC("MlpPolicy", env, policy_kwargs=policy_kwargs(cfg), seed=0, device="cpu",
                buffer_size=500, batch_size=16)
    log = demo.behaviour_clone(model, demos, settings, np.random.default_rng(0))
    assert log["samples"] == int(demos.expert.sum())
    assert log["mse_after"] < 0.5 * log["mse_before"] and log["nll_after"] < log["nll_before"]
    mse, _ = demo.bc_losses(model, demos.obs[demos.expert], demos.actions[demos.expert])
    assert mse == pytest.approx(log["mse_after"], abs=1e-4)
    assert demo.fill_buffer(model, demos) == len(demos)
    critic = demo.pretrain_critic(model, 30)
    assert critic["steps"] == 30 and np.isfinite(critic["loss_last"])


def test_dagger_labels_are_near_best_views_nearest_the_learners_action(rollout) -> None:
    objects, settings, _, oracle = rollout
    env = InspectionEnv(objects, TINY_TASK)
    env.reset(seed=5, options={"object_index": 0})
    gains = oracle.gains(env)
    best = int(np.argmax(gains))
    # at the best view's own action the label is that view; with tolerance 0 always the best
    assert oracle.label(env, oracle.action(best, env), 0.5) == best
    far = -oracle.action(best, env)
    assert oracle.label(env, far, 0.0) == best
    # with a tolerance, the nearest of the near-best views to the action, never a poor one
    label = oracle.label(env, far, 0.5)
    assert gains[label] >= 0.5 * gains[best]
    near_best = np.flatnonzero(gains >= 0.5 * gains[best])
    distances = [np.sum((oracle.action(j, env) - far) ** 2) for j in near_best]
    assert np.sum((oracle.action(label, env) - far) ** 2) == pytest.approx(min(distances))


@pytest.mark.parametrize("branches", [0, 3])
def test_dagger_rounds_label_the_learners_states_and_clone_again(rollout, branches) -> None:
    objects, settings, demos, oracle = rollout
    settings = _settings(Path(settings.cache_dir), dagger_rounds=2, dagger_epochs=3,
                         dagger_counterfactuals=branches)
    env = DummyVecEnv([lambda: InspectionEnv(objects, TINY_TASK)])
    cfg = {"encoder": {"name": "pointnet", "sizes": TINY_SIZES}, "net_arch": [32, 32],
           "share_features_extractor": False}
    model = SAC("MlpPolicy", env, policy_kwargs=policy_kwargs(cfg), seed=0, device="cpu",
                buffer_size=500, batch_size=16)
    more, log = demo.dagger(model, demos, objects, TINY_TASK, settings, seed=3,
                            rng=np.random.default_rng(0))
    assert [entry["round"] for entry in log] == [1, 2]
    added = slice(len(demos), len(more))
    kinds = more.kind[added]
    # every learner step has its label: an ORACLE row on the same state, then the step taken
    assert np.count_nonzero(kinds == demo.LEARNER) == np.count_nonzero(kinds == demo.ORACLE)
    np.testing.assert_array_equal(more.obs[added][kinds == demo.ORACLE],
                                  more.obs[added][kinds == demo.LEARNER])
    assert np.all(more.candidate[added][kinds == demo.ORACLE] >= 0)
    assert sum(entry["labels"] for entry in log) == np.count_nonzero(kinds == demo.ORACLE)
    assert log[-1]["behaviour_cloning"]["samples"] == int(more.expert.sum())
    assert set(np.unique(more.episode[added])).isdisjoint(np.unique(demos.episode))
    assert demo.fill_buffer(model, more) == len(more)
    # with branches, each learner state also has that many cache-labelled other views: on
    # the learner's own states, none the state's best view, each outcome the cache's
    learner = kinds == demo.LEARNER
    branch = kinds == demo.COUNTERFACTUAL
    assert np.count_nonzero(branch) == branches * np.count_nonzero(learner)
    assert sum(entry["branches"] for entry in log) == np.count_nonzero(branch)
    if branches:
        states = more.obs[added][learner]
        np.testing.assert_array_equal(more.obs[added][branch],
                                      np.repeat(states, branches, axis=0))
        cand = more.candidate[added][branch]
        assert np.all(cand >= 0) and len(set(cand[:branches])) == branches
        env = InspectionEnv(objects, TINY_TASK)
        first = int(more.episode[added][0])
        env.reset(seed=3 * 100_003 + 50_000 + first, options={"object_index": 0})
        np.testing.assert_array_equal(env._obs(), states[0])
        assert int(oracle.ranked(env)[0]) not in set(cand[:branches].tolist())
        for j, next_obs in zip(cand[:branches], more.next_obs[added][branch][:branches]):
            np.testing.assert_array_equal(oracle.branch(int(j), env)[0], next_obs)
    assert demo.dagger_key("k", settings) != demo.dagger_key(
        "k", _settings(Path(settings.cache_dir), dagger_rounds=2, dagger_epochs=3,
                       dagger_counterfactuals=branches + 1))


def _tiny_config(steps: int, cache: Path) -> dict:
    cfg = load_config("sac_coverage_demo.yaml")
    cfg.pop("augment")
    cfg.update(n_envs=1, total_timesteps=steps, checkpoint_every=10**6, torch_threads=1,
               bf16=False, save_replay_buffer=False, net_arch=[32, 32])
    cfg["task"] = {"task": "coverage", "state": "v2", "state_points": 64, "gt_points": 600,
                   "max_views": 4}
    cfg["motors"] = {"set_seed": 0, "train": 1, "val": 0}
    cfg["parts"] = {"set_seed": 0, "train": 0, "val": 0}
    cfg["encoder"] = {"name": "pointnet", "sizes": TINY_SIZES}
    cfg["sac"].update(buffer_size=2000, batch_size=16, learning_starts=1000)
    cfg["demonstrations"].update(episodes_per_object=2, directions=16, range_fractions=[0.35],
                                 cache_dir=str(cache), bc_epochs=5, bc_batch_size=8,
                                 critic_steps=20, bc_online_steps=30)
    return cfg


def test_training_with_demonstrations_writes_its_outputs_and_resumes(tmp_path) -> None:
    run, cache = tmp_path / "run", tmp_path / "cache"
    train(_tiny_config(50, cache), run, device="cpu", progress=False)
    for name in ("final/policy.pt", "final/policy.yaml", "training.json", "config.yaml",
                 demo.DEMO_FILE, demo.DEMO_LOG):
        assert (run / name).is_file(), name
    log = json.loads((run / demo.DEMO_LOG).read_text())
    moves = log["demonstrations"]["transitions"]
    assert not log["demonstrations"]["read_back"] and moves >= 2
    assert log["behaviour_cloning"]["mse_after"] < log["behaviour_cloning"]["mse_before"]
    assert log["critic_pretraining"]["steps"] == 20 and log["buffer_after"] == moves
    assert json.loads((run / "training.json").read_text())["timesteps"] == 50
    # learning_starts came from the demonstrations section (0), not sac's 1000: SAC trained,
    # and cloning went on beside it for the first 30 steps
    header = (run / "progress.csv").read_text().splitlines()[0]
    assert "train/critic_loss" in header and "demo/bc_mse" in header
    assert log["online_cloning_until"] == 30
    # resumed without a saved buffer: the demonstrations are read back, not rolled out again
    stamp = (run / demo.DEMO_FILE).stat().st_mtime_ns
    train(_tiny_config(60, cache), run, device="cpu", resume=True, progress=False)
    again = json.loads((run / demo.DEMO_LOG_RESUMED).read_text())
    assert again["demonstrations"]["read_back"] and again["resumed"]["buffer_refilled"] == moves
    assert (run / demo.DEMO_FILE).stat().st_mtime_ns == stamp
    assert json.loads((run / "training.json").read_text())["timesteps"] == 60


def test_training_with_dagger_stores_its_rows_for_a_resumed_run(tmp_path) -> None:
    run, cache = tmp_path / "run", tmp_path / "cache"
    cfg = _tiny_config(20, cache)
    cfg["demonstrations"].update(dagger_rounds=1, dagger_epochs=2)
    train(cfg, run, device="cpu", progress=False)
    log = json.loads((run / demo.DEMO_LOG).read_text())
    (entry,) = log["dagger"]
    assert entry["labels"] >= 1 and 0.0 <= entry["learner_success_rate"] <= 1.0
    stored = demo.Demonstrations.load(run / demo.DAGGER_FILE)
    assert log["buffer_after"] == len(stored) > log["demonstrations"]["transitions"]
    cfg = _tiny_config(25, cache)
    cfg["demonstrations"].update(dagger_rounds=1, dagger_epochs=2)
    train(cfg, run, device="cpu", resume=True, progress=False)
    again = json.loads((run / demo.DEMO_LOG_RESUMED).read_text())
    assert again["resumed"]["dagger_rows"] and again["resumed"]["buffer_refilled"] == len(stored)


@pytest.mark.parametrize("section, names", [
    ({"episodes_per_object": -1},
     "demonstrations.episodes_per_object must be a whole number >= 1, got -1"),
    ({"epsilon": 1.5}, r"demonstrations.epsilon must be a number in \[0, 1\]"),
    ({"bc_epochs": 2.5}, "demonstrations.bc_epochs must be a whole number >= 0"),
    ({"keep_in_buffer": "yes"}, "demonstrations.keep_in_buffer must be true or false"),
    ({"range_fractions": [0.2, 1.4]}, r"demonstrations.range_fractions must be a list of "
                                      r"fractions in \[0, 1\]"),
    ({"range_fractions": [True, 0.5]}, "demonstrations.range_fractions must be a list"),
    ({"range_fractions": []}, "demonstrations.range_fractions must not be empty"),
    ({"epsilom": 0.1}, "unknown key 'demonstrations.epsilom' \\(did you mean "
                       "'demonstrations.epsilon'\\?\\)"),
])
def test_bad_demonstration_settings_are_config_errors_naming_the_key(section, names) -> None:
    with pytest.raises(ConfigError, match=names):
        validate_config({"demonstrations": section})


def test_config_files_name_the_file_and_the_ablation_differs_only_in_demonstrations(
        tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"base": str(demo_config()), "demonstrations":
                                   {"episodes_per_object": -2}}))
    with pytest.raises(ConfigError, match=r"bad\.yaml.*demonstrations\.episodes_per_object"):
        load_config(bad)
    with pytest.raises(ConfigError, match="need algo sac"):
        validate_config({"algo": "ppo", "demonstrations": {}})
    on, off = load_config("sac_coverage_demo.yaml"), load_config("sac_coverage_demo_off.yaml")
    assert demo.demo_settings(off) is None and demo.demo_settings(on).learning_starts == 0
    assert {k for k in on if on[k] != off.get(k)} == {"demonstrations"}


def demo_config() -> Path:
    from viewplan_ros.learning.training import CONFIG_DIR

    return CONFIG_DIR / "sac_coverage_demo.yaml"
