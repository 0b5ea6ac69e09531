# SAC on the RoI inspection: 1-3 RoIs of 150 points per episode (budget 4 + 2(n - 1)),
# working range 0.15-0.30 m, R = 0.5 m, reward (ΔΨ)^3 / -0.25 / +5. Ground truth of 1024
# points, so a 150-point RoI covers about 15 % of the surface, as in the paper (14.6 %).
base: sac_coverage_v2.yaml
task: {task: roi, state: v2, state_points: 256, gt_points: 1024, roi_points: 150,
       roi_counts: [1, 2, 3]}
total_timesteps: 12000   # 6000 reached 75 % on single RoIs; 12000 chosen on validation
