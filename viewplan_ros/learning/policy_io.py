"""Shipped RL policies: load a weights-only checkpoint safely and plan with it.

A checkpoint is ``policy.pt`` (a state dict, read with ``torch.load(weights_only=True)``,
so a file cannot run code) next to ``policy.yaml`` (algorithm, observation shape, encoder,
task), written by :func:`viewplan_ros.learning.training.export_policy`.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
import yaml

from ..core.encodings import NOT_REQUIRED, UNSEEN, exact_count_indices
from ..core.inspection import COVERAGE_MAX_RADIUS, ROI_MAX_RADIUS
from ..core.policies import (
    CRITIC_DRAWS, MAX_CRITIC_DRAWS, RL_ACTION_MODES, RL_STALL_CONE_DEG, RL_STALL_GAIN,
    PlanningRequest, Policy,
)
from ..core.poses import (
    CameraPose, direction_from_angles, outside_cones, spherical_box, spherical_pose,
)
from ..core.values import ListOf, Whole, value_problems
from .extractors import PointCloudExtractor

CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
DEFAULT_CHECKPOINTS = {
    "coverage": CHECKPOINT_DIR / "sac_coverage_demo" / "policy.pt",  # SAC from demonstrations
    "roi": CHECKPOINT_DIR / "sac_roi" / "policy.pt",
}


#: Actions (k, 3) in [-1, 1] -> (k,) bool: which of them a policy may take now.
Allowed = Callable[[np.ndarray], np.ndarray]
#: More actions drawn where every one offered was refused (see :func:`act`).
REDRAWS = 64
#: How an action's first two entries map onto (phi, theta) whatever the radius bound.
SPHERE = spherical_box()


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt or does not fit its description."""


