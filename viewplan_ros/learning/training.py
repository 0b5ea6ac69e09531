"""RL training with Stable-Baselines3 (SAC default, PPO): YAML config in, checkpoints out.

A run folder holds ``config.yaml`` (as used), ``progress.csv``, ``monitor.monitor.csv`` and
TensorBoard events, ``checkpoints/`` (SB3 zips and the replay buffer, for resuming),
``eval.csv`` (validation motors), ``training.json``, and the exported policies ``final/``
and ``best/`` (``policy.pt`` + ``policy.yaml``: weights-only state dict and what is needed
to rebuild the network), which the planner node serves. A new run refuses a folder that
holds results unless told to resume or to overwrite them (:class:`RunFolderError`).

Run folders are trusted input: ``--resume`` unpickles the SB3 zips and the replay buffer,
which can run arbitrary code, so only resume runs you made yourself. (The exported
``policy.pt`` is read weights-only and is safe to take from others.)

Configs are checked against :data:`CONFIG_SCHEMA` when loaded: a misspelt key is an error
naming the key, the closest known one and the file, not a silently ignored setting.
"""
from __future__ import annotations

import copy
import csv
import inspect
import json
import os
import shutil
import time
from dataclasses import fields
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import CSVOutputFormat, Logger, make_output_format
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.utils import get_linear_fn
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor
from tqdm import tqdm

from ..core.inspection import TaskConfig
from ..core.names import did_you_mean
from ..core.values import (
    LAYER_WIDTHS, MESH_FILES, PERCENT, Flag, Kind, ListOf, Number, Whole, value_problems,
)
from ..core.policies import RL_ACTION_MODES
from .demonstrations import DEMO_KEYS, demonstration_problems, start_from_demonstrations
from .envs import INFEASIBLE_MODES, InspectionEnv
from .extractors import PointCloudExtractor
from .objects import FAMILIES, SPLITS, Augmentation, mesh_objects, object_split
from .policy_io import act, check_action_mode

ALGOS = {"sac": SAC, "ppo": PPO}
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


class ConfigError(ValueError):
    """A training or SL config that cannot be read or holds keys nothing reads."""


class RunFolderError(ValueError):
    """A run folder that does not fit the request: results a fresh run would clobber, or
    nothing to resume from."""


# The keys a training config may hold: what train, task_config, object_list, policy_kwargs
# and export_policy read. Anything else is a typo that would otherwise be ignored silently.
TOP_LEVEL_KEYS = frozenset({
    "algo", "seed", "total_timesteps", "torch_threads", "n_envs", "meshes", "bf16",
    "net_arch", "share_features_extractor", "checkpoint_every", "save_replay_buffer",
    "cell", "infeasible"})
#: task_config's own keys, plus the TaskConfig fields it passes through (not the nested
#: configs, which it builds itself, nor num_rois, which it reads as n_rois).
TASK_KEYS = frozenset({"task", "max_views", "gt_points", "n_rois", "roi_points", "roi_counts"}
                      | {f.name for f in fields(TaskConfig)}
                      - {"num_rois", "sensor", "coverage", "reward"})
#: SB3 constructor parameters that train sets itself, and where to set them instead.
SET_BY_TRAIN = {"policy": "train (MlpPolicy)", "env": "train (the config's motors)",
                "policy_kwargs": "train (encoder, net_arch, share_features_extractor)",
                "seed": "train (use the top-level 'seed')", "device": "train (--device)",
                "verbose": "train", "self": "train", "_init_setup_model": "train"}


def _constructor_keys(cls) -> frozenset[str]:
    """Keyword parameters of an SB3 algorithm a config section may set."""
    return frozenset(name for name, p in inspect.signature(cls.__init__).parameters.items()
                     if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
                     and name not in SET_BY_TRAIN)


#: Section name -> the keys it may hold (``sac:`` and ``ppo:`` from the SB3 constructors).
CONFIG_SCHEMA: dict[str, frozenset[str]] = {
    "task": TASK_KEYS,
    "motors": frozenset({"set_seed", *SPLITS}),
    "parts": frozenset({"set_seed", *SPLITS}),
    "augment": frozenset({"max_tilt_deg", "scale_range", "resting_poses", "copies"}),
    "encoder": frozenset({"name", "sizes", "unseen_summary"}),
    "eval": frozenset({"every", "episodes", "action_mode"}),
    "demonstrations": DEMO_KEYS,   # learning/demonstrations.py: the oracle starts SAC
    **{name: _constructor_keys(cls) for name, cls in ALGOS.items()},
}


