# Node parameters of the RoI inspection, nav2 style (node name: ros__parameters: ...).
# Read by `viewplan inspect --task roi`, launch_scripts/inspection_graph.py and
# inspection.launch.py (viewplan_ros.nodes.graph_params); the user's choices go on top.
# Task-defined values (working range 0.15-0.30 m, R = 0.5 m, budget 4 + 2(n - 1), no fixed
# first view) must agree with core.inspection.TaskConfig.from_flat("roi"); a test checks it.
scanner_node:
  ros__parameters:
    near: 0.15
    far: 0.30
    cloud_frame: world
    depth_noise_std: 0.0
    max_pose_distance: 5.0
tracker_node:
  ros__parameters:
    task: roi
    state: v2
    state_points: 2048
    gt_points: 0            # 0: the task's default (1024)
    n_rois: 1
    roi_points: 150
    near: 0.15
    far: 0.30
    sensor_qos: reliable
planner_node:
  ros__parameters:
    task: roi
    policy: nbv             # core.policies.DEFAULT_POLICY: the best shipped planner
    action_mode: checkpoint
    sl_mode: search         # sl: regress (the paper), aim, or search around the regressed view
    rl_stall_cone_deg: 75.0  # rl: no view near one that stalled (0: off)
    rl_stall_gain: 0.01      # rl: stalled = fewer than this share of the points newly seen
    critic_draws: 0          # rl, critic serving: actor draws ranked (0: the checkpoint's)
    target_coverage: 90.0
    max_views: 4            # 4 + 2(n - 1); set from n_rois when a user gives n_rois
    max_radius: 0.5
    near: 0.15
    far: 0.30
    tracker_timeout: 2.0
inspector_node:
  ros__parameters:
    policy: nbv             # the planner's, for the summary
    initial_acquisition: false
    target_coverage: 90.0
    max_views: 4
    step_timeout: 30.0      # [s] nbv's first RoI plan computes its slots over the whole
                            # 2,048-point state: 7.8 s on 2 cores (README: The network on
                            # the whole state, RoIs)
    resend_interval: 1.0
