"""The checkpoints we ship: they load, they are the ones the planner serves by default, they
react to the state, and the default coverage policy inspects a test motor it never saw."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO
from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.core.poses import spherical_box, spherical_pose
from viewplan_ros.learning.evaluation import evaluate_policy
from viewplan_ros.learning.objects import motor_split
from viewplan_ros.learning.policy_io import CHECKPOINT_DIR, DEFAULT_CHECKPOINTS, RLPolicy
from viewplan_ros.learning.sl_eval import roi_metrics
from viewplan_ros.learning.sl_policy import DEFAULT_SL_CHECKPOINT

RL_CHECKPOINTS = sorted(CHECKPOINT_DIR.glob("sac_*/policy.pt"))
SL_CHECKPOINTS = sorted(CHECKPOINT_DIR.glob("sl_*/model.pt"))


def test_every_shipped_checkpoint_comes_with_what_remakes_it() -> None:
    assert {p.parent.name for p in RL_CHECKPOINTS} >= {"sac_coverage_v2", "sac_coverage_v1",
                                                       "sac_roi"}
    assert {p.parent.name for p in SL_CHECKPOINTS} >= {"sl_pointnet", "sl_pcn"}
    for path in RL_CHECKPOINTS:
        for name in ("policy.yaml", "config.yaml", "validation.csv", "training.json"):
            assert (path.parent / name).is_file(), path.parent / name
    for path in SL_CHECKPOINTS:
        assert (path.parent / "model.yaml").is_file() and (path.parent / "metrics.json").is_file()
    assert all(Path(p).is_file() for p in DEFAULT_CHECKPOINTS.values())
    assert Path(DEFAULT_SL_CHECKPOINT).is_file()


def _state_unseen_on(side: float, rest: float = 1.0) -> np.ndarray:
    """A 256-point V2 state of a 0.1 m sphere, unseen only on the ``side`` of x; the other
    points get d = ``rest`` (1: seen, coverage task; 0: not required, RoI task)."""
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(256, 3))
    xyz = 0.1 * xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    d = np.where(side * xyz[:, 0] > 0.05, -1.0, rest)
    return np.concatenate([xyz, d[:, None]], axis=1).astype(np.float32)


@pytest.mark.parametrize("path", RL_CHECKPOINTS, ids=lambda p: p.parent.name)
def test_shipped_rl_policies_load_and_act(path: Path) -> None:
    policy = RLPolicy(path, seed=0)
    channels = int(yaml.safe_load(path.with_suffix(".yaml").read_text())
                   ["observation_shape"][1])
    action = policy.action(_state_unseen_on(1.0)[:, :channels])
    assert action.shape == (3,) and np.all(np.abs(action) <= 1.0)


@pytest.mark.parametrize("task", sorted(DEFAULT_CHECKPOINTS))
def test_default_rl_policies_aim_where_the_work_is(task: str) -> None:
    """Served as shipped, the policies put the camera on the side of the unseen points: +x
    when they lie on +x, -x when on -x (the first policies we trained chose one view
    whatever the state)."""
    rest = 0.0 if task == "roi" else 1.0
    for side in (1.0, -1.0):
        policy = RLPolicy(DEFAULT_CHECKPOINTS[task], seed=0)
        phi, theta, r = spherical_box(policy.max_radius).to_params(
            policy.action(_state_unseen_on(side, rest)))
        camera = spherical_pose(phi, theta, max(r, 0.05), np.zeros(3)).position
        assert np.sign(camera[0]) == side, (task, side, camera)


def test_default_coverage_policy_inspects_unseen_test_motors() -> None:
    """Two test motors, the served mode: at least 85 % coverage within the 10-view budget
    (greedy, which knows the mesh, reaches 90 % in 4 views; random about 60 % in 10)."""
    config = TaskConfig()
    result = evaluate_policy("rl", motor_split("test", 2), config, 2, seed=0)
    assert result["mean_final_coverage"] >= 85.0, result["mean_final_coverage"]


@pytest.mark.parametrize("path", SL_CHECKPOINTS, ids=lambda p: p.parent.name)
def test_shipped_sl_regressors_see_a_test_rois(path: Path) -> None:
    """The predicted pose sees part of a 150-point RoI on a test motor (75 % on average)."""
    metrics = roi_metrics(path, motors=1, rois_per_motor=3, roi_points=150, seed=1)
    assert metrics["roi_coverage_mean"] > 30.0, metrics


# -- lean loading: the same actions, without the compiler -------------------------------
def _fixed_state() -> np.ndarray:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(256, 3))
    xyz = 0.1 * xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    d = np.where(xyz[:, 0] > 0.05, -1.0, 1.0)
    return np.concatenate([xyz, d[:, None]], axis=1).astype(np.float32)


#: Actions of the shipped ``sac_coverage_v2`` policy on _fixed_state() as it loaded before
#: the lean import (seed 0; critic: two calls in turn). bf16 inference: float32 differs by
#: 2e-4.
SHIPPED_ACTIONS = {
    "mean": [[0.4275169372558594, -0.0003726482391357422, -0.0956835150718689]] * 2,
    "critic": [[-0.9040583372116089, 0.15882441401481628, -0.07211991399526596],
               [-0.9679780006408691, -0.24732816219329834, -0.1321554332971573]],
}


@pytest.mark.parametrize("mode", sorted(SHIPPED_ACTIONS))
def test_shipped_coverage_policy_acts_as_before(mode: str) -> None:
    from viewplan_ros.learning.policy_io import CHECKPOINT_DIR, RLPolicy

    policy = RLPolicy(CHECKPOINT_DIR / "sac_coverage_v2" / "policy.pt", seed=0, mode=mode)
    state = _fixed_state()
    actions = [policy.action(state) for _ in SHIPPED_ACTIONS[mode]]
    np.testing.assert_allclose(actions, SHIPPED_ACTIONS[mode], atol=5e-5)


def test_loading_a_policy_does_not_import_the_compiler() -> None:
    """torch._dynamo (+ sympy) came with SB3's Adam optimizers: ~1 s of a planner's start."""
    code = ("import sys, numpy as np\n"
            "from viewplan_ros.learning.policy_io import DEFAULT_CHECKPOINTS, RLPolicy\n"
            "p = RLPolicy(DEFAULT_CHECKPOINTS['coverage'])\n"
            "p.action(np.zeros((256, 4), np.float32))\n"
            "print(sorted(m for m in ('torch._dynamo', 'sympy') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
