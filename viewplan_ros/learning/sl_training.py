"""Supervised pose regression (SPEC §6): encoder + MLP head with tanh -> 5 pose parameters.

Huber loss, Adam, learning rate 1e-3 decaying linearly to 0, batch 32, a validation split,
optional early stopping. A run folder holds ``model.pt`` (weights-only state dict of the
best validation epoch), ``model.yaml`` (how to rebuild it), ``log.csv`` and ``metrics.json``.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from torch import nn
from tqdm import tqdm

from ..core.poses import five_parameter_pose, position_error, rotation_error
from ..core.values import LAYER_WIDTHS, Flag, Number, Whole, value_problems
from .encoders import build_encoder, count_parameters
from .sl_dataset import LABEL_BOX, dataset_shards, load_dataset

#: Every key an SL config may set (plus ``data``, the dataset folder, read by the command).
DEFAULTS = {"phi_encoding": "sincos", "points": 0, "bf16": False, "epochs": 12,
            "batch_size": 32, "learning_rate": 1e-3, "val_fraction": 0.1, "patience": 0,
            "seed": 0, "sizes": "cpu", "head": [256, 128], "huber_delta": 1.0,
            "torch_threads": 2}
SL_CONFIG_KEYS = frozenset(DEFAULTS) | {"data"}
#: The kinds of those values (``batch_size: 0`` and ``val_fraction: 1.5`` ended in a
#: ZeroDivisionError, ``epochs: -1`` in a missing model.pt.part).
SL_VALUES = {"points": Whole(0), "bf16": Flag(), "epochs": Whole(1), "batch_size": Whole(1),
             "learning_rate": Number(0.0, above=True), "patience": Whole(0), "seed": Whole(0),
             "val_fraction": Number(0.0, 1.0, above=True, below=True),
             "head": LAYER_WIDTHS,
             "huber_delta": Number(0.0, above=True), "torch_threads": Whole(1)}
PHI_ENCODINGS = ("sincos", "linear")


def check_sl_config(cfg: dict, source: str | Path = "(as given to train_sl)") -> None:
    """Refuse keys train_sl does not read (a typo would silently train with the default)
    and values of the wrong kind, naming them."""
    from .training import ConfigError, unknown_key_problems

    problems = unknown_key_problems(cfg, SL_CONFIG_KEYS) + value_problems(cfg, SL_VALUES)
    if cfg.get("phi_encoding", PHI_ENCODINGS[0]) not in PHI_ENCODINGS:
        problems.append(f"phi_encoding must be one of {PHI_ENCODINGS}, got "
                        f"{cfg['phi_encoding']!r}")
    if problems:
        raise ConfigError(f"SL config {source}: " + "; ".join(problems))


def load_sl_config(path: str | Path) -> dict:
    """An SL config (a file, or a name in the shipped config folder), checked: broken YAML
    and unknown keys are errors naming the file."""
    from .training import load_checked_config

    return load_checked_config(path, "SL config", check_sl_config)


def encode_labels(unit: np.ndarray, phi_encoding: str) -> np.ndarray:
    """Network targets from [-1, 1]^5 labels. ``sincos`` replaces the azimuth by (cos φ, sin φ):
    the linear label jumps from -1 to 1 where φ wraps at 0 = 2π, so a regression to the
    mean there points the camera at the opposite side of the object."""
    if phi_encoding == "linear":
        return unit
    phi = (unit[:, :1] + 1.0) * np.pi
    return np.concatenate([np.cos(phi), np.sin(phi), unit[:, 1:]], axis=1).astype(np.float32)


def decode_outputs(out: np.ndarray, phi_encoding: str) -> np.ndarray:
    """Network outputs back to [-1, 1]^5 labels."""
    if phi_encoding == "linear":
        return out
    phi = np.mod(np.arctan2(out[:, 1:2], out[:, :1]), 2 * np.pi)
    return np.concatenate([phi / np.pi - 1.0, out[:, 2:]], axis=1).astype(np.float32)


class PoseRegressor(nn.Module):
    """Cloud (B, N, 4) -> pose outputs in [-1, 1] (5, or 6 with the sin/cos azimuth); xyz
    scaled to unit size first."""

    def __init__(self, encoder: str, sizes="cpu", head=(256, 128), in_channels: int = 4,
                 xyz_scale: float = 10.0, phi_encoding: str = "sincos") -> None:
        super().__init__()
        if phi_encoding not in ("sincos", "linear"):
            raise ValueError(f"phi_encoding must be 'sincos' or 'linear', got {phi_encoding!r}")
        self.phi_encoding = phi_encoding
        scale = torch.ones(in_channels)
        scale[:3] = xyz_scale
        self.register_buffer("scale", scale, persistent=False)
        self.encoder = build_encoder(encoder, in_channels, sizes)
        layers, width = [], self.encoder.out_features
        for h in head:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers += [nn.Linear(width, 6 if phi_encoding == "sincos" else 5), nn.Tanh()]
        self.head = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(x * self.scale))


def pose_errors(pred_unit: np.ndarray, true_unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample e_t [m] and e_ξ [rad] between predicted and true 5-parameter poses."""
    e_t, e_r = [], []
    for p, t in zip(label_params(pred_unit), label_params(true_unit)):
        a, b = five_parameter_pose(*p), five_parameter_pose(*t)
        e_t.append(position_error(a, b))
        e_r.append(rotation_error(a, b))
    return np.array(e_t), np.array(e_r)