class _NoOptimizer:
    """Stands in for Adam in a policy that only acts.

    SB3 builds an optimizer per network, and constructing any ``torch.optim`` optimizer
    imports ``torch._dynamo`` (and sympy): about 1 s warm and 1.5-3 s from a cold disk, a
    third of a planner's start. A loaded policy never trains (``policy.pt`` holds no
    optimizer state), so nothing is lost; training resumes from SB3 checkpoints instead.
    """

    def __init__(self, params, **kwargs) -> None:
        self.param_groups: list[dict] = []
        self.defaults = dict(kwargs)

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Nothing to reset."""

    def step(self, closure=None) -> None:
        raise RuntimeError("a policy loaded with load_policy only acts; it cannot be trained")


def load_policy(path: str | Path):
    """(SB3 policy in eval mode, metadata) from ``policy.pt`` + ``policy.yaml``; the policy
    acts but has no optimizer (see ``_NoOptimizer``)."""
    file = Path(path)
    if file.is_dir():
        file = file / "policy.pt"
    meta_file = file.with_suffix(".yaml")
    if not file.is_file():
        raise CheckpointError(f"checkpoint not found: {file}")
    if not meta_file.is_file():
        raise CheckpointError(f"checkpoint description not found: {meta_file}")
    try:
        meta = yaml.safe_load(meta_file.read_text())
        shape = tuple(int(v) for v in meta["observation_shape"])
        encoder = meta.get("encoder", {})
        algo = meta.get("algo", "sac")
    except Exception as exc:
        raise CheckpointError(f"checkpoint description {meta_file} is unreadable: {exc}") from exc
    problems = value_problems(meta, {"observation_shape": ListOf(Whole(1), "")})
    if problems or len(shape) != 2:
        problems = [f"observation_shape must be two whole numbers >= 1 (state points, "
                    f"channels), got {meta['observation_shape']!r}"]
    if not isinstance(meta.get("task", {}), dict):
        problems.append(f"task must be a mapping (the task it was trained for), got "
                        f"{meta['task']!r}")
    if meta.get("action_mode", RL_ACTION_MODES[0]) not in RL_ACTION_MODES:
        problems.append(f"action_mode must be one of {RL_ACTION_MODES}, got "
                        f"{meta['action_mode']!r}")
    if problems:
        raise CheckpointError(f"checkpoint description {meta_file}: " + "; ".join(problems))
    observation_space = gym.spaces.Box(-2.0, 2.0, shape, np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    if algo == "sac":
        from stable_baselines3.sac.policies import SACPolicy as policy_class
    elif algo == "ppo":
        from stable_baselines3.common.policies import ActorCriticPolicy as policy_class
    else:
        raise CheckpointError(f"checkpoint {file}: unknown algorithm {algo!r}")
    try:  # a hand-edited description (a string where a mapping was, a number for a list)
        kwargs = dict(
            net_arch=list(meta.get("net_arch", [256, 256])),
            features_extractor_class=PointCloudExtractor,
            features_extractor_kwargs={
                "encoder": encoder.get("name", "pointnet"), "sizes": encoder.get("sizes", "cpu"),
                "unseen_summary": bool(encoder.get("unseen_summary", False)),
                "bf16": bool(meta.get("bf16", False))},
            share_features_extractor=bool(meta.get("share_features_extractor", True)),
            use_sde=bool(meta.get("use_sde", False)),
            optimizer_class=_NoOptimizer,
        )
        policy = policy_class(observation_space, action_space, lambda _: 0.0, **kwargs)
    except (TypeError, AttributeError, KeyError, ValueError) as exc:
        raise CheckpointError(f"checkpoint description {meta_file} does not describe a policy: "
                              f"{type(exc).__name__}: {exc}") from exc
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"checkpoint {file} is corrupt or not a weights file: {exc}"
                              ) from exc
    try:
        policy.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise CheckpointError(f"checkpoint {file} does not match its description "
                              f"{meta_file.name}: {str(exc).splitlines()[0]}") from exc
    policy.set_training_mode(False)
    return policy, meta


def check_action_mode(policy, mode: str, what: str = "this policy") -> str:
    """``mode`` when ``policy`` (an SB3 policy) can act so; else a ValueError naming it."""
    if mode not in RL_ACTION_MODES:
        raise ValueError(f"unknown action mode {mode!r}; use one of {RL_ACTION_MODES}")
    if mode == "critic" and not hasattr(policy, "critic"):
        raise ValueError(f"action mode 'critic' needs SAC ({what} is not)")
    return mode


def act(policy, state: np.ndarray, mode: str, generator: torch.Generator,
        candidates: int = CRITIC_DRAWS, allowed: Allowed | None = None) -> np.ndarray:
    """One action of an SB3 policy (a loaded one or a training model's ``.policy``) acting
    in ``mode`` (checked by :func:`check_action_mode`): the actor's ``mean``, a ``sample``
    (drawn from ``generator`` where the actor allows, so a seed fixes the views), or the
    ``critic``'s choice. Serving and validation both act through here. ``allowed`` ((k, 3)
    actions -> (k,) bool): where the action it gives is refused, the first allowed of
    :data:`REDRAWS` draws of the actor, then of as many uniform actions (``sample``,
    ``mean``), or the critic's best allowed candidate (:func:`critic_choice`)."""
    policy.set_training_mode(False)  # as predict() does
    with torch.no_grad():
        if mode == "critic":
            return critic_choice(policy, state, candidates, generator, allowed)
        if mode == "sample" and own_draws(policy):
            obs, _ = policy.obs_to_tensor(state)
            action = draw_actions(policy, obs, 1, generator)[0].numpy().astype(np.float64)
        else:
            action, _ = policy.predict(state, deterministic=mode == "mean")
            action = np.asarray(action, dtype=np.float64).reshape(-1)
        if allowed is None or allowed(action[None])[0]:
            return action
        obs, _ = policy.obs_to_tensor(state)
        for draws in (actor_draws(policy, obs, REDRAWS, generator),
                      uniform_actions(REDRAWS, len(action), generator)):
            draws = draws.cpu().numpy().astype(np.float64)
            ok = np.flatnonzero(allowed(draws))
            if len(ok):
                return draws[ok[0]]
        return action


def own_draws(policy) -> bool:
    """SAC without gSDE: a squashed Gaussian we can sample with our own generator."""
    return hasattr(policy, "actor") and not getattr(policy, "use_sde", False)


def draw_actions(policy, obs: torch.Tensor, count: int,
                 generator: torch.Generator | None) -> torch.Tensor:
    """``count`` actions tanh(μ + σ ε) of a SAC actor for one observation, ε from
    ``generator``, so two planners with the same seed plan the same views."""
    mean, log_std, _ = policy.actor.get_action_dist_params(obs)
    noise = torch.randn((count, mean.shape[1]), generator=generator)
    return torch.tanh(mean + log_std.exp() * noise)


def actor_draws(policy, obs: torch.Tensor, count: int,
                generator: torch.Generator | None) -> torch.Tensor:
    """``count`` draws of the actor for one observation: our own seeded ones where the
    actor allows (:func:`own_draws`), else the actor's own sampling (gSDE)."""
    if own_draws(policy):
        return draw_actions(policy, obs, count, generator)
    return policy.actor(obs.repeat(count, 1, 1), deterministic=False)


