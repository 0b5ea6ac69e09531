seed: 0
torch_threads: 2
state_points: 512
motors:
  set_seed: 0
  train: 16
  val: 8
parts:
  set_seed: 0
  train: 24
  val: 8
augment:
  copies: 1
  max_tilt_deg: 5.0
  scale_range:
  - 0.85
  - 1.15
  resting_poses: true
candidates:
  directions: 128
  range_fractions:
  - 0.1
  - 0.35
  - 0.6
  - 0.85
labels:
  sensor_scale: 1.0
  gt_points: 8192
  cache_dir: ''
  target_coverage: 90.0
  max_views: 10
geometry:
  gammas:
  - 1.5
  - 3.0
  zbuffer_width: 128
  surfel_radius: 0.7
  depth_tolerance: 1.5
  surface_gate: true
  surface_feature: true
  evidence_deg: 35.0
net:
  encoder: pointnet
  sizes: cpu
  head:
  - 64
  - 32
  visibility:
  - 32
  - 16
  residual: true
  xyz_scale: 10.0
dagger:
  rounds: 4
  beta:
  - 1.0
  - 0.5
  - 0.25
  - 0.0
  episodes_per_object: 4
  subsets: 2
  val_subsets: 3
  random_action: 0.1
train:
  epochs: 8
  subsets_per_batch: 4
  states_per_subset: 8
  learning_rate: 0.001
  weight_decay: 0.0001
  visibility_weight: 1.0
  mse_weight: 1.0
  listwise_weight: 1.0
  temperature: 0.1