def label_params(unit: np.ndarray) -> np.ndarray:
    return np.stack([LABEL_BOX.to_params(u) for u in np.atleast_2d(unit)])


#: What an SL run writes into its folder: a folder holding any of them is refused unless
#: ``overwrite`` (which removes those, and only those, first).
SL_OUTPUTS = ("model.pt", "model.yaml", "log.csv", "metrics.json", "model.pt.part")


def sl_outputs(run: Path) -> list[Path]:
    """The outputs of an earlier SL run present in ``run`` (empty for a new folder), the
    model first."""
    from .training import run_outputs

    return run_outputs(run, SL_OUTPUTS, sort=False)


def train_sl(data_dir: str | Path, encoder: str, run_dir: str | Path, config: dict | None = None,
             progress: bool = True, overwrite: bool = False) -> dict:
    """Train one regressor; returns the metrics (also written to metrics.json). A folder
    with an earlier run's model is refused unless ``overwrite``; the weights are written
    as ``model.pt.part`` while training and renamed once model.yaml can describe them."""
    from .training import check_run_flags, clear_run_outputs, refuse_run_outputs

    check_sl_config(config or {})
    cfg = {**DEFAULTS, **(config or {})}
    run = Path(run_dir)
    check_run_flags(run, False, overwrite)
    dataset_shards(data_dir)  # a missing dataset is said before a refusal or the reading
    found = sl_outputs(run)
    if not overwrite:
        refuse_run_outputs(run, found, resumable=False)
    data = load_dataset(data_dir)  # read before an earlier run's files are removed
    if int(cfg["points"]) > data["clouds"].shape[1]:
        raise ValueError(f"SL config points: {cfg['points']} asked, but the clouds of "
                         f"{data_dir} hold {data['clouds'].shape[1]} points")
    clear_run_outputs(run, found, overwrite=True)
    torch.manual_seed(int(cfg["seed"]))
    torch.set_num_threads(int(cfg["torch_threads"]))
    run.mkdir(parents=True, exist_ok=True)
    x = torch.from_numpy(data["clouds"])
    y = torch.from_numpy(encode_labels(data["labels"], cfg["phi_encoding"]))
    rng = np.random.default_rng(int(cfg["seed"]))
    if 0 < int(cfg["points"]) < x.shape[1]:  # a random subset of each cloud: unbiased, faster
        x = x[:, np.sort(rng.permutation(x.shape[1])[:int(cfg["points"])])]
    perm = rng.permutation(len(x))
    n_val = max(1, int(len(x) * float(cfg["val_fraction"])))
    val_idx, train_idx = perm[:n_val], perm[n_val:]
    model = PoseRegressor(encoder, cfg["sizes"], tuple(cfg["head"]),
                          phi_encoding=cfg["phi_encoding"])
    optimiser = torch.optim.Adam(model.parameters(), lr=float(cfg["learning_rate"]))
    batches = int(np.ceil(len(train_idx) / int(cfg["batch_size"])))
    total = batches * int(cfg["epochs"])
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda s: max(0.0, 1 - s / total))
    loss_fn = nn.HuberLoss(delta=float(cfg["huber_delta"]))
    best, best_epoch, stale = float("inf"), -1, 0
    start = time.perf_counter()
    log = (run / "log.csv").open("w", newline="")
    writer = csv.writer(log)
    writer.writerow(["epoch", "train_loss", "val_loss", "seconds"])
    bar = tqdm(total=total, desc=f"train-sl {encoder}", unit="batch", disable=not progress)
    for epoch in range(int(cfg["epochs"])):
        model.train()
        order = rng.permutation(train_idx)
        losses = []
        for b in range(batches):
            idx = order[b * int(cfg["batch_size"]):(b + 1) * int(cfg["batch_size"])]
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bool(cfg["bf16"])):
                out = model(x[idx])
            loss = loss_fn(out.float(), y[idx])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            scheduler.step()
            losses.append(loss.item())
            bar.update(1)
        val_loss = _evaluate_loss(model, x[val_idx], y[val_idx], loss_fn)
        writer.writerow([epoch, np.mean(losses), val_loss, round(time.perf_counter() - start, 1)])
        log.flush()
        bar.set_postfix(train=f"{np.mean(losses):.4f}", val=f"{val_loss:.4f}")
        if val_loss < best:
            best, best_epoch, stale = val_loss, epoch, 0
            torch.save(model.state_dict(), run / "model.pt.part")
        else:
            stale += 1
            if int(cfg["patience"]) and stale >= int(cfg["patience"]):
                break
    bar.close()
    log.close()
    seconds = time.perf_counter() - start
    model.load_state_dict(torch.load(run / "model.pt.part", weights_only=True))
    pred = predict(model, x[val_idx])
    e_t, e_r = pose_errors(pred, data["labels"][val_idx])
    meta = {"encoder": encoder, "sizes": cfg["sizes"], "head": list(cfg["head"]),
            "in_channels": 4, "state_points": int(x.shape[1]),
            "phi_encoding": cfg["phi_encoding"]}
    (run / "model.pt.part").replace(run / "model.pt")
    (run / "model.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    metrics = {"encoder": encoder, "parameters": count_parameters(model),
               "train_seconds": round(seconds, 1), "best_epoch": best_epoch,
               "val_loss": round(best, 5), "val_samples": int(n_val),
               "val_position_error_m": round(float(e_t.mean()), 4),
               "val_rotation_error_rad": round(float(e_r.mean()), 4)}
    (run / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    return metrics


def _evaluate_loss(model: nn.Module, x: torch.Tensor, y: torch.Tensor, loss_fn) -> float:
    return float(loss_fn(torch.from_numpy(raw_outputs(model, x)), y))


def raw_outputs(model: nn.Module, x: torch.Tensor, batch: int = 64) -> np.ndarray:
    model.eval()
    with torch.no_grad():
        return torch.cat([model(x[i:i + batch]) for i in range(0, len(x), batch)]).numpy()


def predict(model: "PoseRegressor", x: torch.Tensor, batch: int = 64) -> np.ndarray:
    """[-1, 1]^5 pose labels predicted for clouds (B, N, 4)."""
    return decode_outputs(raw_outputs(model, x, batch), model.phi_encoding)


def load_regressor(path: str | Path) -> tuple[PoseRegressor, dict]:
    """Weights-only load; a missing, corrupt or mismatched file is a CheckpointError (which
    the planner reports) rather than a KeyError or TypeError that would stop it."""
    from .policy_io import CheckpointError

    file = Path(path)
    if file.is_dir():
        file = file / "model.pt"
    meta_file = file.with_suffix(".yaml")
    if not file.is_file() or not meta_file.is_file():
        raise CheckpointError(f"SL checkpoint not found: {file} (+ {meta_file.name})")
    meta = _read_model_yaml(meta_file, CheckpointError)
    try:
        model = PoseRegressor(meta["encoder"], meta.get("sizes", "cpu"), tuple(meta["head"]),
                              int(meta.get("in_channels", 4)),
                              phi_encoding=meta.get("phi_encoding", "linear"))
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"SL checkpoint description {meta_file} does not describe a "
                              f"regressor: {exc}") from exc
    try:
        model.load_state_dict(torch.load(file, map_location="cpu", weights_only=True))
    except Exception as exc:
        raise CheckpointError(f"SL checkpoint {file} is corrupt or does not match "
                              f"{meta_file.name}: {str(exc).splitlines()[0]}") from exc
    model.eval()
    return model, meta


def _read_model_yaml(meta_file: Path, error: type[Exception]) -> dict:
    """``model.yaml`` as a mapping holding ``encoder`` and ``head``, or ``error`` naming the
    file and what is wrong with it."""
    try:
        meta = yaml.safe_load(meta_file.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"SL checkpoint description {meta_file}{where} is unreadable: "
                    f"{problem}") from None
    if not isinstance(meta, dict):
        raise error(f"SL checkpoint description {meta_file} is not a mapping "
                    f"(got {type(meta).__name__})")
    missing = [key for key in ("encoder", "head") if key not in meta]
    if missing:
        raise error(f"SL checkpoint description {meta_file} lacks {', '.join(missing)}")
    return meta
