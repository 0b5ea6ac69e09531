# Node parameters of the overall inspection, nav2 style (node name: ros__parameters: ...).
# Read by `viewplan inspect`, launch_scripts/inspection_graph.py and inspection.launch.py
# (viewplan_ros.nodes.graph_params); the user's choices (mesh, policy, budget, ...) go on
# top. Also usable as is: `ros2 run viewplan_ros tracker_node --ros-args --params-file ...`.
# Task-defined values (working range, radius, budget, first view) must agree with
# core.inspection.TaskConfig.from_flat("coverage"); a test checks that they do.
scanner_node:
  ros__parameters:
    near: 0.30
    far: 0.50
    cloud_frame: world
    depth_noise_std: 0.0
    max_pose_distance: 5.0
tracker_node:
  ros__parameters:
    task: coverage
    state: v2
    state_points: 2048
    gt_points: 0            # 0: the task's default (8192)
    near: 0.30
    far: 0.50
    sensor_qos: reliable
planner_node:
  ros__parameters:
    task: coverage
    policy: nbv             # core.policies.DEFAULT_POLICY: the best shipped planner
    action_mode: checkpoint
    sl_mode: search         # sl: regress (the paper), aim, or search around the regressed view
    rl_stall_cone_deg: 75.0  # rl: no view near one that stalled (0: off)
    rl_stall_gain: 0.01      # rl: stalled = fewer than this share of the points newly seen
    critic_draws: 0          # rl, critic serving: actor draws ranked (0: the checkpoint's)
    target_coverage: 90.0
    max_views: 10
    max_radius: 1.0
    near: 0.30
    far: 0.50
    tracker_timeout: 2.0
inspector_node:
  ros__parameters:
    policy: nbv             # the planner's, for the summary
    initial_acquisition: true
    initial_view: [1.42, 0.71, 0.47]
    target_coverage: 90.0
    max_views: 10
    step_timeout: 10.0
    resend_interval: 1.0
