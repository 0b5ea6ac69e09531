algo: sac
seed: 0
task:
  task: coverage
  state: v2
  state_points: 256
  gt_points: 8192
motors:
  set_seed: 0
  train: 16
  val: 4
meshes: []
n_envs: 2
total_timesteps: 5000
torch_threads: 1
encoder:
  name: pointnet
  sizes:
    mlp1:
    - 32
    mlp2:
    - 64
    - 128
    tnet_mlp:
    - 32
    - 64
    tnet_head:
    - 64
  unseen_summary: true
bf16: true
net_arch:
- 256
- 256
share_features_extractor: false
checkpoint_every: 1000
save_replay_buffer: true
eval:
  every: 1000
  episodes: 16
sac:
  learning_rate: linear_7.3e-4
  buffer_size: 20000
  batch_size: 64
  tau: 0.01
  gamma: 0.9
  learning_starts: 1000
  use_sde: false
  ent_coef: auto_0.1
  train_freq: 1
  gradient_steps: 1
parts:
  set_seed: 0
  train: 48
  val: 4
augment:
  copies: 1
  max_tilt_deg: 5.0
  scale_range:
  - 0.85
  - 1.15
  resting_poses: true
demonstrations:
  enabled: true
  episodes_per_object: 4
  epsilon: 0.2
  counterfactuals: 8
  objects: 0
  directions: 128
  range_fractions:
  - 0.1
  - 0.35
  - 0.6
  - 0.85
  cache_dir: ''
  bc_epochs: 30
  bc_batch_size: 64
  bc_learning_rate: 0.001
  bc_nll_weight: 0.05
  critic_steps: 1000
  keep_in_buffer: true
  bc_online_steps: 2500
  bc_online_weight: 1.0
  learning_starts: 0
