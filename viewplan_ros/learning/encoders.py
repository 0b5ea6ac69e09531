"""Point-cloud encoders shared by RL and SL: PointNet, the PCN encoder and PointNet++.

Inputs are (B, N, C) clouds (x, y, z and optional extra columns such as V2's d). Shared
per-point MLPs are ``nn.Linear`` layers over the last axis: on CPU that is faster than the
usual ``Conv1d`` over (B, C, N), and bf16 autocast speeds it up further. Sizes come from
configuration: ``PAPER_SIZES`` for a GPU, ``CPU_SIZES`` (the defaults) to train here.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn


def shared_mlp(sizes: list[int], batch_norm: bool = False, last_activation: bool = True
               ) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        last = i == len(sizes) - 2
        if not last or last_activation:
            if batch_norm:
                layers.append(PointBatchNorm(b))
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class PointBatchNorm(nn.Module):
    """BatchNorm over the channel axis of (..., C) tensors."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.norm = nn.BatchNorm1d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape
        return self.norm(x.reshape(-1, shape[-1])).reshape(shape)


class TNet(nn.Module):
    """PointNet's transform net: predicts a k x k matrix, initialised to identity."""

    def __init__(self, k: int, in_channels: int, mlp: tuple[int, ...], head: tuple[int, ...]
                 ) -> None:
        super().__init__()
        self.k = k
        self.point_mlp = shared_mlp([in_channels, *mlp])
        self.head = shared_mlp([mlp[-1], *head, k * k], last_activation=False)
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feature = self.point_mlp(x).max(dim=1).values
        eye = torch.eye(self.k, device=x.device, dtype=feature.dtype)
        return self.head(feature).view(-1, self.k, self.k) + eye