def uniform_actions(count: int, dim: int, generator: torch.Generator | None) -> torch.Tensor:
    """``count`` actions uniform over [-1, 1]^dim (the whole view box)."""
    return 2.0 * torch.rand((count, dim), generator=generator) - 1.0


def critic_choice(policy, state: np.ndarray, candidates: int = CRITIC_DRAWS,
                  generator: torch.Generator | None = None, allowed: Allowed | None = None
                  ) -> np.ndarray:
    """Critic serving of a SAC policy (a loaded one or a training model's ``.policy``): the
    actor's mean and ``candidates`` draws; the one whose min twin-Q is highest. With
    ``allowed``, the highest of the allowed ones; where none is, :data:`REDRAWS` more draws
    of the actor, then as many uniform actions over the box, are offered to the critic
    (and where even these are all refused, the best of everything drawn)."""
    with torch.no_grad():
        obs, _ = policy.obs_to_tensor(state)
        mean = policy.actor(obs, deterministic=True)
        actions = torch.cat([mean, actor_draws(policy, obs, candidates, generator)])
        critic = policy.critic  # features once, not once per candidate
        features = critic.extract_features(obs, critic.features_extractor)

        def values(batch: torch.Tensor) -> torch.Tensor:
            both = torch.cat([q(torch.cat([features.expand(len(batch), -1), batch], dim=1))
                              for q in critic.q_networks], dim=1)
            return both.min(dim=1).values

        q_values = values(actions)
        if allowed is not None:
            ok = torch.as_tensor(allowed(actions.cpu().numpy()))
            for more in (lambda: actor_draws(policy, obs, REDRAWS, generator),
                         lambda: uniform_actions(REDRAWS, actions.shape[1], generator)):
                if ok.any():
                    break
                extra = more().to(actions.dtype)
                actions = torch.cat([actions, extra])
                q_values = torch.cat([q_values, values(extra)])
                ok = torch.cat([ok, torch.as_tensor(allowed(extra.cpu().numpy()))])
            if ok.any():
                q_values = torch.where(ok, q_values, torch.full_like(q_values, -torch.inf))
        best = int(q_values.argmax())
    return actions[best].cpu().numpy().astype(np.float64)


