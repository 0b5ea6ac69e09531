# The paper's and the public code's SAC settings with paper-size encoders: for a GPU
# (viewplan train --config sac_coverage_paper.yaml --device cuda). On 2 CPU cores this runs
# at well under 1 step/s.
base: sac_coverage_v2.yaml
task: {task: coverage, state: v2, state_points: 2048, gt_points: 8192}
motors: {set_seed: 0, train: 70, val: 15}
total_timesteps: 75000            # paper
encoder: {name: pcn, sizes: paper, unseen_summary: false}   # as the paper
bf16: false
sac:
  learning_rate: linear_7.3e-4    # public code (paper: 7.8e-5)
  buffer_size: 300000             # public code
  batch_size: 256
  tau: 0.01
  gamma: 0.9
  learning_starts: 10000
  use_sde: true                   # public code
  ent_coef: auto_0.1
  optimize_memory_usage: true
