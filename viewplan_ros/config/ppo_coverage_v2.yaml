# PPO with the public code's settings on the CPU-sized network.
base: sac_coverage_v2.yaml
algo: ppo
save_replay_buffer: false
ppo:
  learning_rate: linear_2.5e-4
  n_steps: 512
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: linear_0.2
  ent_coef: 0.001
