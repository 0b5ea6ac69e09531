# A free-standing variant of ur5_turntable.yaml: the object on a fixed fixture 0.45 m in
# front of the UR5, an eye-in-hand camera on the flange. Frames: `cell` has the table top at
# z = 0; lengths in metres, angles in radians, rpy = roll, pitch, yaw (URDF convention).
name: ur5_fixed
capture_time: 1.0        # s per capture (exposure + transfer), added to the motion time
safety_margin: 0.01      # m: bodies closer than this count as colliding
robot:
  # package:// resolves in the example-robot-data share folder; other paths are relative to
  # this file.
  urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  srdf: package://example-robot-data/robots/ur_description/srdf/ur5.srdf
  base: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}   # base_link in the cell frame
  # Tighter than the UR5's +-2 pi: the upper arm stays above the shoulder (lift in [-pi, 0]),
  # the elbow cannot fold through itself, the pan stays within half a turn.
  joints:
    shoulder_pan_joint: {lower: -3.1416, upper: 3.1416, velocity: 1.0, acceleration: 2.0}
    shoulder_lift_joint: {lower: -3.1416, upper: 0.0, velocity: 1.0, acceleration: 2.0}
    elbow_joint: {lower: -3.1416, upper: 3.1416, velocity: 1.0, acceleration: 2.0}
    wrist_1_joint: {lower: -6.2831, upper: 6.2831, velocity: 1.0, acceleration: 2.0}
    wrist_2_joint: {lower: -6.2831, upper: 6.2831, velocity: 1.0, acceleration: 2.0}
    wrist_3_joint: {lower: -6.2831, upper: 6.2831, velocity: 1.0, acceleration: 2.0}
  # Arm start: camera 0.45 m above the object centre, looking down (a top view).
  home: [-0.245, -1.487, 0.629, -0.713, -1.5708, 0.0]
# The table as a solid block down to the floor (box centre and size; top at z = 0): nothing
# reaches under its top.
table: {size: [1.6, 1.2, 0.75], xyz: [0.3, 0.0, -0.375]}
turntable:
  # A fixed fixture (no `joint`): the object cannot turn, so views behind it are out of reach.
  base: {xyz: [0.45, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}   # centre of its foot on the table
  radius: 0.12
  height: 0.12
object:
  # rest: true puts the object's lowest vertex on the plate (Cell.with_object measures the
  # mesh); xyz is the object frame (its bounding-box centre) above the plate centre until a
  # mesh is given, or always with rest: false.
  rest: true
  xyz: [0.0, 0.0, 0.09]
camera:
  hand_eye: {xyz: [0.0, -0.05, 0.07], rpy: [0.0, 0.0, 0.0]}   # camera_optical_frame in tool0
  # The camera body: a box in the optical frame (x right, y down, z forward), behind the lens.
  body: {size: [0.10, 0.07, 0.07], xyz: [0.0, 0.04, -0.035]}
ik:
  max_iterations: 60
  position_tolerance: 0.0002   # m
  angle_tolerance: 0.002       # rad between the optical axes
  candidates: 3                # feasible (angle, arm) solutions compared for least motion
  # Fallback arm seeds, tried with home when neither the current arm nor the nearest entries
  # of the IK seed library (see core/cell.py) reach a view.
  seeds:
    - [0.0, -1.2, 1.9, -2.3, -1.5708, 0.0]
    - [0.6, -1.6, 1.2, -0.4, -2.2, 0.0]
    - [-0.6, -1.6, 1.2, -0.4, -0.9, 0.0]
