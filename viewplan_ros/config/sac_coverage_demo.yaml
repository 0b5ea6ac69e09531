# SAC from oracle demonstrations (learning/demonstrations.py): the visibility-cache oracle
# plays the real environment on the training objects, the actor is cloned from it, the
# critics are pre-trained on its transitions, which stay in the replay buffer for online SAC.
# Otherwise sac_coverage_v2.yaml, on motors *and* parts (the nbv policy's training objects,
# whose full-resolution caches `viewplan train-nbv --config nbv_coverage.yaml` has built).
# Ablation without demonstrations, same everything else: sac_coverage_demo_off.yaml.
base: sac_coverage_v2.yaml
motors: {set_seed: 0, train: 16, val: 4}
parts: {set_seed: 0, train: 24, val: 4}
augment:                          # training objects only: one augmented copy of each
  copies: 1
  max_tilt_deg: 5.0
  scale_range: [0.85, 1.15]
  resting_poses: true
total_timesteps: 5000             # the ablation's budget: one run in about 20 min on 2 cores
eval: {every: 1000, episodes: 16} # 4 + 4 validation objects, two episodes each
demonstrations:
  enabled: true
  episodes_per_object: 4          # 160 oracle episodes: about 520 steps taken (400 the
                                  # oracle's), 4,200 branches
  epsilon: 0.2                    # random actions for states off the oracle's path (not cloned)
  counterfactuals: 8              # cache-labelled branches per state, for the critics
  objects: 0                      # every training object (each needs its visibility cache)
  directions: 128                 # the coverage task's 512 candidates (CandidateSpec.for_task)
  range_fractions: [0.1, 0.35, 0.6, 0.85]
  cache_dir: ""                   # the default cache folder, shared with greedy and nbv
  bc_epochs: 30                   # 100 fit the mean closer, but narrowed the samples that
                                  # critic serving picks from (validation: 75 % vs 100 %)
  bc_batch_size: 64
  bc_learning_rate: 0.001
  bc_nll_weight: 0.05             # beside the mean action's MSE: the spread of the samples
  critic_steps: 1000              # soft Bellman steps of the critics on the demonstrations
                                  # (validation, critic serving: 5.69 views with the
                                  # branches, 6.31 on the steps taken alone)
  keep_in_buffer: true
  bc_online_steps: 2500           # cloning goes on beside SAC, its weight falling to 0 here:
  bc_online_weight: 1.0           # without, the first 1,000 online steps undid the start
  learning_starts: 0              # replaces sac.learning_starts (1000 random steps)
