# sac_coverage_v2.yaml without the unseen summary: the encoder's max-pooled feature alone,
# as in the paper; the V1 comparison uses the same network (sac_coverage_v1.yaml).
base: sac_coverage_v2.yaml
encoder: {unseen_summary: false}
total_timesteps: 8000