def critic_draws(value, what: str) -> int:
    """``value`` as a number of critic-serving draws; a ValueError naming ``what`` where it
    is not a whole number in [1, :data:`MAX_CRITIC_DRAWS`]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            1 <= value <= MAX_CRITIC_DRAWS):
        raise ValueError(f"{what} must be a whole number in [1, {MAX_CRITIC_DRAWS}], "
                         f"got {value!r}")
    return int(value)


class RLPolicy(Policy):
    """A trained policy behind the planner interface: state in, one look-at view out."""

    name = "rl"

    def __init__(self, checkpoint: str | Path, seed: int = 0, mode: str | None = None,
                 candidates: int | None = None, stall_cone_deg: float = RL_STALL_CONE_DEG,
                 stall_gain: float = RL_STALL_GAIN, task: str | None = None) -> None:
        """``mode``: ``mean`` takes the actor's mean action; ``sample`` draws from its
        distribution as in training; ``critic`` draws ``candidates`` actions, adds the mean
        and keeps the one SAC's critics value most (min of the twin Q estimates). The mean
        of a briefly trained actor can repeat a view that gains nothing; the critic has
        learned that such a view is worth little. None: the checkpoint's ``action_mode``
        (chosen on validation when it was shipped; default mean). ``candidates`` None or 0:
        the checkpoint's ``critic_draws``, else :data:`CRITIC_DRAWS` (more draws put more
        of the actor's spread before the critics: 64 instead of 16 took 1.05 fewer views
        on the validation motors for ``sac_coverage_demo``); draws given for another mode
        are refused rather than left unused.

        The stall rule (V2 states; ``stall_cone_deg`` 0 turns it off): a view after which
        fewer than ``stall_gain`` of the required state points turned seen is a stall, and
        no later view of this inspection looks from within ``stall_cone_deg`` of its
        direction. The state does not record the views taken, so after a view that saw
        nothing new the policy meets the very state it planned that view from and,
        without this memory, plans it again (on the test parts up to 6 times running).

        ``task``: the task it is to plan; a checkpoint trained for another is refused (its
        action box and what it learnt to look for are that task's)."""
        if not 0.0 <= stall_cone_deg < 90.0 or not 0.0 <= stall_gain < 1.0:
            raise ValueError(f"stall rule: cone {stall_cone_deg} deg must lie in [0, 90) and "
                             f"gain {stall_gain} in [0, 1)")
        self.cos_stall = math.cos(math.radians(stall_cone_deg)) if stall_cone_deg else None
        self.stall_gain = float(stall_gain)
        self.stalled: list[np.ndarray] = []  # directions of this inspection's stalled views
        self._last: tuple[float, np.ndarray] | None = None  # last plan: (unseen share, direction)
        self.seed = int(seed)
        self.generator = torch.Generator().manual_seed(self.seed)  # this policy's own draws
        self.policy, self.meta = load_policy(checkpoint)
        self.mode = mode or self.meta.get("action_mode") or (
            "mean" if self.meta.get("deterministic", True) else "sample")
        check_action_mode(self.policy, self.mode,
                          f"{checkpoint}, {self.meta.get('algo', 'sac')},")
        if candidates and self.mode != "critic":  # else silently unused: figures mislabelled
            raise ValueError(
                f"{candidates} critic draws given, but {checkpoint} serves {self.mode!r} "
                f"actions{'' if mode else ' (as its policy.yaml says)'}: critic draws "
                "rank actions only in critic serving; ask for action mode 'critic' or leave "
                "the draws out")
        self.candidates = (critic_draws(candidates, "critic draws") if candidates else
                           critic_draws(self.meta.get("critic_draws", CRITIC_DRAWS),
                                        f"{checkpoint}: critic_draws"))
        self.shape = tuple(self.meta["observation_shape"])
        trained = self.meta.get("task", {})
        trained = trained.get("task") if isinstance(trained, dict) else None
        if task is not None and trained is not None and trained != task:
            raise CheckpointError(f"checkpoint {checkpoint} was trained for the {trained} task, "
                                  f"not {task}")
        self.max_radius = ROI_MAX_RADIUS if trained == "roi" else COVERAGE_MAX_RADIUS

    @property
    def label(self) -> str:
        """``rl-<mode>``: how it acts is part of what is evaluated."""
        return f"rl-{self.mode}"

    def reset(self) -> None:
        """A new inspection: no stalls, and the draws start again from ``seed``, so an
        inspection's views depend on its object and the seed, not on what was inspected
        before (with one stream through all of them, the policy's success on 60 validation
        parts moved between 90 and 97 % with the order of the episodes alone)."""
        self.stalled, self._last = [], None
        self.generator.manual_seed(self.seed)

    def allowed(self, actions: np.ndarray) -> np.ndarray:
        """(k,) bool: which actions (k, 3) look from outside every stalled view's cone."""
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, 3)
        if not self.stalled or self.cos_stall is None:
            return np.ones(len(actions), dtype=bool)
        dirs = np.array([direction_from_angles(*SPHERE.to_params(a)[:2]) for a in actions])
        return outside_cones(dirs, np.array(self.stalled), self.cos_stall)

    def note_state(self, state: np.ndarray) -> float | None:
        """Mark the last planned view as stalled when this state shows it gained too little
        (the share of required points still unseen fell by less than ``stall_gain``);
        returns that share (None: no rule, or a V1 state without seen flags)."""
        state = np.asarray(state)
        if self.cos_stall is None or state.ndim != 2 or state.shape[1] < 4:
            return None
        required = state[:, 3] != NOT_REQUIRED
        unseen = float(np.mean(state[required, 3] == UNSEEN)) if required.any() else 0.0
        if self._last is not None and self._last[0] - unseen < self.stall_gain:
            self.stalled.append(self._last[1])
        return unseen

    def action(self, state: np.ndarray, allowed: Allowed | None = None) -> np.ndarray:
        """Action for a state, resampled to the trained point count (``allowed``: see
        :func:`act`)."""
        state = np.asarray(state, dtype=np.float32)
        if state.ndim != 2 or state.shape[1] != self.shape[1]:
            raise ValueError(f"rl policy expects a state of {self.shape[1]} columns "
                             f"({'V2' if self.shape[1] == 4 else 'V1'}), got {state.shape}")
        if len(state) != self.shape[0]:
            state = state[exact_count_indices(len(state), self.shape[0],
                                              np.random.default_rng(0))]
        state = np.clip(state, -2, 2)
        return act(self.policy, state, self.mode, self.generator, self.candidates, allowed)

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        box = spherical_box(min(self.max_radius, request.box.high[2]))
        unseen = self.note_state(request.state)
        phi, theta, r = box.to_params(self.action(request.state, self.allowed))
        if unseen is not None:
            self._last = (unseen, direction_from_angles(phi, theta))
        return [spherical_pose(phi, theta, r, request.centre)]