def unknown_key_problems(mapping: dict, known, prefix: str = "",
                         reserved: dict[str, str] | None = None) -> list[str]:
    """One line per key of ``mapping`` not in ``known``, with the closest known key."""
    problems = []
    for key in mapping:
        if key in known:
            continue
        name = f"{prefix}{key}"
        if reserved and key in reserved:
            problems.append(f"{name!r} is set by {reserved[key]}")
            continue
        problems.append(f"unknown key {name!r}{did_you_mean(key, known, prefix)}")
    return problems


#: The kinds of the values training reads (top level and per section): a config with
#: ``n_envs: 0`` or ``eval.every: 0`` ended in an IndexError or ZeroDivisionError, and
#: ``total_timesteps: -5`` exported an untrained policy.
TOP_LEVEL_VALUES: dict[str, Kind] = {
    "seed": Whole(0), "total_timesteps": Whole(1), "torch_threads": Whole(1),
    "n_envs": Whole(1), "checkpoint_every": Whole(1), "bf16": Flag(),
    "share_features_extractor": Flag(), "save_replay_buffer": Flag(),
    "net_arch": LAYER_WIDTHS, "meshes": MESH_FILES}
SECTION_VALUES: dict[str, dict[str, Kind]] = {
    "eval": {"every": Whole(1), "episodes": Whole(1)},
    "task": {"state_points": Whole(1), "gt_points": Whole(0), "n_rois": Whole(1),
             "roi_points": Whole(1), "max_views": Whole(0),
             "target_coverage": PERCENT},
    **{f"{family}s": {"set_seed": Whole(0), **{split: Whole(0) for split in SPLITS}}
       for family in FAMILIES},
}


def validate_config(cfg: dict, source: str | Path = "training config") -> None:
    """Refuse keys no part of training reads, and values of the wrong kind, naming them and
    ``source``."""
    problems = unknown_key_problems(cfg, TOP_LEVEL_KEYS | set(CONFIG_SCHEMA))
    problems += value_problems(cfg, TOP_LEVEL_VALUES)
    for section, known in CONFIG_SCHEMA.items():
        if section not in cfg:
            continue
        value = cfg[section]
        if not isinstance(value, dict):
            problems.append(f"{section!r} must be a mapping, got {type(value).__name__}")
            continue
        reserved = SET_BY_TRAIN if section in ALGOS else None
        problems += unknown_key_problems(value, known, f"{section}.", reserved)
        problems += value_problems(value, SECTION_VALUES.get(section, {}), f"{section}.")
        if section in ALGOS:
            problems += _schedule_problems(value, section)
    algo = cfg.get("algo", "sac")
    if algo not in ALGOS:
        problems.append(f"unknown algo {algo!r}; choose one of {sorted(ALGOS)}")
    problems += _cell_problems(cfg)
    problems += _roi_count_problems(cfg)
    problems += demonstration_problems(cfg)
    mode = (cfg.get("eval") or {}).get("action_mode", "mean") if isinstance(
        cfg.get("eval"), dict) else "mean"
    if mode not in RL_ACTION_MODES or (mode == "critic" and algo != "sac"):
        problems.append(f"eval.action_mode {mode!r}: use one of {RL_ACTION_MODES} "
                        "(critic: SAC only)")
    if problems:
        raise ConfigError(f"training config {source}: " + "; ".join(problems))


def schedule_start(value) -> tuple[float, bool]:
    """(start, linear) of a ``learning_rate`` or PPO ``clip_range``: a number > 0, or
    ``linear_<start>`` (from start to 0 over the run); ValueError otherwise. The one
    reading of both, for the config check and for training (:func:`schedule`)."""
    text = value.split("_", 1)[1] if isinstance(value, str) and value.startswith(
        "linear_") else None
    number = text if text is not None else value
    if not Number(0.0, above=True).ok(number):
        raise ValueError(f"must be a number > 0 or 'linear_<start>', got {value!r}")
    return float(number), text is not None


def schedule(value):
    """What SB3 takes for :func:`schedule_start`'s value: the number, or its schedule."""
    start, linear = schedule_start(value)
    return get_linear_fn(start, 0.0, 1.0) if linear else start


def _schedule_problems(section: dict, algo: str) -> list[str]:
    """``learning_rate`` (and PPO's ``clip_range``), as :func:`schedule_start` reads them."""
    problems = []
    for key in ("learning_rate", "clip_range"):
        if section.get(key) is None or (key == "clip_range" and algo != "ppo"):
            continue
        try:
            schedule_start(section[key])
        except ValueError as exc:
            problems.append(f"{algo}.{key} {exc}")
    return problems


