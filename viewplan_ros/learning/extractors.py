"""Stable-Baselines3 feature extractors over the point-cloud encoders."""
from __future__ import annotations

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from .encoders import build_encoder


class PointCloudExtractor(BaseFeaturesExtractor):
    """(B, N, C) observation -> global feature of the configured encoder.

    ``bf16`` runs the encoder under CPU bfloat16 autocast (per-point Linear layers gain the
    most); features come back as float32 for the SB3 heads.
    """

    def __init__(self, observation_space: gym.spaces.Box, encoder: str = "pointnet",
                 sizes: str | dict = "cpu", bf16: bool = False) -> None:
        net = build_encoder(encoder, observation_space.shape[-1], sizes)
        super().__init__(observation_space, features_dim=net.out_features)
        self.encoder = net
        self.bf16 = bf16

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        if self.bf16 and observations.device.type == "cpu":
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return self.encoder(observations).float()
        return self.encoder(observations)
