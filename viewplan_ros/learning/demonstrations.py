"""RL from demonstrations: the visibility-cache oracle's episodes start SAC.

SAC from scratch sees a few thousand steps on 2 cores, a quarter of them random warm-up.
With a visibility cache per training object the greedy set-cover choice of every state is
a popcount away, so a training run can begin where a good policy already is:

1. **Demonstrations**: the cache oracle (``cache.gains`` on the episode's unseen points,
   argmax; with probability ``epsilon`` a uniformly random action instead, for states off
   the oracle's path) plays the real :class:`~.envs.InspectionEnv` on the config's training
   objects. Every transition (obs, action, reward, next obs, done) is kept, the action being
   the oracle view's (φ, θ, r) mapped into the env's normalised box (``box.to_unit``), so
   ``env.step`` takes exactly that view. Per visited state, ``counterfactuals`` more
   transitions come from the cache alone (another candidate's view: next state, reward,
   end from its seen mask, no scan), so the critics also see what the oracle did not do.
   Stored in the run folder
   (``demonstrations.npz``, keyed by a hash of objects, task and settings): a resumed or
   repeated run reads it back instead of rolling out again.
2. **Behaviour cloning** of the actor on the oracle's own actions (not the random ones):
   MSE of the squashed mean action plus ``bc_nll_weight`` x the negative log-likelihood
   through SB3's actor distribution, ``bc_epochs`` epochs. Optionally ``dagger_rounds``
   of DAgger (:func:`dagger`): the cloned actor plays, the oracle labels the states it
   reaches, the actor is cloned again on all labels (README: measured, not shipped).
3. **Critic pre-training**: the demonstrations fill SAC's replay buffer and the twin
   critics take ``critic_steps`` soft Bellman steps on it, SAC's own critic loss with the
   cloned actor for the next actions. The actor is left as cloned: a critic fitted on the
   oracle's actions only values actions far from them arbitrarily, and an actor step on it
   would chase those values (the offline-RL failure).
4. **Online SAC**, the demonstrations kept in the buffer (``keep_in_buffer``) and
   ``learning_starts`` (default 0) replacing the config's random warm-up. For the first
   ``bc_online_steps`` steps a behaviour-cloning step follows every SAC step, its weight
   falling linearly from ``bc_online_weight`` to 0 (as DAPG's decaying demonstration term):
   without it the first 1,000 online steps undid the pre-training (validation objects,
   mean action: 80.6 % final coverage after pre-training, 66.2 % at 1,000 steps).

What happened (losses before and after, counts, seconds) goes to ``demonstrations.json``
in the run folder. :func:`start_from_demonstrations` is the one call ``training.train``
makes; the ``demonstrations:`` section of a training config holds :class:`DemoSettings`.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from ..core.encodings import encode_v2
from ..core.inspection import TaskConfig
from ..core.values import Flag, ListOf, Number, Whole, value_problems
from ..core.visibility import CandidateSpec, VisibilityCache, build_cache
from .envs import InspectionEnv
from .objects import ObjectSpec, object_assets

if TYPE_CHECKING:
    from stable_baselines3 import SAC

#: Bumped when the stored demonstrations change meaning: older files are rolled out again.
DEMO_FORMAT = 1
#: The RoI task's numbers of RoIs, one drawn per episode (None: coverage, or one fixed n).
RoiCounts = Optional[Sequence[int]]
DEMO_FILE = "demonstrations.npz"
#: The demonstrations with the DAgger rounds' rows, for a resumed run's buffer and cloning.
DAGGER_FILE = "demonstrations_dagger.npz"
DEMO_LOG = "demonstrations.json"
DEMO_LOG_RESUMED = "demonstrations_resume.json"


@dataclass(frozen=True)
class DemoSettings:
    """The ``demonstrations:`` section of a training config (every key optional).

    :param enabled: false: train without demonstrations (the ablation's other arm).
    :param episodes_per_object: oracle episodes on each demonstrated object.
    :param epsilon: probability of a uniformly random action instead of the oracle's.
    :param counterfactuals: per visited state, this many more transitions labelled by the
        cache alone (another candidate's view taken instead: next state, reward and end
        from its seen mask, no scan); half among the 32 best candidates, half from all.
        They show the critics what the oracle did not do (V2 state only).
    :param objects: demonstrate on this many training objects, evenly spread over the list
        (0: all); each needs a visibility cache, built the first time (~8-15 s an object).
    :param directions: Fibonacci directions of the oracle's candidate views (the coverage
        task's CandidateSpec: 128).
    :param range_fractions: where in the working range each candidate radius puts the
        surface (the coverage task's: 0.1, 0.35, 0.6, 0.85).
    :param cache_dir: visibility cache folder ("": the default one, shared with greedy).
    :param bc_epochs: behaviour-cloning epochs over the oracle's actions (0: no cloning).
    :param bc_batch_size: transitions per cloning step.
    :param bc_learning_rate: Adam step size of the cloning.
    :param bc_nll_weight: weight of the negative log-likelihood beside the mean's MSE.
    :param critic_steps: critic gradient steps on the demonstrations (0: none).
    :param keep_in_buffer: keep the demonstrations in the replay buffer for online SAC.
    :param bc_online_steps: env steps of online SAC during which cloning goes on (0: none).
    :param bc_online_weight: the cloning loss's weight at the start of online SAC.
    :param learning_starts: random-action warm-up steps of online SAC, replacing the
        config's ``sac.learning_starts`` (the buffer already holds the demonstrations).
    :param dagger_rounds: after cloning, rounds of DAgger (0: none): the cloned actor's mean
        action plays the training objects, the oracle labels every state it visits, the
        labels join the cloned set and the actor is cloned again.
    :param dagger_episodes_per_object: learner episodes on each object per round.
    :param dagger_tolerance: a DAgger label is the candidate nearest the actor's own action
        (in the action box) among those gaining at least (1 - tolerance) x the best gain:
        many views are about as good, and the mean of several (MSE to each in turn) is
        none of them.
    :param dagger_epochs: cloning epochs on all labels so far after each round.
    :param dagger_counterfactuals: per state the learner visits in a DAgger round, this many
        cache-labelled branches (as ``counterfactuals``) for the critics: critic serving
        ranks actions on the learner's states, which the oracle's branches do not reach.
    """

    enabled: bool = True
    episodes_per_object: int = 4
    epsilon: float = 0.2
    counterfactuals: int = 8
    objects: int = 0
    directions: int = 128
    range_fractions: tuple[float, ...] = (0.1, 0.35, 0.6, 0.85)
    cache_dir: str = ""
    bc_epochs: int = 20
    bc_batch_size: int = 64
    bc_learning_rate: float = 1e-3
    bc_nll_weight: float = 0.05
    critic_steps: int = 1000
    keep_in_buffer: bool = True
    bc_online_steps: int = 0
    bc_online_weight: float = 1.0
    learning_starts: int = 0
    dagger_rounds: int = 0
    dagger_episodes_per_object: int = 1
    dagger_tolerance: float = 0.1
    dagger_epochs: int = 10
    dagger_counterfactuals: int = 0

    def candidates(self, max_radius: float) -> CandidateSpec:
        """The oracle's candidate views (look-at only: an action has no aim offset)."""
        return CandidateSpec(self.directions, self.range_fractions, 0.0, max_radius)

    def rollout_part(self) -> dict:
        """The settings the stored demonstrations depend on (the file's key)."""
        return {k: v for k, v in asdict(self).items()
                if k in ("episodes_per_object", "epsilon", "counterfactuals", "objects",
                         "directions", "range_fractions")}


#: The keys of a ``demonstrations:`` section (training.CONFIG_SCHEMA reads this).
DEMO_KEYS = frozenset(f.name for f in fields(DemoSettings))
#: Declared ranges of the numeric keys: (low, high), None for no bound; inclusive.
DEMO_RANGES: dict[str, tuple[float | None, float | None]] = {
    "episodes_per_object": (1, None), "epsilon": (0.0, 1.0), "counterfactuals": (0, None),
    "objects": (0, None), "directions": (1, None), "bc_epochs": (0, None),
    "bc_batch_size": (1, None),
    "bc_learning_rate": (0.0, None), "bc_nll_weight": (0.0, None), "critic_steps": (0, None),
    "bc_online_steps": (0, None), "bc_online_weight": (0.0, None), "learning_starts": (0, None),
    "dagger_rounds": (0, None), "dagger_episodes_per_object": (1, None),
    "dagger_tolerance": (0.0, 1.0), "dagger_epochs": (0, None),
    "dagger_counterfactuals": (0, None)}
_INTEGER_KEYS = frozenset({"episodes_per_object", "counterfactuals", "objects", "directions",
                           "bc_epochs", "bc_batch_size", "critic_steps", "bc_online_steps",
                           "learning_starts", "dagger_rounds", "dagger_episodes_per_object",
                           "dagger_epochs", "dagger_counterfactuals"})
#: Transition kinds: the oracle's action (cloned), a random one, a cache-labelled branch, the
#: learner's own action in a DAgger rollout (not cloned; its state's label is an ORACLE row).
ORACLE, RANDOM, COUNTERFACTUAL, LEARNER = 0, 1, 2, 3


def demonstration_problems(cfg: dict) -> list[str]:
    """One line per bad value of a config's ``demonstrations:`` section, naming the key
    (unknown keys are CONFIG_SCHEMA's to report); empty when there is none or all is well."""
    section = cfg.get("demonstrations")
    if not isinstance(section, dict):
        return []
    kinds: dict = {key: Whole(int(low)) if key in _INTEGER_KEYS else
                   Number(float(low), math.inf if high is None else float(high))
                   for key, (low, high) in DEMO_RANGES.items()}
    kinds.update(enabled=Flag(), keep_in_buffer=Flag(),
                 range_fractions=ListOf(Number(0.0, 1.0), "fractions in [0, 1]"))
    problems = value_problems(section, kinds, "demonstrations.")
    if section.get("range_fractions", DemoSettings.range_fractions) in ([], ()):
        problems.append("demonstrations.range_fractions must not be empty")
    if "cache_dir" in section and not isinstance(section["cache_dir"], str):
        problems.append(f"'demonstrations.cache_dir' must be a path, got {section['cache_dir']!r}")
    if section.get("enabled", True) and cfg.get("algo", "sac") != "sac":
        problems.append(f"'demonstrations' need algo sac (replay buffer, critics), not "
                        f"{cfg.get('algo')!r}: set demonstrations.enabled false")
    return problems


def demo_settings(cfg: dict) -> DemoSettings | None:
    """The config's demonstration settings, or None where it trains without (no section,
    or ``enabled: false``). Bad values are a ConfigError naming the key."""
    from .training import ConfigError

    section = cfg.get("demonstrations")
    if section is None:
        return None
    if not isinstance(section, dict):
        raise ConfigError(f"'demonstrations' must be a mapping, got {type(section).__name__}")
    problems = demonstration_problems(cfg)
    unknown = sorted(set(section) - DEMO_KEYS)
    problems += [f"unknown key 'demonstrations.{k}'" for k in unknown]
    if problems:
        raise ConfigError("training config: " + "; ".join(problems))
    values = dict(section)
    if "range_fractions" in values:
        values["range_fractions"] = tuple(float(f) for f in values["range_fractions"])
    settings = DemoSettings(**values)
    return settings if settings.enabled else None


# ---------------------------------------------------------------- the oracle


def ranked_by(gains: np.ndarray) -> np.ndarray:
    """Candidate indices, the largest gain first (ties in index order)."""
    return np.argsort(-gains, kind="stable")


class CacheOracle:
    """Greedy from one object's visibility cache, on the state of an InspectionEnv episode.

    The env's ground truth and the cache's are both sampled from the mesh with seed 0; the
    index map between them is found once (``cache.indices_of``), so any order works and a
    cache of another sampling is refused rather than misread."""

    def __init__(self, cache: VisibilityCache, truth_points: np.ndarray) -> None:
        if np.any(cache.views[:, 3:] != 0.0):
            raise ValueError("the oracle needs look-at candidates (an action has no aim offset)")
        index = cache.indices_of(truth_points)
        if index is None:
            raise ValueError("the visibility cache's ground truth is not the environment's "
                             "(another gt_points or sampling)")
        self.cache, self.index = cache, index

    @classmethod
    def for_object(cls, spec: ObjectSpec, config: TaskConfig, candidates: CandidateSpec,
                   cache_dir: str | Path | None = None) -> "CacheOracle":
        """The oracle of ``spec`` as the env sees it (same sensor and ground truth); its
        cache is read, or built and stored the first time."""
        scanner, truth = object_assets(spec, config.sensor, config.coverage)
        cache = build_cache(scanner.mesh, config.sensor, config.coverage, candidates,
                            gt_seed=0, cache_dir=cache_dir or None, workers=1)
        return cls(cache, truth.points)

    def action(self, candidate: int, env: InspectionEnv) -> np.ndarray:
        """The env's normalised action that takes candidate ``candidate``'s view."""
        return env.box.to_unit(self.cache.views[candidate, :3]).astype(np.float32)

    def gains(self, env: InspectionEnv) -> np.ndarray:
        """Every candidate's gain on the episode's unseen required points."""
        tracker = env.episode.tracker
        wanted = np.zeros(self.cache.num_points, dtype=bool)
        wanted[self.index[tracker.required & ~tracker.seen]] = True
        return self.cache.gains(wanted)

    def ranked(self, env: InspectionEnv) -> np.ndarray:
        """Every candidate, the largest gain on the episode's unseen points first."""
        return ranked_by(self.gains(env))

    def label(self, env: InspectionEnv, action: np.ndarray, tolerance: float,
              gains: np.ndarray | None = None) -> int:
        """DAgger's label for the learner's ``action`` (normalised) on the env's state: the
        candidate nearest it in the action box among those gaining at least (1 -
        ``tolerance``) x the best gain (all of them where none gains anything). ``gains``:
        the state's :meth:`gains`, where the caller has them already."""
        gains = (self.gains(env) if gains is None else gains).astype(np.float64)
        best = float(gains.max())
        good = np.flatnonzero(gains >= (1.0 - tolerance) * best) if best > 0 else \
            np.arange(len(gains))
        units = np.array([env.box.to_unit(view) for view in self.cache.views[good, :3]])
        distance = np.sum((units - np.asarray(action, dtype=np.float64)) ** 2, axis=1)
        return int(good[np.argmin(distance)])

    def branch(self, candidate: int, env: InspectionEnv) -> tuple[np.ndarray, float, bool, bool]:
        """(next obs, reward, terminated, truncated) had the env taken ``candidate`` now,
        from its cached seen mask alone: the tracker's seen rule and the episode's own
        reward, budget and V2 encoding, so the same as a scan up to the float rounding of
        the action (a test compares them)."""
        episode = env.episode
        tracker = episode.tracker
        seen = tracker.seen | self.cache.seen(candidate)[self.index]
        coverage = 100.0 * float(np.count_nonzero(seen & tracker.required)) / float(
            np.count_nonzero(tracker.required))
        rules = episode.config.reward
        reward = rules.reward(coverage - tracker.coverage, coverage)
        terminated = rules.target_reached(coverage)
        truncated = not terminated and rules.budget_spent(episode.views + 1)
        obs = encode_v2(episode.ground_truth.points, tracker.required, seen, episode.state_index)
        return np.clip(obs, -2.0, 2.0), reward, terminated, truncated


# ---------------------------------------------------------------- the demonstrations


_COLUMNS = ("obs", "actions", "rewards", "next_obs", "dones", "timeouts", "candidate", "kind",
            "episode")


@dataclass
class Demonstrations:
    """Transitions of the oracle's episodes, as SAC's replay buffer holds them.

    ``kind`` is ORACLE (the oracle's action, the only ones cloned), RANDOM or
    COUNTERFACTUAL (a cache-labelled branch off the state, not taken in the episode);
    ``candidate`` the cache index of the view (-1: a random action), ``timeout`` a
    truncation at the budget (bootstrapped, not terminal), ``episode`` the episode."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    dones: np.ndarray
    timeouts: np.ndarray
    candidate: np.ndarray
    kind: np.ndarray
    episode: np.ndarray
    meta: dict

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def expert(self) -> np.ndarray:
        return self.kind == ORACLE

    def save(self, path: Path) -> None:
        """Atomically (an interrupted write never leaves half a file to be read back)."""
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, obs=self.obs, actions=self.actions, rewards=self.rewards,
                            next_obs=self.next_obs, dones=self.dones, timeouts=self.timeouts,
                            candidate=self.candidate, kind=self.kind,
                            episode=self.episode,
                            meta=np.array(json.dumps(self.meta)))
        tmp.replace(path)

    def extended(self, arrays: dict[str, np.ndarray], meta: dict) -> "Demonstrations":
        """These transitions followed by ``arrays`` (the columns of more), with ``meta``."""
        if not len(arrays["actions"]):
            return Demonstrations(**{k: getattr(self, k) for k in _COLUMNS}, meta=meta)
        return Demonstrations(**{k: np.concatenate([getattr(self, k), arrays[k]])
                                 for k in _COLUMNS}, meta=meta)

    @classmethod
    def load(cls, path: Path) -> "Demonstrations":
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in _COLUMNS}
            meta = json.loads(str(data["meta"]))
        return cls(**arrays, meta=meta)


def demo_objects(objects: list[ObjectSpec], count: int) -> list[ObjectSpec]:
    """``count`` of ``objects`` evenly spread over the list (0 or more than there are: all),
    so a config of motors then parts demonstrates on both."""
    if count <= 0 or count >= len(objects):
        return list(objects)
    picks = np.unique(np.linspace(0, len(objects) - 1, count).round().astype(int))
    return [objects[int(i)] for i in picks]


def demo_key(objects: list[ObjectSpec], config: TaskConfig, settings: DemoSettings,
             seed: int, roi_counts: RoiCounts = None) -> str:
    """Content hash of everything the stored demonstrations depend on."""
    content = {"format": DEMO_FORMAT, "objects": [repr(o) for o in objects],
               "task": repr(config), "settings": settings.rollout_part(), "seed": int(seed)}
    if roi_counts:  # coverage keys stay those of the files already stored
        content["roi_counts"] = [int(n) for n in roi_counts]
    text = json.dumps(content, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def collect_demonstrations(objects: list[ObjectSpec], config: TaskConfig,
                           settings: DemoSettings, seed: int = 0,
                           progress: bool = False, roi_counts: RoiCounts = None
                           ) -> Demonstrations:
    """Roll out the cache oracle (epsilon-random) in the real env on every one of
    ``objects``, ``settings.episodes_per_object`` episodes each; returns the transitions
    with the oracle's success rate, mean views and the seconds it took in ``meta``. RoI
    task: the env draws each episode's RoIs (and their number from ``roi_counts``) and the
    oracle's gains are those on the unseen RoI points."""
    start = time.perf_counter()
    oracles = object_oracles(objects, config, settings, progress)
    cache_seconds = time.perf_counter() - start
    env = InspectionEnv(objects, config, roi_counts)
    rng = np.random.default_rng([int(seed), DEMO_FORMAT])
    rows = _Rows()
    keep = rows.keep
    episodes: list[dict] = []
    total = len(objects) * settings.episodes_per_object
    branches = settings.counterfactuals if config.state == "v2" else 0
    bar = tqdm(total=total, desc="oracle episodes", unit="episode", disable=not progress)
    for e in range(total):
        k = e % len(objects)
        oracle = oracles[k]
        obs, info = env.reset(seed=int(seed) * 100_003 + e, options={"object_index": k})
        done = False
        while not done:
            ranked = oracle.ranked(env)
            for j in _branch_candidates(ranked, branches, rng):
                keep(obs, oracle.action(j, env), *oracle.branch(j, env), j, COUNTERFACTUAL, e)
            if rng.random() < settings.epsilon:
                candidate, kind = -1, RANDOM
                action = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
            else:
                candidate, kind = int(ranked[0]), ORACLE
                action = oracle.action(candidate, env)
            next_obs, reward, terminated, truncated, info = env.step(action)
            keep(obs, action, next_obs, reward, terminated, truncated, candidate, kind, e)
            done = terminated or truncated
            obs = next_obs
        episodes.append({"object": info["object"], "views": info["views"],
                         "success": bool(info["is_success"])})
        bar.update(1)
    bar.close()
    arrays = rows.arrays()
    meta = {"episodes": total, "objects": [o.name for o in objects],
            "transitions": len(arrays["actions"]),
            "oracle_transitions": int(np.count_nonzero(arrays["kind"] == ORACLE)),
            "random_transitions": int(np.count_nonzero(arrays["kind"] == RANDOM)),
            "counterfactual_transitions": int(np.count_nonzero(arrays["kind"] == COUNTERFACTUAL)),
            "oracle_success_rate": round(float(np.mean([r["success"] for r in episodes])), 4),
            "oracle_mean_views": round(float(np.mean([r["views"] for r in episodes])), 3),
            "cache_seconds": round(cache_seconds, 1),
            "seconds": round(time.perf_counter() - start, 1)}
    return Demonstrations(**arrays, meta=meta)


def object_oracles(objects: list[ObjectSpec], config: TaskConfig, settings: DemoSettings,
                   progress: bool = False) -> list[CacheOracle]:
    """One cache oracle per object (caches read, or built the first time)."""
    candidates = settings.candidates(config.max_radius)
    bar = tqdm(total=len(objects), desc="oracle caches", unit="object", disable=not progress)
    oracles = []
    for spec in objects:
        oracles.append(CacheOracle.for_object(spec, config, candidates, settings.cache_dir))
        bar.update(1)
    bar.close()
    return oracles


_DTYPES = {"obs": np.float32, "actions": np.float32, "rewards": np.float32,
           "next_obs": np.float32, "dones": bool, "timeouts": bool, "candidate": np.int32,
           "kind": np.int8, "episode": np.int32}


class _Rows:
    """Transitions gathered one at a time, as the columns of :class:`Demonstrations`."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {k: [] for k in _COLUMNS}

    def keep(self, obs, action, next_obs, reward, terminated, truncated, candidate, kind,
             episode) -> None:
        for key, value in (("obs", obs), ("actions", action), ("rewards", reward),
                           ("next_obs", next_obs), ("dones", terminated or truncated),
                           ("timeouts", truncated and not terminated), ("candidate", candidate),
                           ("kind", kind), ("episode", episode)):
            self.rows[key].append(value)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=_DTYPES[k]) for k, v in self.rows.items()}


def _branch_candidates(ranked: np.ndarray, count: int, rng: np.random.Generator
                       ) -> np.ndarray:
    """``count`` candidates to branch on, none the oracle's own (``ranked[0]``): half among
    the next 32 of ``ranked``, half from all the rest, without repeats."""
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    near = rng.choice(ranked[1:33], min(count // 2, len(ranked[1:33])), replace=False)
    rest = np.setdiff1d(ranked[1:], near)
    far = rng.choice(rest, min(count - len(near), len(rest)), replace=False)
    return np.concatenate([near, far]).astype(np.int64)


def load_or_collect(run: Path, objects: list[ObjectSpec], config: TaskConfig,
                    settings: DemoSettings, seed: int, progress: bool = False,
                    roi_counts: RoiCounts = None) -> tuple[Demonstrations, bool]:
    """(demonstrations, read back) from ``run/demonstrations.npz`` when its key matches,
    else rolled out and stored there."""
    key = demo_key(objects, config, settings, seed, roi_counts)
    path = run / DEMO_FILE
    if path.is_file():
        try:
            demos = Demonstrations.load(path)
            if demos.meta.get("key") == key:
                return demos, True
        except (OSError, ValueError, KeyError):  # unreadable: roll out again
            pass
    demos = collect_demonstrations(objects, config, settings, seed, progress, roi_counts)
    demos.meta["key"] = key
    run.mkdir(parents=True, exist_ok=True)
    demos.save(path)
    return demos, False


# ---------------------------------------------------------------- using them in SAC


def _tensor(array: np.ndarray, model: "SAC") -> torch.Tensor:
    return torch.as_tensor(array, dtype=torch.float32, device=model.device)


def bc_losses(model: "SAC", obs: np.ndarray, actions: np.ndarray,
              batch_size: int = 256) -> tuple[float, float]:
    """(MSE of the actor's squashed mean action, mean negative log-likelihood) of
    ``actions`` on ``obs``, in eval mode: the figures cloning is judged by."""
    actor = model.actor
    actor.set_training_mode(False)
    mse, nll = 0.0, 0.0
    with torch.no_grad():
        for b in range(0, len(actions), batch_size):
            m, n = _bc_terms(actor, _tensor(obs[b:b + batch_size], model),
                             _tensor(actions[b:b + batch_size], model))
            count = len(actions[b:b + batch_size])
            mse, nll = mse + float(m) * count, nll + float(n) * count
    return mse / max(1, len(actions)), nll / max(1, len(actions))


def _bc_terms(actor, obs: torch.Tensor, actions: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """MSE of the deterministic (squashed mean) action and NLL of ``actions`` under the
    actor's distribution (SB3 clips the squashed actions away from ±1 itself)."""
    mean, log_std, kwargs = actor.get_action_dist_params(obs)
    dist = actor.action_dist.proba_distribution(mean, log_std, **kwargs)
    mse = F.mse_loss(dist.mode(), actions)
    return mse, -dist.log_prob(actions).mean()


def _bc_step(model: "SAC", optimiser: torch.optim.Optimizer, obs: np.ndarray,
             actions: np.ndarray, nll_weight: float, weight: float = 1.0) -> float:
    """One Adam step of ``weight`` x (MSE + ``nll_weight`` x NLL) on the actor; the loss."""
    mse, nll = _bc_terms(model.actor, _tensor(obs, model), _tensor(actions, model))
    loss = weight * (mse + nll_weight * nll)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(mse.item())


def behaviour_clone(model: "SAC", demos: Demonstrations, settings: DemoSettings,
                    rng: np.random.Generator, progress: bool = False,
                    epochs: int | None = None) -> dict:
    """Fit the actor to the oracle's actions (``epochs``, default ``bc_epochs``, epochs of
    Adam on MSE + ``bc_nll_weight`` x NLL); returns both losses before and after, and the
    seconds."""
    start = time.perf_counter()
    epochs = settings.bc_epochs if epochs is None else int(epochs)
    obs, actions = demos.obs[demos.expert], demos.actions[demos.expert]
    before = bc_losses(model, obs, actions)
    actor = model.actor
    optimiser = torch.optim.Adam(actor.parameters(), lr=settings.bc_learning_rate)
    steps = int(np.ceil(len(actions) / settings.bc_batch_size))
    bar = tqdm(total=epochs * steps, desc="behaviour cloning", unit="step",
               disable=not progress or epochs == 0)
    for _ in range(epochs):
        actor.set_training_mode(True)
        order = rng.permutation(len(actions))
        for b in range(steps):
            pick = order[b * settings.bc_batch_size:(b + 1) * settings.bc_batch_size]
            if len(pick) < 2:  # batch norm needs two samples
                continue
            _bc_step(model, optimiser, obs[pick], actions[pick], settings.bc_nll_weight)
            bar.update(1)
    bar.close()
    after = bc_losses(model, obs, actions)
    return {"samples": int(len(actions)), "epochs": epochs,
            "mse_before": round(before[0], 5), "mse_after": round(after[0], 5),
            "nll_before": round(before[1], 4), "nll_after": round(after[1], 4),
            "seconds": round(time.perf_counter() - start, 1)}


def dagger(model: "SAC", demos: Demonstrations, objects: list[ObjectSpec],
           config: TaskConfig, settings: DemoSettings, seed: int, rng: np.random.Generator,
           val_objects: list[ObjectSpec] | None = None, progress: bool = False,
           roi_counts: RoiCounts = None) -> tuple[Demonstrations, list[dict]]:
    """``settings.dagger_rounds`` rounds of DAgger on ``objects`` after cloning: the actor's
    mean action (as validation judges it) plays the real env; every state it visits gets the
    oracle's label (``CacheOracle.label``), kept as an ORACLE row with its cache-labelled
    outcome, and the learner's own step as a LEARNER row (the replay buffer's, not cloned);
    then ``dagger_epochs`` cloning epochs on every label so far. Returns the demonstrations
    with all rounds' rows, and per round the learner's success and views on the training
    objects (before that round's cloning), the cloning losses and, with ``val_objects``,
    the mean action's validation after it."""
    from .training import acting

    if settings.dagger_rounds <= 0:
        return demos, []
    oracles = object_oracles(objects, config, settings)
    env = InspectionEnv(objects, config, roi_counts)
    first = int(demos.episode.max()) + 1 if len(demos) else 0
    per_round = len(objects) * settings.dagger_episodes_per_object
    branches = settings.dagger_counterfactuals if config.state == "v2" else 0
    log = []
    bar = tqdm(total=settings.dagger_rounds * per_round, desc="DAgger episodes",
               unit="episode", disable=not progress)
    for r in range(settings.dagger_rounds):
        start = time.perf_counter()
        policy = acting(model, "mean")
        rows, results = _Rows(), []
        for e in range(per_round):
            k, episode = e % len(objects), first + r * per_round + e
            oracle = oracles[k]
            obs, info = env.reset(seed=int(seed) * 100_003 + 50_000 + episode,
                                  options={"object_index": k})
            done = False
            while not done:
                action = np.asarray(policy(obs), dtype=np.float32)
                gains = oracle.gains(env)  # once a state, for the branches and the label
                if branches:
                    for j in _branch_candidates(ranked_by(gains), branches, rng):
                        rows.keep(obs, oracle.action(j, env), *oracle.branch(j, env), j,
                                  COUNTERFACTUAL, episode)
                label = oracle.label(env, action, settings.dagger_tolerance, gains)
                rows.keep(obs, oracle.action(label, env), *oracle.branch(label, env), label,
                          ORACLE, episode)
                next_obs, reward, terminated, truncated, info = env.step(action)
                rows.keep(obs, action, next_obs, reward, terminated, truncated, -1, LEARNER,
                          episode)
                done = terminated or truncated
                obs = next_obs
            results.append((bool(info["is_success"]), info["views"]))
            bar.update(1)
        arrays = rows.arrays()
        labels = int(np.count_nonzero(arrays["kind"] == ORACLE))
        demos = demos.extended(arrays, {**demos.meta, "dagger_rounds": r + 1,
                                        "transitions": len(demos) + len(arrays["actions"])})
        entry = {"round": r + 1, "episodes": per_round, "labels": labels,
                 "branches": int(np.count_nonzero(arrays["kind"] == COUNTERFACTUAL)),
                 "learner_success_rate": round(float(np.mean([s for s, _ in results])), 4),
                 "learner_mean_views": round(float(np.mean([v for _, v in results])), 3),
                 "rollout_seconds": round(time.perf_counter() - start, 1),
                 "behaviour_cloning": behaviour_clone(model, demos, settings, rng,
                                                      epochs=settings.dagger_epochs)}
        if val_objects:
            entry["validation"] = _validate(model, val_objects, config, roi_counts)
        log.append(entry)
        if progress:
            tqdm.write(f"DAgger round {r + 1}: learner {entry['learner_success_rate']:.0%}, "
                       f"{entry['learner_mean_views']} views on the training objects; "
                       f"{labels} labels; validation {entry.get('validation')}")
    bar.close()
    return demos, log


def dagger_key(demos_key: str, settings: DemoSettings) -> str:
    """Content hash of what the stored DAgger demonstrations depend on besides the actor."""
    keys = ("bc_epochs", "bc_batch_size", "bc_learning_rate", "bc_nll_weight",
            "dagger_rounds", "dagger_episodes_per_object", "dagger_tolerance", "dagger_epochs")
    chosen = {k: getattr(settings, k) for k in keys}
    if settings.dagger_counterfactuals:  # keys of the files already stored stay as they were
        chosen["dagger_counterfactuals"] = settings.dagger_counterfactuals
    text = json.dumps({"demonstrations": demos_key, "settings": chosen}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


class OnlineCloning(BaseCallback):
    """Behaviour cloning beside online SAC: after every env step until ``steps`` (counted
    in timesteps, as ``total_timesteps``), one cloning step on a batch of the oracle's
    actions with weight ``weight`` x (1 - t / steps); logs ``demo/bc_weight`` and
    ``demo/bc_mse``. The optimiser is its own (SAC's Adam moments stay SAC's)."""

    def __init__(self, demos: Demonstrations, settings: DemoSettings, seed: int) -> None:
        super().__init__()
        self.obs, self.actions = demos.obs[demos.expert], demos.actions[demos.expert]
        self.settings = settings
        self.rng = np.random.default_rng([seed, DEMO_FORMAT, 2])
        self.optimiser: torch.optim.Optimizer | None = None
        self.mse: list[float] = []

    def _on_step(self) -> bool:
        done = int(self.model.num_timesteps)
        steps = self.settings.bc_online_steps
        if done >= steps or len(self.actions) < 2:
            return True
        if self.optimiser is None:
            self.optimiser = torch.optim.Adam(self.model.actor.parameters(),
                                              lr=self.settings.bc_learning_rate)
        weight = self.settings.bc_online_weight * (1.0 - done / steps)
        pick = self.rng.choice(len(self.actions), min(self.settings.bc_batch_size,
                                                      len(self.actions)), replace=False)
        self.model.actor.set_training_mode(True)
        self.mse.append(_bc_step(self.model, self.optimiser, self.obs[pick], self.actions[pick],
                                 self.settings.bc_nll_weight, weight))
        self.model.actor.set_training_mode(False)
        self.logger.record("demo/bc_weight", weight)
        self.logger.record("demo/bc_mse", float(np.mean(self.mse[-100:])))
        return True


def fill_buffer(model: "SAC", demos: Demonstrations) -> int:
    """Add every demonstration to the model's replay buffer; returns how many were added.
    The buffer takes one transition per env at a time: the last group is topped up with
    the first transitions again (a few duplicates, no made-up data)."""
    buffer = model.replay_buffer
    n_envs = buffer.n_envs
    order = np.arange(len(demos))
    if len(order) % n_envs:
        order = np.concatenate([order, order[:n_envs - len(order) % n_envs]])
    for group in order.reshape(-1, n_envs):
        infos = [{"TimeLimit.truncated": bool(demos.timeouts[i])} for i in group]
        buffer.add(demos.obs[group], demos.next_obs[group], demos.actions[group],
                   demos.rewards[group], demos.dones[group].astype(np.float32), infos)
    return len(order)


def pretrain_critic(model: "SAC", steps: int, progress: bool = False) -> dict:
    """``steps`` soft Bellman steps of the twin critics on the replay buffer: SAC's critic
    loss and target update, next actions from the current actor, which is not trained
    here (module docstring). Returns the mean loss of the first and last tenth."""
    start = time.perf_counter()
    policy, actor, critic = model.policy, model.actor, model.critic
    losses = []
    bar = tqdm(total=steps, desc="critic pre-training", unit="step",
               disable=not progress or steps == 0)
    for step in range(steps):
        policy.set_training_mode(True)
        data = model.replay_buffer.sample(model.batch_size)
        discounts = data.discounts if getattr(data, "discounts", None) is not None \
            else model.gamma
        with torch.no_grad():
            ent_coef = (torch.exp(model.log_ent_coef) if model.log_ent_coef is not None
                        else model.ent_coef_tensor)
            next_actions, next_log_prob = actor.action_log_prob(data.next_observations)
            next_q = torch.cat(model.critic_target(data.next_observations, next_actions), dim=1)
            next_q = next_q.min(dim=1, keepdim=True).values - ent_coef * next_log_prob[:, None]
            target = data.rewards + (1.0 - data.dones) * discounts * next_q
        loss = 0.5 * sum(F.mse_loss(q, target) for q in critic(data.observations, data.actions))
        critic.optimizer.zero_grad()
        loss.backward()
        critic.optimizer.step()
        if step % model.target_update_interval == 0:
            _polyak(critic.parameters(), model.critic_target.parameters(), model.tau)
            _polyak(model.batch_norm_stats, model.batch_norm_stats_target, 1.0)
        losses.append(loss.item())
        bar.update(1)
    bar.close()
    tenth = max(1, steps // 10)
    return {"steps": steps,
            "loss_first": round(float(np.mean(losses[:tenth])), 5) if losses else None,
            "loss_last": round(float(np.mean(losses[-tenth:])), 5) if losses else None,
            "seconds": round(time.perf_counter() - start, 1)}


def _polyak(params, targets, tau: float) -> None:
    from stable_baselines3.common.utils import polyak_update

    polyak_update(params, targets, tau)


def start_from_demonstrations(model: "SAC", cfg: dict, run_dir: str | Path,
                              objects: list[ObjectSpec], config: TaskConfig,
                              resumed: bool = False, val_objects: list[ObjectSpec] | None = None,
                              progress: bool = False, roi_counts: RoiCounts = None
                              ) -> list[BaseCallback]:
    """What ``training.train`` calls before ``model.learn``; returns the callbacks to add to
    it (online cloning, while it lasts). A fresh run gets demonstrations (rolled out or read
    back), behaviour cloning, critic pre-training, the buffer prefilled and
    ``learning_starts`` set; a resumed run the buffer refilled, where it did not come back
    with the checkpoint, and the rest of its online cloning. Writes the log to
    ``demonstrations.json`` (``demonstrations_resume.json``); nothing for a config without
    demonstrations."""
    settings = demo_settings(cfg)
    if settings is None:
        return []
    refill = settings.keep_in_buffer and model.replay_buffer.size() == 0
    cloning = settings.bc_online_steps > int(model.num_timesteps)
    if resumed and not (refill or cloning):
        return []  # the demonstrations came back with the replay buffer; cloning is over
    run = Path(run_dir)
    seed = int(cfg.get("seed", 0))
    start = time.perf_counter()
    demos, reused = load_or_collect(run, demo_objects(objects, settings.objects), config,
                                    settings, seed, progress, roi_counts)
    log: dict = {"settings": {**asdict(settings),
                              "range_fractions": list(settings.range_fractions)},
                 "demonstrations": {**demos.meta, "read_back": reused}}
    key = dagger_key(demos.meta["key"], settings) if settings.dagger_rounds else ""
    if resumed:
        if key:  # the rows of the run's own DAgger rounds, where they were stored
            demos = _read_dagger(run / DAGGER_FILE, key) or demos
        log["resumed"] = {"buffer_refilled": fill_buffer(model, demos) if refill else 0,
                          "dagger_rows": bool(demos.meta.get("dagger_rounds"))}
    else:
        rng = np.random.default_rng([seed, DEMO_FORMAT, 1])
        torch.manual_seed(seed)
        log["behaviour_cloning"] = behaviour_clone(model, demos, settings, rng, progress)
        if val_objects:
            log["behaviour_cloning"]["validation"] = _validate(model, val_objects, config,
                                                               roi_counts)
        if key:
            demos, log["dagger"] = dagger(model, demos, demo_objects(objects, settings.objects),
                                          config, settings, seed, rng, val_objects, progress,
                                          roi_counts)
            demos.meta["dagger_key"] = key
            demos.save(run / DAGGER_FILE)
        if settings.critic_steps or settings.keep_in_buffer:
            fill_buffer(model, demos)
        if settings.critic_steps:
            log["critic_pretraining"] = pretrain_critic(model, settings.critic_steps, progress)
        if not settings.keep_in_buffer:
            model.replay_buffer.reset()
        log["buffer_after"] = int(model.replay_buffer.size() * model.replay_buffer.n_envs)
        model.learning_starts = settings.learning_starts
    log["online_cloning_until"] = settings.bc_online_steps if cloning else 0
    log["seconds"] = round(time.perf_counter() - start, 1)
    (run / (DEMO_LOG_RESUMED if resumed else DEMO_LOG)).write_text(
        json.dumps(log, indent=1) + "\n")
    if progress:
        how = "read back" if reused else f"rolled out in {demos.meta['seconds']} s"
        bc = log.get("behaviour_cloning")
        cloned = f"BC mse {bc['mse_before']} -> {bc['mse_after']}; " if bc else ""
        print(f"demonstrations: {demos.meta['transitions']} transitions ({how}); {cloned}"
              f"{log['seconds']} s in all", flush=True)
    return [OnlineCloning(demos, settings, seed)] if cloning else []


def _read_dagger(path: Path, key: str) -> Demonstrations | None:
    """The stored DAgger demonstrations when they match ``key``, else None."""
    if not path.is_file():
        return None
    try:
        demos = Demonstrations.load(path)
    except (OSError, ValueError, KeyError):
        return None
    return demos if demos.meta.get("dagger_key") == key else None


def _validate(model: "SAC", objects: list[ObjectSpec], config: TaskConfig,
              roi_counts: RoiCounts = None) -> dict:
    """The cloned actor's mean action on the validation objects (as ValidationCallback
    judges it at every evaluation), one episode per object at least 8."""
    from .training import acting, run_episodes, validation_summary

    env = InspectionEnv(objects, config, roi_counts)
    summary = validation_summary(run_episodes(acting(model, "mean"), env,
                                              max(8, len(objects)), seed=10_000))
    digits = {"success_rate": 4, "mean_views": 3, "final_coverage": 2}
    return {key: round(value, digits[key]) for key, value in summary.items()}