def _roi_count_problems(cfg: dict) -> list[str]:
    """``task.roi_counts`` (the numbers of RoIs episodes draw from) must be integers >= 1:
    said before a run folder is written or a cache built, not at the first episode."""
    counts = (cfg.get("task") or {}).get("roi_counts") if isinstance(cfg.get("task"), dict) \
        else None
    if counts is None:
        return []
    if not (ListOf(Whole(1), "").ok(list(counts) if isinstance(counts, tuple) else counts)
            and counts):
        return [f"'task.roi_counts' must be a list of integers >= 1, got {counts!r}"]
    return []


def _cell_problems(cfg: dict) -> list[str]:
    """``cell:`` (a cell YAML or ``default``: train under a robot cell, the views made
    feasible as the planner serves them) must load; ``infeasible:`` is the env's mode."""
    problems = []
    if cfg.get("infeasible", "nearest") not in INFEASIBLE_MODES:
        problems.append(f"infeasible must be one of {INFEASIBLE_MODES}, got "
                        f"{cfg.get('infeasible')!r}")
    if cfg.get("cell"):
        from ..core.cell_planning import load_cell  # pinocchio only with a cell

        try:
            load_cell(str(cfg["cell"]))
        except ValueError as exc:  # CellError names the file and field
            problems.append(f"cell: {exc}")
    return problems


def read_yaml(file: str | Path, what: str = "config") -> dict:
    """A YAML mapping from ``file``; broken YAML is a ConfigError naming file and line
    rather than a parser traceback."""
    file = Path(file)
    try:
        data = yaml.safe_load(file.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{what} {file}{where}: not valid YAML ({problem})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {file} is not a mapping of keys to values "
                          f"(got a {type(data).__name__})")
    return data


def resolve_config_path(path: str | Path, what: str = "training config") -> Path:
    """``path`` as given, or the file of that name in the shipped config folder."""
    file = Path(path)
    if not file.exists() and (CONFIG_DIR / file).exists():
        file = CONFIG_DIR / file
    if not file.exists():
        raise FileNotFoundError(f"{what} not found: {path}")
    return file


def load_checked_config(path: str | Path, what: str, check) -> dict:
    """A config (a file, or a name in the shipped config folder), checked by
    ``check(cfg, file)``; ``base:`` names another config of the same kind (path relative to
    this file's folder) that it extends, section by section.

    Each file is checked on its own, so broken YAML or an unknown key is an error naming the
    file it is in; the merged config is the union of valid files and so valid too."""
    return _load_with_bases(path, what, check, ())


def _load_with_bases(path: str | Path, what: str, check, chain: tuple[Path, ...]) -> dict:
    """load_checked_config below the files in ``chain`` (those that led here: a base
    naming one of them again would never end)."""
    file = resolve_config_path(path, what)
    if file.resolve() in chain:
        raise ConfigError(f"{what} {file}: its base: chain comes back to itself")
    data = read_yaml(file, what)
    base = data.pop("base", None)
    if base is not None and not isinstance(base, str):
        raise ConfigError(f"{what} {file}: 'base' must name a config file, got {base!r}")
    check(data, file)
    if base:
        merged = _load_with_bases(file.parent / base, what, check, chain + (file.resolve(),))
        _deep_update(merged, data)
        return merged
    return data


def load_config(path: str | Path) -> dict:
    """A YAML training config (``base:`` as :func:`load_checked_config`), validated."""
    return load_checked_config(path, "training config", validate_config)


def _deep_update(target: dict, update: dict) -> None:
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(target.get(key), dict):
            _deep_update(target[key], value)
        else:
            target[key] = value


def task_config(cfg: dict) -> TaskConfig:
    """The task of a training config's ``task:`` section (flat values, as nodes hold them)."""
    task = dict(cfg.get("task", {}))
    task.pop("roi_counts", None)  # drawn per episode by the environment
    return TaskConfig.from_flat(**task)


def object_list(cfg: dict, split: str) -> list:
    """The objects of ``split``: generated families (``motors:``, ``parts:``, counts per
    split), augmented for training when ``augment:`` is given, and mesh files for training
    (``meshes:``; the shared validation meshes are refused)."""
    augment = dict(cfg.get("augment") or {})
    copies = int(augment.pop("copies", 1))
    objects = []
    for family in FAMILIES:
        section = cfg.get(f"{family}s", {})
        count = int(section.get(split, 0))
        if count:
            objects += object_split(
                family, split, count, int(section.get("set_seed", 0)),
                augment=Augmentation(**augment) if cfg.get("augment") and split == "train"
                else None, copies=copies if cfg.get("augment") and split == "train" else 1)
    if split == "train":
        objects += mesh_objects(cfg.get("meshes", []), split="train")
    return objects


