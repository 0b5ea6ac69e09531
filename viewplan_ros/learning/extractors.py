"""Stable-Baselines3 feature extractors over the point-cloud encoders."""
from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from .encoders import build_encoder


class PointCloudExtractor(BaseFeaturesExtractor):
    """(B, N, C) observation -> global feature of the configured encoder.

    ``xyz_scale`` brings coordinates (objects of about 0.2 m) to unit size, the scale of the
    d column, so the first layers see both. ``bf16`` runs the encoder under CPU bfloat16
    autocast (per-point Linear layers gain the most); features come back as float32.

    ``unseen_summary`` (V2 states only) appends where the work is left: the centroid of the
    unseen points (d = -1), its direction from the object centre, the centroid of the seen
    points and the unseen fraction. These are exact functions of the state, but a small
    max-pooling encoder trained for a few thousand SAC steps does not find them itself: its
    mean action stays the same whatever the state (see README, "Shipped policies").
    """

    #: features the unseen summary adds.
    SUMMARY_DIM = 10

    def __init__(self, observation_space: gym.spaces.Box, encoder: str = "pointnet",
                 sizes: str | dict = "cpu", bf16: bool = False, xyz_scale: float = 10.0,
                 unseen_summary: bool = False) -> None:
        channels = observation_space.shape[-1]
        if unseen_summary and channels < 4:
            raise ValueError("unseen_summary needs a state with a d column (V2), "
                             f"got {channels} channels")
        net = build_encoder(encoder, channels, sizes)
        super().__init__(observation_space, features_dim=net.out_features + (
            self.SUMMARY_DIM if unseen_summary else 0))
        self.encoder = net
        self.unseen_summary = unseen_summary
        self.bf16 = bf16
        scale = torch.ones(observation_space.shape[-1])
        scale[:3] = xyz_scale
        self.register_buffer("scale", scale, persistent=False)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        observations = observations * self.scale
        if self.bf16 and observations.device.type == "cpu":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                features = self.encoder(observations).float()
        else:
            features = self.encoder(observations)
        if not self.unseen_summary:
            return features
        return torch.cat([features, summarise_unseen(observations)], dim=1)


def summarise_unseen(observations: torch.Tensor) -> torch.Tensor:
    """(B, N, >=4) V2 states -> (B, 10): unseen centroid, its unit direction, seen centroid,
    unseen fraction. Empty sets give zeros rather than NaN."""
    xyz, d = observations[..., :3], observations[..., 3]
    unseen = (d < -0.5).to(xyz.dtype).unsqueeze(-1)
    seen = (d > 0.5).to(xyz.dtype).unsqueeze(-1)
    unseen_count = unseen.sum(dim=1)
    unseen_centroid = (xyz * unseen).sum(dim=1) / unseen_count.clamp(min=1.0)
    seen_centroid = (xyz * seen).sum(dim=1) / seen.sum(dim=1).clamp(min=1.0)
    direction = unseen_centroid / unseen_centroid.norm(dim=1, keepdim=True).clamp(min=1e-6)
    fraction = unseen_count / observations.shape[1]
    return torch.cat([unseen_centroid, direction, seen_centroid, fraction], dim=1)