class PointNetEncoder(nn.Module):
    """PointNet: input T-Net (3 x 3 on xyz), shared MLP, feature T-Net, max-pool."""

    def __init__(self, in_channels: int = 4, mlp1: tuple[int, ...] = (64,),
                 mlp2: tuple[int, ...] = (128, 256), input_tnet: bool = True,
                 feature_tnet: bool = True, tnet_mlp: tuple[int, ...] = (64, 128),
                 tnet_head: tuple[int, ...] = (128,)) -> None:
        super().__init__()
        self.input_tnet = TNet(3, in_channels, tnet_mlp, tnet_head) if input_tnet else None
        self.mlp1 = shared_mlp([in_channels, *mlp1])
        self.feature_tnet = TNet(mlp1[-1], mlp1[-1], tnet_mlp, tnet_head) if feature_tnet else None
        self.mlp2 = shared_mlp([mlp1[-1], *mlp2])
        self.out_features = mlp2[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.input_tnet is not None:
            xyz = torch.bmm(x[..., :3], self.input_tnet(x))
            x = torch.cat([xyz, x[..., 3:]], dim=-1)
        h = self.mlp1(x)
        if self.feature_tnet is not None:
            h = torch.bmm(h, self.feature_tnet(h))
        return self.mlp2(h).max(dim=1).values


class PCNEncoder(nn.Module):
    """PCN encoder: MLP, max-pool, global feature concatenated to every point, MLP, max-pool."""

    def __init__(self, in_channels: int = 4, first: tuple[int, ...] = (128, 256),
                 second: tuple[int, ...] = (512, 1024)) -> None:
        super().__init__()
        self.first = shared_mlp([in_channels, *first[:-1]])
        self.first_out = nn.Linear(first[-2] if len(first) > 1 else in_channels, first[-1])
        self.second = shared_mlp([2 * first[-1], *second])
        self.out_features = second[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.first_out(self.first(x))
        glob = h.max(dim=1, keepdim=True).values.expand_as(h)
        return self.second(torch.cat([h, glob], dim=-1)).max(dim=1).values


def farthest_point_sampling(xyz: torch.Tensor, count: int) -> torch.Tensor:
    """(B, N, 3) -> (B, count) indices; deterministic start at point 0."""
    b, n, _ = xyz.shape
    count = min(count, n)
    idx = torch.zeros(b, count, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device)
    farthest = torch.zeros(b, dtype=torch.long, device=xyz.device)
    batch = torch.arange(b, device=xyz.device)
    for i in range(count):
        idx[:, i] = farthest
        centre = xyz[batch, farthest].unsqueeze(1)
        dist = torch.minimum(dist, ((xyz - centre) ** 2).sum(-1))
        farthest = dist.argmax(dim=1)
    return idx


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices (B, S, k) of up to k points within ``radius`` of each centre; short groups are
    padded with their nearest point, so every group is full."""
    d2 = torch.cdist(centres, xyz) ** 2  # (B, S, N)
    k = min(k, xyz.shape[1])
    near_d, near_i = d2.topk(k, dim=-1, largest=False)
    first = near_i[..., :1].expand_as(near_i)
    return torch.where(near_d <= radius * radius, near_i, first)


def _gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points (B, N, C), idx (B, ...) -> (B, ..., C)."""
    b = points.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


@dataclass
class SetAbstractionConfig:
    centres: int
    radius: float
    neighbours: int
    mlp: tuple[int, ...]


class SetAbstraction(nn.Module):
    """PointNet++ set abstraction: FPS centres, ball-query groups, mini-PointNet per group."""

    def __init__(self, config: SetAbstractionConfig, in_features: int) -> None:
        super().__init__()
        self.config = config
        self.mlp = shared_mlp([3 + in_features, *config.mlp])

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        cfg = self.config
        centres = _gather(xyz, farthest_point_sampling(xyz.detach(), cfg.centres))
        groups = ball_query(xyz.detach(), centres.detach(), cfg.radius, cfg.neighbours)
        local = _gather(xyz, groups) - centres.unsqueeze(2)  # (B, S, k, 3) relative
        if features is not None:
            local = torch.cat([local, _gather(features, groups)], dim=-1)
        return centres, self.mlp(local).max(dim=2).values


class PointNet2Encoder(nn.Module):
    """PointNet++ (single-scale grouping): set abstractions, then a global PointNet."""

    def __init__(self, in_channels: int = 4, levels: list[SetAbstractionConfig] | None = None,
                 global_mlp: tuple[int, ...] = (256,)) -> None:
        super().__init__()
        levels = levels or [SetAbstractionConfig(128, 0.04, 16, (32, 64)),
                            SetAbstractionConfig(32, 0.08, 16, (64, 128))]
        extra = in_channels - 3
        self.levels = nn.ModuleList()
        features = extra
        for level in levels:
            self.levels.append(SetAbstraction(level, features))
            features = level.mlp[-1]
        self.global_mlp = shared_mlp([3 + features, *global_mlp])
        self.out_features = global_mlp[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        xyz, features = x[..., :3].contiguous(), (x[..., 3:] if x.shape[-1] > 3 else None)
        for level in self.levels:
            xyz, features = level(xyz, features)
        return self.global_mlp(torch.cat([xyz, features], dim=-1)).max(dim=1).values


@dataclass
class EncoderConfig:
    """Which encoder and its sizes; ``kwargs`` go to the encoder's constructor."""

    name: str = "pointnet"
    kwargs: dict = field(default_factory=dict)


ENCODERS = {"pointnet": PointNetEncoder, "pcn": PCNEncoder, "pointnet2": PointNet2Encoder}

#: Sizes of the paper (GPU) and the small defaults that make CPU training feasible here.
PAPER_SIZES = {
    "pointnet": {"mlp1": (64, 64), "mlp2": (64, 128, 1024), "tnet_mlp": (64, 128, 1024),
                 "tnet_head": (512, 256)},
    "pcn": {"first": (128, 256), "second": (512, 1024)},
    "pointnet2": {"levels": [SetAbstractionConfig(512, 0.02, 32, (64, 64, 128)),
                             SetAbstractionConfig(128, 0.04, 64, (128, 128, 256))],
                  "global_mlp": (256, 512, 1024)},
}
CPU_SIZES = {
    "pointnet": {"mlp1": (64,), "mlp2": (128, 256), "tnet_mlp": (64, 128), "tnet_head": (128,)},
    "pcn": {"first": (64, 128), "second": (128, 256)},
    "pointnet2": {"levels": [SetAbstractionConfig(128, 0.04, 16, (32, 64)),
                             SetAbstractionConfig(32, 0.08, 16, (64, 128))],
                  "global_mlp": (256,)},
}


def build_encoder(name: str, in_channels: int, sizes: str | dict = "cpu") -> nn.Module:
    """Encoder by name with ``sizes`` = "cpu", "paper" or explicit constructor kwargs."""
    if name not in ENCODERS:
        raise ValueError(f"unknown encoder {name!r}; choose one of {sorted(ENCODERS)}")
    if isinstance(sizes, str):
        table = {"cpu": CPU_SIZES, "paper": PAPER_SIZES}.get(sizes)
        if table is None:
            raise ValueError(f"unknown encoder sizes {sizes!r}; use 'cpu', 'paper' or a dict")
        kwargs = dict(table[name])
    else:
        kwargs = dict(sizes)
    if name == "pointnet2" and kwargs.get("levels") and isinstance(kwargs["levels"][0], dict):
        kwargs["levels"] = [SetAbstractionConfig(**level) for level in kwargs["levels"]]
    for key, value in kwargs.items():
        if isinstance(value, list) and key != "levels":
            kwargs[key] = tuple(value)
    return ENCODERS[name](in_channels=in_channels, **kwargs)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
