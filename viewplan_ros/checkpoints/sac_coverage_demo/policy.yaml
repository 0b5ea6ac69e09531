algo: sac
observation_shape:
- 256
- 4
task:
  task: coverage
  state: v2
  state_points: 256
  gt_points: 8192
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
use_sde: false
timesteps: 5000
action_mode: critic
critic_draws: 64  # chosen on validation (README, Critic draws)
