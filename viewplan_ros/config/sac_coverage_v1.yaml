# As sac_coverage_v2_plain.yaml with the V1 state (P_cov reduced to m x 3), for the V1/V2 comparison.
base: sac_coverage_v2_plain.yaml
task: {task: coverage, state: v1, state_points: 256, gt_points: 8192}
