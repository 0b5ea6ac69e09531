algo: sac
seed: 0
task:
  task: coverage
  state: v2
  state_points: 256
  gt_points: 8192
motors:
  set_seed: 0
  train: 70
  val: 5
meshes: []
n_envs: 2
total_timesteps: 16000
torch_threads: 2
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
  episodes: 15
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
