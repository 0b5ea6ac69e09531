"""``viewplan bench learn``: environment steps/s (one process and vectorised) and SAC
training steps/s per encoder, on this machine (figures, not a timed test)."""
from __future__ import annotations

import time

import numpy as np
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from ..core.coverage import CoverageConfig
from ..core.inspection import TaskConfig
from .envs import InspectionEnv
from .extractors import PointCloudExtractor
from .objects import motor_split
from .training import make_env_fn


def _env_steps_per_second(vec, steps: int) -> float:
    vec.reset()
    start = time.perf_counter()
    for _ in range(steps):
        vec.step(np.stack([vec.action_space.sample() for _ in range(vec.num_envs)]))
    return steps * vec.num_envs / (time.perf_counter() - start)


def bench_learning(state_points: int = 512, env_steps: int = 100, train_steps: int = 30,
                   encoders: tuple[str, ...] = ("pointnet", "pcn", "pointnet2")) -> dict:
    # One motor: each process builds a motor's scanner and ground truth once (about 1 s), and
    # with several motors that build, not the stepping, would dominate a short timing.
    objects = motor_split("train", 1)
    config = TaskConfig(state_points=state_points, coverage=CoverageConfig(gt_points=8192))
    InspectionEnv(objects, config).reset(seed=0)
    single = DummyVecEnv([make_env_fn(objects, config, 0)])
    result = {"state_points": state_points,
              "env_steps_per_s_1_process": round(_env_steps_per_second(single, env_steps), 1)}
    vec = SubprocVecEnv([make_env_fn(objects, config, i) for i in range(2)],
                        start_method="forkserver")
    _env_steps_per_second(vec, 5)  # warm the workers' caches
    result["env_steps_per_s_2_processes"] = round(_env_steps_per_second(vec, env_steps), 1)
    training = {}
    for name in encoders:
        for bf16 in (False, True):
            model = SAC("MlpPolicy", single, buffer_size=2000, batch_size=64, learning_starts=0,
                        policy_kwargs={"features_extractor_class": PointCloudExtractor,
                                       "features_extractor_kwargs": {"encoder": name,
                                                                     "bf16": bf16},
                                       "share_features_extractor": True}, verbose=0)
            model.learn(5)
            start = time.perf_counter()
            model.learn(train_steps, reset_num_timesteps=False)
            key = f"{name}{'_bf16' if bf16 else ''}"
            training[key] = round(train_steps / (time.perf_counter() - start), 2)
    result["sac_train_steps_per_s"] = training
    vec.close()
    return result