def make_env_fn(objects: list, config: TaskConfig, seed: int, roi_counts=None,
                cell: str = "", infeasible: str = "nearest"):
    """A factory of one training env; under ``cell`` (a choice, loaded in the env's own
    process: a Pinocchio model does not pickle) the views are made feasible."""
    def _make() -> InspectionEnv:
        env = make_env(objects, config, roi_counts, cell, infeasible)
        env.reset(seed=seed)
        return env
    return _make


def make_env(objects: list, config: TaskConfig, roi_counts=None, cell: str = "",
             infeasible: str = "nearest") -> InspectionEnv:
    if not cell:
        return InspectionEnv(objects, config, roi_counts)
    from ..core.cell_planning import load_cell

    return InspectionEnv(objects, config, roi_counts, cell=load_cell(cell),
                         infeasible=infeasible)


def policy_kwargs(cfg: dict) -> dict:
    enc = cfg.get("encoder", {})
    kwargs = {
        "features_extractor_class": PointCloudExtractor,
        "features_extractor_kwargs": {"encoder": enc.get("name", "pointnet"),
                                      "sizes": enc.get("sizes", "cpu"),
                                      "unseen_summary": bool(enc.get("unseen_summary", False)),
                                      "bf16": bool(cfg.get("bf16", False))},
        "net_arch": list(cfg.get("net_arch", [256, 256])),
        "share_features_extractor": bool(cfg.get("share_features_extractor", True)),
    }
    return kwargs


def _algo_kwargs(cfg: dict, algo: str) -> dict:
    kwargs = copy.deepcopy(cfg.get(algo, {}))
    kwargs["learning_rate"] = schedule(kwargs.get("learning_rate", 3e-4))
    if algo == "ppo" and kwargs.get("clip_range") is not None:
        kwargs["clip_range"] = schedule(kwargs["clip_range"])
    return kwargs


