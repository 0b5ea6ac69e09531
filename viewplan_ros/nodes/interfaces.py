"""Names, types and QoS of every topic and service of the node graph: one place for all.

QoS choices (the README's interface table repeats them):
- Clouds and images from the scanner: reliable, keep last 2, volatile. A lost capture would
  stall the inspection, so best effort is no option; a short queue keeps latency bounded.
  2 MB clouds need the shared-memory Fast DDS profile in launch_scripts/.
- Tracker outputs: reliable, transient local, depth 1 (latched). The last state is what a
  planner, RViz or a late subscriber needs, not the history.
- Commands (capture poses, RoI input): reliable, keep last 10: none may be dropped.
- Executive outputs: reliable, transient local (views/frusta latched); progress keep last 50.
- Camera inputs of the tracker (cloud, capture pose) follow the ``sensor_qos`` parameter:
  many real drivers publish best effort, which a reliable reader never matches.
- Robot state (joint states, camera and flange poses): reliable, keep last 100, volatile.
  The executed path is the sequence of joint states (a re-check needs every one of them),
  so a short burst at a waypoint must not overwrite states a reader has not taken yet.
  Reliable writers match best-effort readers too (robot_state_publisher, RViz).
  Readers that need only the newest state (the scanner's camera pose, the planner's joints,
  the executive's liveness watch) read it best effort, keep last 1 (``ROBOT_STATE_LATEST``):
  a deep queue is worked through in order, so on a loaded machine its newest sample falls
  behind (seen: 2.4 s at 50 Hz in one process), and the scanner refused fresh captures.
- robot_description and the cell's markers: latched, as robot_state_publisher publishes
  robot_description and as controller_manager and RViz expect it.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SENSOR_DATA = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=2,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
COMMANDS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10,
    durability=DurabilityPolicy.VOLATILE,
)
ROBOT_STATE = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100,
    durability=DurabilityPolicy.VOLATILE,
)
ROBOT_STATE_LATEST = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1,
    durability=DurabilityPolicy.VOLATILE,
)
PROGRESS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=50,
    durability=DurabilityPolicy.VOLATILE,
)

#: Reliability choices for subscriptions to a camera (real drivers often publish best effort).
SENSOR_QOS = ("reliable", "best_effort")


def sensor_qos(reliability: str, depth: int = SENSOR_DATA.depth) -> QoSProfile:
    """The camera-input profile with the chosen reliability (see SENSOR_QOS)."""
    if reliability not in SENSOR_QOS:
        raise ValueError(f"unknown sensor QoS {reliability!r}; choose one of {SENSOR_QOS}")
    policy = (ReliabilityPolicy.RELIABLE if reliability == "reliable"
              else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(reliability=policy, history=HistoryPolicy.KEEP_LAST, depth=depth,
                      durability=DurabilityPolicy.VOLATILE)


#: The OBJECT frame: mesh, tracker points and every planned view (turntable angle 0 = the
#: object frame fixed to the turntable).
WORLD_FRAME = "world"
CAMERA_FRAME = "camera_optical_frame"
#: The fixed frame of the robot cell (table top z = 0); robot markers and the flange live here.
CELL_FRAME = "cell"

# scanner_node (topic names follow the Zivid ROS 2 driver where it has one)
SCANNER_CAPTURE_POSE = "scanner/capture_pose"  # geometry_msgs/PoseStamped in
SCANNER_CAPTURE = "scanner/capture"  # std_srvs/Trigger
SCANNER_POINTS = "scanner/points/xyz"  # sensor_msgs/PointCloud2 out
SCANNER_DEPTH = "scanner/depth/image"  # sensor_msgs/Image 32FC1, metres
SCANNER_COLOR = "scanner/color/image_color"  # sensor_msgs/Image mono8 shading
SCANNER_CAMERA_INFO = "scanner/color/camera_info"  # sensor_msgs/CameraInfo
SCANNER_POSE = "scanner/pose"  # geometry_msgs/PoseStamped: where each capture was taken
SCANNER_ERRORS = "scanner/errors"  # std_msgs/String JSON {"stamp", "error"}: refused captures

# tracker_node
TRACKER_COVERAGE = "tracker/coverage"  # std_msgs/Float32, percent of required points
TRACKER_STATE = "tracker/state"  # sensor_msgs/PointCloud2 x,y,z(,d)
TRACKER_COVERED = "tracker/covered"  # PointCloud2 P_cov
TRACKER_UNCOVERED = "tracker/uncovered"  # PointCloud2 P_inv (required, unseen)
TRACKER_ROIS = "tracker/rois"  # PointCloud2 x,y,z,roi
TRACKER_ROI_INPUT = "tracker/roi_points"  # PointCloud2 in: RoIs from a detector
TRACKER_RESET = "tracker/reset"  # std_srvs/Trigger
TRACKER_REPORT = "tracker/report"  # std_srvs/Trigger, JSON in the message

# planner_node
PLANNER_NEXT_VIEW = "planner/next_view"  # nav_msgs/GetPlan
PLANNER_ERRORS = "planner/errors"  # std_msgs/String

# inspector_node
INSPECTOR_INSPECT = "inspector/inspect"  # std_srvs/Trigger, JSON summary in the message
INSPECTOR_PROGRESS = "inspector/progress"  # std_msgs/String, one JSON line per view
INSPECTOR_VIEWS = "inspector/views"  # nav_msgs/Path
INSPECTOR_FRUSTA = "inspector/frusta"  # visualization_msgs/MarkerArray

# robot_node (simulated UR5 + turntable; the names a ros2_control arm is remapped onto)
ROBOT_JOINT_STATES = "joint_states"  # sensor_msgs/JointState out (joint_state_broadcaster)
ROBOT_TRAJECTORY = "robot/joint_trajectory"  # trajectory_msgs/JointTrajectory in (JTC)
ROBOT_CAMERA_GOAL = "robot/camera_goal"  # geometry_msgs/PoseStamped in, world (object) frame
ROBOT_ARRIVED = "robot/arrived"  # PoseStamped out: camera pose reached, goal stamp echoed
ROBOT_STATUS = "robot/status"  # std_msgs/String JSON: goal/trajectory state and reason
ROBOT_CAMERA_POSE = "robot/camera_pose"  # PoseStamped out at state_rate, world frame
ROBOT_FLANGE_POSE = "robot/flange_pose"  # PoseStamped out at state_rate, cell frame (tool0)
ROBOT_DESCRIPTION = "robot_description"  # std_msgs/String, latched: the combined URDF
ROBOT_MARKERS = "robot/markers"  # visualization_msgs/MarkerArray, latched: the cell in RViz

#: An empty next_view path whose frame_id starts with this is an error, not "done".
PLAN_ERROR_PREFIX = "error:"
