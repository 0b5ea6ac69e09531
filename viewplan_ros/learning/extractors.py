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
    """

    def __init__(self, observation_space: gym.spaces.Box, encoder: str = "pointnet",
                 sizes: str | dict = "cpu", bf16: bool = False, xyz_scale: float = 10.0) -> None:
        net = build_encoder(encoder, observation_space.shape[-1], sizes)
        super().__init__(observation_space, features_dim=net.out_features)
        self.encoder = net
        self.bf16 = bf16
        scale = torch.ones(observation_space.shape[-1])
        scale[:3] = xyz_scale
        self.register_buffer("scale", scale, persistent=False)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        observations = observations * self.scale
        if self.bf16 and observations.device.type == "cpu":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return self.encoder(observations).float()
        return self.encoder(observations)