class ProgressCallback(BaseCallback):
    """A tqdm bar over environment steps with the latest episode coverage and views."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar = None
        self.last_views: list[int] = []
        self.last_coverage: list[float] = []

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, initial=self.model.num_timesteps, unit="step",
                        desc="training", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        for done, info in zip(self.locals.get("dones", []), self.locals.get("infos", [])):
            if done:
                self.last_views = (self.last_views + [info["views"]])[-50:]
                self.last_coverage = (self.last_coverage + [info["coverage"]])[-50:]
        if self.last_views and self.n_calls % 20 == 0:
            self.bar.set_postfix(views=f"{np.mean(self.last_views):.2f}",
                                 coverage=f"{np.mean(self.last_coverage):.1f}")
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def run_episodes(policy_fn, env: InspectionEnv, episodes: int, seed: int) -> list[dict]:
    """Roll out ``policy_fn(obs) -> action`` for ``episodes`` episodes, cycling objects."""
    rows = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k, options={"object_index": k % len(env.objects)})
        coverages = [info["coverage"]]
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy_fn(obs))
            coverages.append(info["coverage"])
            done = terminated or truncated
        rows.append({"object": info["object"], "views": info["views"],
                     "success": bool(info["is_success"]), "coverage_per_view": coverages,
                     "final_coverage": coverages[-1]})
    return rows


def validation_summary(rows: list[dict]) -> dict:
    """What a validation records of its episodes (eval.csv, validation_<mode>.csv)."""
    return {"success_rate": float(np.mean([r["success"] for r in rows])),
            "mean_views": float(np.mean([r["views"] for r in rows])),
            "final_coverage": float(np.mean([r["final_coverage"] for r in rows]))}


def validation_score(summary: dict) -> tuple[float, float, float]:
    """How validations are ranked: success, then fewer views, then coverage."""
    return (float(summary["success_rate"]), -float(summary["mean_views"]),
            float(summary["final_coverage"]))


def acting(model, mode: str = "mean"):
    """``obs -> action`` of a training model as a policy of that ``mode`` is served (see
    RLPolicy): ``mean``, ``sample`` or ``critic`` (SAC; its draws from a fixed seed, so two
    validations of one model agree)."""
    check_action_mode(model.policy, mode, "this model")
    generator = torch.Generator().manual_seed(0)
    return lambda obs: act(model.policy, obs, mode, generator)


class ValidationCallback(BaseCallback):
    """Every ``every`` steps: episodes on the validation objects, acting as the policy will
    be served (``action_mode``); logs success rate and mean views, appends to eval.csv and
    exports the best policy so far."""

    def __init__(self, env: InspectionEnv, run_dir: Path, every: int, episodes: int,
                 export, action_mode: str = "mean") -> None:
        super().__init__()
        self.env, self.run_dir, self.every, self.episodes = env, run_dir, every, episodes
        self.export, self.action_mode = export, action_mode
        self.best = (-1.0, -1e9, -1.0)
        self.next_at = every

    def _on_training_start(self) -> None:
        """On resume: the next evaluation is the next multiple of ``every`` (not one per step
        to catch up), and ``best/`` is only replaced by a policy better than every earlier
        evaluation in eval.csv."""
        done = int(self.model.num_timesteps)
        self.next_at = (done // self.every + 1) * self.every
        path = self.run_dir / "eval.csv"
        if done and path.is_file() and (self.run_dir / "best").is_dir():
            with path.open(newline="") as f:
                for row in csv.DictReader(f):
                    if int(row["timesteps"]) <= done:
                        self.best = max(self.best, validation_score(row))

    def _on_step(self) -> bool:
        if self.model.num_timesteps < self.next_at:
            return True
        self.next_at += self.every
        summary = validation_summary(run_episodes(acting(self.model, self.action_mode),
                                                  self.env, self.episodes, seed=10_000))
        for key, value in summary.items():
            self.logger.record(f"eval/{key}", value)
        path = self.run_dir / "eval.csv"
        new = not path.exists()
        with path.open("a", newline="") as f:
            writer = csv.writer(f)
            if new:
                writer.writerow(["timesteps", *summary])
            writer.writerow([self.model.num_timesteps, *summary.values()])
        score = validation_score(summary)
        if score > self.best:
            self.best = score
            self.export(self.model, self.run_dir / "best")
        return True


def revalidate(run_dir: str | Path, action_mode: str, episodes: int | None = None,
               progress: bool = True, threads: int | None = None,
               overwrite: bool = False) -> dict:
    """Validate every saved checkpoint of a run again, acting in ``action_mode``, on its
    config's validation objects with the training run's episodes and seeds: writes
    ``validation_<mode>.csv`` and exports the best (success, then fewer views, then
    coverage) to ``best_<mode>/``, whose policy.yaml names that mode. For a run trained
    with a mean-action validation that will be served otherwise (e.g. critic). The last
    checkpoint is the final model (saved after the last gradient step). An earlier
    validation in that mode is refused unless ``overwrite`` (its pick may be shipped)."""
    run = Path(run_dir)
    cfg_file = run / "config.yaml"
    if not cfg_file.is_file():
        raise RunFolderError(f"{run} holds no config.yaml: not a training run folder")
    out, best_dir = run / f"validation_{action_mode}.csv", run / f"best_{action_mode}"
    found = [p.name for p in (out, best_dir) if p.exists()]
    if found and not overwrite:
        raise RunFolderError(f"{run} already holds a {action_mode} validation "
                             f"({', '.join(found)}): --overwrite to redo it")
    cfg = read_yaml(cfg_file, "run config")
    validate_config(cfg, cfg_file)
    # the run's thread count: another one changes float sums, and near-equal critic values
    # can then pick another action
    torch.set_num_threads(int(threads or cfg.get("torch_threads", os.cpu_count() or 1)))
    algo = cfg.get("algo", "sac")
    zips = sorted((int(p.stem.split("_")[-2]), p) for p in (run / "checkpoints").glob(
        f"{algo}_*_steps.zip") if p.stem.split("_")[-2].isdigit())
    if not zips:
        raise RunFolderError(f"{run}/checkpoints holds no {algo}_<steps>_steps.zip")
    val_objects = object_list(cfg, "val")
    if not val_objects:
        raise ValueError(f"{cfg_file} names no validation objects")
    config = task_config(cfg)
    roi_counts = cfg.get("task", {}).get("roi_counts") if config.task == "roi" else None
    env = make_env(val_objects, config, roi_counts, str(cfg.get("cell") or ""),
                   str(cfg.get("infeasible", "nearest")))
    episodes = int(episodes or cfg.get("eval", {}).get("episodes", 10))
    served = {**cfg, "eval": {**cfg.get("eval", {}), "action_mode": action_mode}}
    rows, best = [], None
    for steps, path in tqdm(zips, desc=f"validation ({action_mode})", unit="checkpoint",
                            disable=not progress):
        model = _load_checkpoint(ALGOS[algo], path, None, "cpu",
                                 "remove it (or put the whole file back) to validate the rest")
        row = {"timesteps": steps, **validation_summary(
            run_episodes(acting(model, action_mode), env, episodes, seed=10_000))}
        rows.append(row)
        score = validation_score(row)
        if best is None or score > best[0]:
            best = (score, steps, model)
    export_policy(best[2], best_dir, served)  # once, the best of all
    with out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return {"action_mode": action_mode, "episodes": episodes, "rows": rows,
            "best_timesteps": best[1], "csv": str(out), "best": str(best_dir)}


def export_policy(model, out_dir: Path, cfg: dict) -> Path:
    """Weights-only state dict + YAML with what rebuilds the network (see load_policy)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.save(model.policy.state_dict(), out_dir / "policy.pt")
    meta = {
        "algo": cfg.get("algo", "sac"),
        "observation_shape": list(model.observation_space.shape),
        "task": cfg.get("task", {}),
        "encoder": cfg.get("encoder", {}),
        "bf16": bool(cfg.get("bf16", False)),
        "net_arch": list(cfg.get("net_arch", [256, 256])),
        "share_features_extractor": bool(cfg.get("share_features_extractor", True)),
        "use_sde": bool(cfg.get(cfg.get("algo", "sac"), {}).get("use_sde", False)),
        "timesteps": int(model.num_timesteps),
    }
    if cfg.get("eval", {}).get("action_mode"):  # the serving mode validation chose it with
        meta["action_mode"] = str(cfg["eval"]["action_mode"])
    (out_dir / "policy.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    return out_dir / "policy.pt"


def train(cfg: dict, run_dir: str | Path, device: str = "auto", resume: bool = False,
          total_timesteps: int | None = None, progress: bool = True,
          overwrite: bool = False) -> Path:
    """Train per ``cfg`` into ``run_dir``; returns the exported final policy's path.

    A folder with results of an earlier run is refused unless ``resume`` (continue from its
    latest checkpoint, which must exist and load; its logs are continued) or ``overwrite``
    (remove that run's outputs, and only those). Every check, the objects, the environments
    and the model come before anything in the folder is written or removed."""
    validate_config(cfg, "(as given to train)")
    run = Path(run_dir)
    algo = cfg.get("algo", "sac")
    check_run_flags(run, resume, overwrite)
    earlier: list[Path] = []
    if resume:
        latest = _latest_checkpoint(run / "checkpoints")
        if latest is None:
            raise RunFolderError(f"no checkpoint to resume from in {run / 'checkpoints'}; "
                                 "drop --resume to start a new run")
        check_resumed_config(run, cfg)
    else:
        latest, earlier = None, run_outputs(run)
        if not overwrite:
            refuse_run_outputs(run, earlier)
    # everything that can fail comes before the folder is touched: a run that does not start
    # leaves an earlier run (even one --overwrite would replace) and its logs as they were
    _check_device(device)
    total = int(total_timesteps or cfg.get("total_timesteps", 10_000))
    seed = int(cfg.get("seed", 0))
    torch.set_num_threads(int(cfg.get("torch_threads", max(1, os.cpu_count() or 1))))
    config = task_config(cfg)
    train_objects, val_objects = object_list(cfg, "train"), object_list(cfg, "val")
    if not train_objects:
        raise ValueError("the config names no training objects (motors.train or meshes)")
    n_envs = int(cfg.get("n_envs", 1))
    roi_counts = cfg.get("task", {}).get("roi_counts") if config.task == "roi" else None
    cell, infeasible = str(cfg.get("cell") or ""), str(cfg.get("infeasible", "nearest"))
    fns = [make_env_fn(train_objects, config, seed + i, roi_counts, cell, infeasible)
           for i in range(n_envs)]
    vec = SubprocVecEnv(fns, start_method="forkserver") if n_envs > 1 else DummyVecEnv(fns)
    vec = VecMonitor(vec)  # its file once the folder is ready, below
    vec.seed(seed)
    checkpoints = run / "checkpoints"
    cls = ALGOS[algo]
    try:
        if latest is not None:
            model = _load_checkpoint(cls, latest, vec, device)
        else:
            model = cls("MlpPolicy", vec, policy_kwargs=policy_kwargs(cfg), seed=seed,
                        device=device, verbose=0, **_algo_kwargs(cfg, algo))
    except BaseException:
        vec.close()
        raise
    clear_run_outputs(run, earlier, overwrite=True)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    # a resumed run continues the episode log and progress.csv (SB3 starts both afresh)
    monitor = run / "monitor.monitor.csv"  # ResultsWriter's name for "monitor"
    vec.results_writer = ResultsWriter(str(run / "monitor"),
                                       header={"t_start": vec.t_start, "env_id": "None"},
                                       override_existing=latest is None or not monitor.is_file())
    if latest is not None:
        buffer = checkpoints / "replay_buffer.pkl"
        if algo == "sac" and buffer.exists():
            model.load_replay_buffer(buffer)
        print(f"resuming from {latest} at {model.num_timesteps} steps", flush=True)
    model.set_logger(Logger(str(run), [_ContinuedCSV(str(run / "progress.csv")),
                                       make_output_format("tensorboard", str(run))]))
    eval_cfg = cfg.get("eval", {})
    callbacks = [CheckpointCallback(int(cfg.get("checkpoint_every", 1000)) // n_envs or 1,
                                    str(checkpoints), name_prefix=algo)]
    if val_objects:
        callbacks.append(ValidationCallback(
            make_env(val_objects, config, roi_counts, cell, infeasible), run,
            int(eval_cfg.get("every", 1000)),
            int(eval_cfg.get("episodes", 10)), lambda m, d: export_policy(m, d, cfg),
            str(eval_cfg.get("action_mode", "mean"))))
    if progress:
        callbacks.append(ProgressCallback(total))
    if algo == "sac":
        callbacks += start_from_demonstrations(model, cfg, run, train_objects, config,
                                               resumed=latest is not None,
                                               val_objects=val_objects, progress=progress,
                                               roi_counts=roi_counts)
    start = time.time()
    try:
        model.learn(total_timesteps=max(0, total - model.num_timesteps),
                    callback=CallbackList(callbacks), reset_num_timesteps=latest is None)
    except KeyboardInterrupt:
        print("interrupted: saving a checkpoint to resume from", flush=True)
    finally:
        model.save(checkpoints / f"{algo}_{model.num_timesteps}_steps")
        if algo == "sac" and cfg.get("save_replay_buffer", True):
            model.save_replay_buffer(checkpoints / "replay_buffer.pkl")
        vec.close()
    out = export_policy(model, run / "final", cfg)
    (run / "training.json").write_text(json.dumps(
        {"timesteps": int(model.num_timesteps), "seconds": round(time.time() - start, 1),
         "algo": algo}, indent=2) + "\n")
    return out


def _check_device(device: str) -> None:
    """A torch device name (``cpu``, ``cuda``, ``cuda:1``, ``auto``) this machine has
    (SB3 runs ``cuda`` on the CPU where there is none), or a ValueError."""
    if device == "auto":
        return
    try:
        chosen = torch.device(device)
    except RuntimeError as exc:
        raise ValueError(f"--device {device!r} is not a torch device: {exc}") from None
    if (chosen.type == "cuda" and chosen.index is not None and torch.cuda.is_available()
            and chosen.index >= torch.cuda.device_count()):
        raise ValueError(f"--device {device!r}: this machine has "
                         f"{torch.cuda.device_count()} CUDA device(s)")


def _load_checkpoint(cls, path: Path, env, device: str,
                     advice: str = "remove it to resume from the one before"):
    """An SB3 checkpoint; one that does not load (cut short by a crash, of another
    algorithm) is a RunFolderError naming it and ``advice``, not a traceback. Running out
    of memory is no fault of the file and is raised as it is."""
    try:
        model = cls.load(path, env=env, device=device)
    except torch.OutOfMemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - SB3 fails on a bad zip in many ways: cut
        # short (AssertionError, BadZipFile, torch's RuntimeError), of another algorithm
        # (AttributeError 'ActorCriticPolicy' has no 'actor', TypeError 'use_sde' twice)
        raise RunFolderError(f"checkpoint {path} does not load ({type(exc).__name__}: {exc});"
                             f" {advice}") from None
    expected = cls.policy_aliases["MlpPolicy"]
    if not isinstance(model.policy, expected):  # SB3 rebuilds whatever policy the zip names
        raise RunFolderError(f"checkpoint {path} holds a {type(model.policy).__name__}, not "
                             f"the {cls.__name__} policy ({expected.__name__}) the run's config "
                             f"names; {advice}")
    return model


class _ContinuedCSV(CSVOutputFormat):
    """SB3's progress.csv writer, continuing a file that is there (a resumed run) instead
    of starting it afresh: its header's keys are kept and new rows go at its end."""

    def __init__(self, filename: str) -> None:
        if not Path(filename).is_file() or Path(filename).stat().st_size == 0:
            super().__init__(filename)
            return
        self.file = open(filename, "r+")  # noqa: SIM115 - SB3 closes it (close())
        header = self.file.readline().strip()
        self.keys = header.split(",") if header else []
        self.separator, self.quotechar = ",", '"'
        self.file.seek(0, os.SEEK_END)
        if self.file.tell() and not Path(filename).read_bytes().endswith(b"\n"):
            self.file.write("\n")  # a row cut short by a crash stays a row of its own


#: What a run writes into its folder (names or glob patterns): what ``overwrite`` removes,
#: and what makes a fresh run refuse the folder. Nothing else is touched.
RUN_OUTPUTS = ("config.yaml", "checkpoints", "final", "best", "eval.csv", "progress.csv",
               "monitor.monitor.csv", "monitor.csv", "training.json", "events.out.tfevents.*",
               "best_*", "validation_*.csv")  # the last two: viewplan validate's


def run_outputs(run: Path, patterns: tuple[str, ...] = RUN_OUTPUTS, sort: bool = True
                ) -> list[Path]:
    """The outputs of an earlier run present in ``run`` (empty for a new folder): what the
    glob ``patterns`` (a run kind's list of what it writes) find, sorted, or else in the
    order of ``patterns``."""
    if not run.is_dir():
        return []
    found = dict.fromkeys(p for pattern in patterns for p in sorted(run.glob(pattern)))
    return sorted(found) if sort else list(found)


def check_run_flags(run: Path, resume: bool, overwrite: bool) -> None:
    """What every run folder refuses before anything is read: a file for a folder, and
    resume with overwrite."""
    if run.exists() and not run.is_dir():
        raise RunFolderError(f"run folder {run} is a file")
    if resume and overwrite:
        raise RunFolderError("resume and overwrite exclude each other: --resume continues "
                             f"the run in {run}, --overwrite discards it")


#: Config keys a resumed run may change: how long and on how many threads it runs, and how
#: often it validates. Anything else would describe another model than the one loaded, or
#: (other eval keys) pick best/ among validations that measured different things.
RESUME_MAY_CHANGE = ("total_timesteps", "torch_threads", "eval.every")


def check_resumed_config(run: Path, cfg: dict,
                         may_change: tuple[str, ...] = RESUME_MAY_CHANGE,
                         normalise: Callable[[dict], dict] | None = None) -> None:
    """Refuse (RunFolderError) a resume whose config differs from the run's ``config.yaml``
    beyond ``may_change`` (both first through ``normalise``, e.g. over the defaults): the
    exported policy would describe the new config (another network, seed or task) over the
    old weights, and config.yaml would be lost. ``train`` and ``train_nbv`` both ask it."""
    saved_file = run / "config.yaml"
    if not saved_file.is_file():
        raise RunFolderError(
            f"run folder {run} holds checkpoints but no config.yaml: nothing says which "
            f"network, seed and task they are of. Put the run's config.yaml back, or start "
            f"a new run")
    saved = read_yaml(saved_file, "run config")
    as_saved = yaml.safe_load(yaml.safe_dump(cfg, sort_keys=False))
    if normalise is not None:
        saved, as_saved = normalise(saved), normalise(as_saved)
    differ = config_differences(saved, as_saved, may_change)
    if differ:
        raise RunFolderError(
            f"run folder {run} was trained with another config ({saved_file}); these keys "
            f"differ: {', '.join(differ)}. Only {', '.join(may_change)} may change on "
            f"--resume: resume with that config, or start a new run")


def config_differences(saved: dict, cfg: dict, may_change: tuple[str, ...]) -> list[str]:
    """The keys (``section.key`` inside a section: the configs' sections are flat) whose
    values differ between two configs, but for ``may_change`` (a key, or a whole section):
    what a resumed run (``train``, ``train_nbv``) must not change."""
    def flat(c: dict) -> dict:
        out = {}
        for key, value in c.items():
            if isinstance(value, dict):
                out.update({f"{key}.{k}": v for k, v in value.items()})
            else:
                out[key] = value
        return out

    a, b = flat(saved), flat(cfg)
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k)
                  and k not in may_change and k.split(".")[0] not in may_change)


def refuse_run_outputs(run: Path, found: list[Path], resumable: bool = True) -> None:
    """RunFolderError naming an earlier run's ``found`` outputs, if there are any."""
    if found:
        names = ", ".join(p.name for p in found)
        hint = "use --resume to continue or " if resumable else "use another folder or "
        raise RunFolderError(f"run folder {run} already holds results ({names}): {hint}"
                             "--overwrite to start afresh")


def clear_run_outputs(run: Path, found: list[Path], overwrite: bool,
                      resumable: bool = True) -> None:
    """A new run in a folder that holds an earlier one's ``found`` outputs: refused, or
    with ``overwrite`` those outputs removed (whatever else is there stays)."""
    if not overwrite:
        refuse_run_outputs(run, found, resumable)
    for path in found:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _latest_checkpoint(folder: Path) -> Path | None:
    """The SB3 zip with the most steps (``<algo>_<steps>_steps.zip``), if any."""
    zips = [(int(p.stem.split("_")[-2]), p) for p in folder.glob("*_steps.zip")
            if p.stem.count("_") >= 2 and p.stem.split("_")[-2].isdigit()]
    return max(zips)[1] if zips else None
