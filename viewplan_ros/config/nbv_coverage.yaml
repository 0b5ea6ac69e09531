# View-gain policy `nbv` (coverage task): a learned visibility model over (slot, state point)
# pairs plus a PointNet head scores the 512 candidate slots; DAgger on the cache oracle. Its
# pairs' inputs include the visibility on a surface of the whole 2,048-point state (README:
# Surface input). `viewplan train-nbv --config nbv_coverage.yaml` (10.5 min on 2 cores, plus
# about 20 min building the 56 full-resolution visibility caches the first time).
seed: 0
torch_threads: 2
state_points: 512                 # m of the state the network sees (larger states subsampled)
motors: {set_seed: 0, train: 16, val: 8}
parts: {set_seed: 0, train: 24, val: 8}   # parts are where the geometric estimate errs most
augment:                          # training objects only: one augmented copy of each
  copies: 1
  max_tilt_deg: 5.0
  scale_range: [0.85, 1.15]
  resting_poses: true
candidates:                       # the coverage task's CandidateSpec: the 512 output slots
  directions: 128
  range_fractions: [0.1, 0.35, 0.6, 0.85]
labels:                           # the caches the labels come from
  sensor_scale: 1.0               # full resolution: the seen rule of evaluation (0.5 and 4096
  gt_points: 8192                 # points mislead: grazing views count less than they do)
  cache_dir: ""                   # empty: the default cache folder (shared with greedy)
  target_coverage: 90.0
  max_views: 10
geometry:                         # per (slot, state point) features, mesh-free
  gammas: [1.5, 3.0]              # hidden point removal exponents (low, high)
  zbuffer_width: 128              # surfel z-buffer resolution (pixels across)
  surfel_radius: 0.7              # in mean neighbour distances of the state points
  depth_tolerance: 1.5            # "in front" if at most this far behind the z-buffer
  surface_gate: true              # serving: gate by a surface of the whole state (README:
                                  # Surface gate); training and its validation never gate
  surface_feature: true           # that surface's visibility as the pairs' 9th input, in
                                  # training and serving (README: Surface input)
  evidence_deg: 35.0              # serving: slots near a view taken lose what it missed
                                  # (README: Evidence of the views taken; 0: off)
net:
  encoder: pointnet               # build_encoder name (pointnet, pcn, pointnet2) of the head
  sizes: cpu
  head: [64, 32]                  # per-slot correction MLP (last layer starts at zero)
  visibility: [32, 16]            # per-pair visibility MLP
  residual: true
  xyz_scale: 10.0
dagger:
  rounds: 4
  beta: [1.0, 0.5, 0.25, 0.0]     # oracle probability per round (round 0: oracle only)
  episodes_per_object: 4
  subsets: 2                      # state point subsets per training object (geometry cached)
  val_subsets: 3
  random_action: 0.1              # share of non-oracle actions drawn at random (exploration)
train:
  epochs: 8                       # per round, over every training subset (warm start)
  subsets_per_batch: 4            # visibility BCE over all their pairs ...
  states_per_subset: 8            # ... plus the gain loss of this many of their states
  learning_rate: 0.001
  weight_decay: 0.0001
  visibility_weight: 1.0
  mse_weight: 1.0
  listwise_weight: 1.0
  temperature: 0.1
