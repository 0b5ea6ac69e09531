# CPU default: SAC on the overall inspection with the V2 state, sized to train here (about
# 8 steps/s on 2 cores with 256 state points). Paper and public-code settings: sac_coverage_paper.yaml.
algo: sac
seed: 0
task: {task: coverage, state: v2, state_points: 256, gt_points: 8192}
motors: {set_seed: 0, train: 70, val: 5}
meshes: []
n_envs: 2
total_timesteps: 16000   # the shipped policy: best on validation, at 11000 steps
torch_threads: 2
encoder:
  name: pointnet
  sizes: {mlp1: [32], mlp2: [64, 128], tnet_mlp: [32, 64], tnet_head: [64]}
  unseen_summary: true   # + centroid/direction of the unseen points: without it the actor's
                         # mean action came out the same for every state (sac_coverage_v2_plain)
bf16: true
net_arch: [256, 256]
share_features_extractor: false   # shared: only the actor loss trains the encoder, and the
                                  # deterministic policy came out state-independent
checkpoint_every: 1000
save_replay_buffer: true
eval: {every: 1000, episodes: 15}
sac:
  learning_rate: linear_7.3e-4   # public code: linear 7.3e-4 -> 0
  buffer_size: 20000
  batch_size: 64
  tau: 0.01
  gamma: 0.9
  learning_starts: 1000
  use_sde: false        # public code: gSDE; with SB3's log_std_init = -3 it barely explores
  ent_coef: auto_0.1
  train_freq: 1
  gradient_steps: 1
