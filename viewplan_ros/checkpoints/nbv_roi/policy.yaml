kind: nbv
task: coverage
state_points: 512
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
geometry:
  gammas:
  - 1.5
  - 3.0
  zbuffer_width: 128
  surfel_radius: 0.7
  depth_tolerance: 1.5
  surface_gate: true
  evidence_deg: 60.0
  serve_points: 2048
  pair_features:
  - hpr_low
  - hpr_high
  - zbuffer_front
  - zbuffer_depth
  - incidence
  - range_position
  - image_edge
  - openness
candidates:
  directions: 128
  range_fractions:
  - 0.1
  - 0.35
  - 0.6
  - 0.85
  offset_deg: 0.0
  max_radius: 1.0
training:
  rounds: 4
  best_round: 3
  states: 1853
  train_objects: 40
  label_sensor:
    width: 430
    height: 300
    scale: 1.0
  label_gt_points: 8192
  parameters: 645963
  seconds: 567.3
