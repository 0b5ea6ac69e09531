# SAC on the RoI inspection from oracle demonstrations: sac_coverage_demo.yaml (motors and
# parts, augmented, the cache oracle's demonstrations, cloning, critic pre-training) on
# sac_roi.yaml's task. The oracle is greedy on the episode's unseen RoI points; its caches
# are those of the training objects at this task's 1024 ground-truth points (built the
# first time: `viewplan cache build` with the same objects and task, or by the run itself).
base: sac_coverage_demo.yaml
task: {task: roi, state: v2, state_points: 256, gt_points: 1024, roi_points: 150,
       roi_counts: [1, 2, 3]}
