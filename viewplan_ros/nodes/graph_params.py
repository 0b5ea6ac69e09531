"""The node graph's parameters: one nav2-style YAML file per task plus the user's choices.

``viewplan inspect`` (through :class:`~viewplan_ros.nodes.graph.GraphConfig`),
``launch_scripts/inspection_graph.py`` and ``launch_scripts/inspection.launch.py`` all call
:func:`graph_parameters`, so every way of starting the graph gives every node the same
parameters. ROS-free (YAML and the core only): the launch file and tests import it anywhere.

A robot cell (choice ``cell``: a cell YAML, or ``default`` for the shipped UR5 + turntable)
adds robot_node to the graph and switches the others over to it: the inspector moves the
robot before each capture (``use_robot``), the scanner takes the robot's camera pose
(``pose_source: robot``) and scans the object on the cell's turntable (which hides what it
covers), the planner plans under the same cell, and robot_node collides with the very object
the scanner scans (the scanner's mesh/motor_seed/target_size).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from ..core.inspection import TASKS
from ..core.names import did_you_mean
from ..core.policies import DEFAULT_POLICY, POLICY_NAMES
from ..core.reward import roi_view_budget

NODES = ("scanner_node", "tracker_node", "planner_node", "inspector_node")
#: The simulated arm: in the graph only with a robot cell (inspector ``use_robot``).
ROBOT_NODE = "robot_node"
#: Every node a parameter file may configure, in start order.
GRAPH_NODES = NODES + (ROBOT_NODE,)
#: Choice ``robot``: robot_node simulates the arm, or a real arm (its bridge) answers the
#: robot topics and robot_node is not started.
ROBOT_CHOICES = ("sim", "external")
#: The object's parameters; robot_node takes them from the scanner (the object it must not
#: hit is the one scanned).
OBJECT_PARAMETERS = ("mesh", "motor_seed", "target_size")
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
PARAMS_DIR = CONFIG_DIR / "graph"
#: Large 2 MB clouds need a shared-memory segment: found inside the package, so a colcon
#: install has it as well as a clone.
FASTDDS_PROFILE = CONFIG_DIR / "fastdds_large_clouds.xml"

_OBJECT_NODES = ("scanner_node", "tracker_node", "planner_node")
#: Declared types of the nodes' numeric parameters that a file or a launch argument may
#: write as another number type (``90`` for 90.0): rclpy refuses a wrong type outright.
#: A test checks this table against the nodes' own declarations.
FLOAT_PARAMETERS = frozenset({
    "target_size", "fov_x_deg", "fov_y_deg", "near", "far", "depth_noise_std",
    "max_pose_distance", "roi_radius", "target_coverage", "max_radius", "tracker_timeout",
    "step_timeout", "resend_interval", "robot_timeout", "robot_state_timeout", "max_pose_age",
    "speedup", "state_rate", "rl_stall_cone_deg", "rl_stall_gain", "max_point_distance",
    "preempt_lookahead"})
#: Parameters that are text whatever they look like (a mesh called 1234.stl, an object 7).
STRING_PARAMETERS = frozenset({
    "mesh", "policy", "checkpoint", "action_mode", "sl_mode", "task", "state", "object_name",
    "cache_dir", "world_frame", "camera_frame", "cloud_frame", "sensor_qos", "cell",
    "pose_source", "cell_frame"})
#: The sensor model's parameters, declared alike by every node that models the camera.
SENSOR_PARAMETERS = ("width", "height", "fov_x_deg", "fov_y_deg", "near", "far",
                     "depth_noise_std")
#: What each node declares (rclpy's own parameters aside): a parameter file naming anything
#: else is refused, as ROS would drop it without a word. A test checks it against the nodes.
NODE_PARAMETERS: dict[str, frozenset[str]] = {
    "scanner_node": frozenset({
        *OBJECT_PARAMETERS, *SENSOR_PARAMETERS, "camera_frame", "cell", "cloud_frame",
        "max_pose_age", "max_pose_distance", "pose_source", "seed", "world_frame"}),
    "tracker_node": frozenset({
        *OBJECT_PARAMETERS, *SENSOR_PARAMETERS, "camera_frame", "gt_points", "max_cloud_points",
        "max_point_distance", "max_roi_points", "n_rois", "roi_points", "roi_radius", "seed",
        "sensor_qos", "state", "state_points", "task", "world_frame"}),
    "planner_node": frozenset({
        *OBJECT_PARAMETERS, *SENSOR_PARAMETERS, "action_mode", "cache_dir", "cell", "checkpoint",
        "critic_draws", "max_radius", "max_views", "policy", "rl_stall_cone_deg",
        "rl_stall_gain", "seed", "sl_mode", "target_coverage", "task", "tracker_timeout",
        "world_frame"}),
    "inspector_node": frozenset({
        "initial_acquisition", "initial_view", "max_failed_goals", "max_views", "object_name",
        "policy", "resend_interval", "robot_state_timeout", "robot_timeout", "step_timeout",
        "target_coverage", "use_robot", "world_frame"}),
    "robot_node": frozenset({*OBJECT_PARAMETERS, "cell", "cell_frame", "preempt_lookahead",
                             "speedup", "state_rate", "world_frame"}),
}
#: rclpy's own parameters, which every node has.
RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
#: Declared as lists of doubles: a file may write ints among them (``[1, 0.7, 0.5]``),
#: which rclpy would refuse as a list of mixed types. A test checks it against the nodes.
FLOAT_ARRAY_PARAMETERS = frozenset({"initial_view"})
#: Node-local although several nodes declare them: each node's own random stream (``seed``),
#: and what the task argument sets (``task``).
_NODE_LOCAL = frozenset({"seed", "task"})
#: Parameters that name one thing of the whole graph (the object, the camera model, the
#: frames, the cell, the target and budget, the policy's name), with the nodes that declare
#: them. A parameter file that gives one to some of these nodes gives it to all of them (a
#: scanner told another mesh than the tracker would score one object's clouds against
#: another's ground truth, without a word); one that gives two values is refused.
SHARED_PARAMETERS: dict[str, tuple[str, ...]] = {
    name: tuple(node for node in GRAPH_NODES if name in NODE_PARAMETERS[node])
    for name in sorted(set().union(*NODE_PARAMETERS.values()) - _NODE_LOCAL)
    if sum(name in declared for declared in NODE_PARAMETERS.values()) > 1}

#: Which nodes take each user choice (a choice a node does not declare never reaches it).
ROUTES: dict[str, tuple[str, ...]] = {
    # robot_node too: the object it must not hit is the one scanned (dropped without a cell)
    "mesh": _OBJECT_NODES + (ROBOT_NODE,),
    "motor_seed": _OBJECT_NODES + (ROBOT_NODE,),
    "target_size": _OBJECT_NODES + (ROBOT_NODE,),
    "seed": _OBJECT_NODES,
    "policy": ("planner_node", "inspector_node"),
    "checkpoint": ("planner_node",),
    "action_mode": ("planner_node",),
    "sl_mode": ("planner_node",),
    "rl_stall_cone_deg": ("planner_node",),
    "rl_stall_gain": ("planner_node",),
    "critic_draws": ("planner_node",),
    "target_coverage": ("planner_node", "inspector_node"),
    "max_views": ("planner_node", "inspector_node"),
    "state": ("tracker_node",),
    "n_rois": ("tracker_node",),
    "roi_points": ("tracker_node",),
    "object_name": ("inspector_node",),
    "cache_dir": ("planner_node",),
    "cell": ("scanner_node", "planner_node", ROBOT_NODE),
    "speedup": (ROBOT_NODE,),
    "robot": (),  # not a node parameter: whether robot_node runs (ROBOT_CHOICES)
}
#: Launch arguments (ros2 launch ... name:=value): default '' = as the parameter file says.
LAUNCH_ARGUMENTS: dict[str, str] = {
    "task": "coverage or roi (picks the parameter file)",
    "params_file": "nav2-style parameter file (default: config/graph/<task>.yaml)",
    "mesh": "mesh file (empty: bundled default motor)",
    "motor_seed": "generated motor seed (-1: off)",
    "target_size": "scale the object's largest extent to this [m]",
    "policy": f"next-view policy ({', '.join(POLICY_NAMES)}; default {DEFAULT_POLICY})",
    "checkpoint": "rl/sl weights (empty: shipped)",
    "action_mode": "rl serving mode (checkpoint, mean, sample, critic)",
    "sl_mode": "sl: regress (the paper's pose), aim, or search (default)",
    "rl_stall_cone_deg": "rl: no view within this angle [deg] of one that stalled (0: off)",
    "rl_stall_gain": "rl: a view that newly saw less than this share of the points stalled",
    "critic_draws": "rl, critic serving: actor draws ranked (0: the checkpoint's)",
    "target_coverage": "target coverage [%]",
    "max_views": "view budget (default: 10; roi 4 + 2(n - 1))",
    "n_rois": "RoIs grown on the surface (task roi)",
    "roi_points": "ground-truth points per RoI",
    "seed": "seed of ground truth, RoIs and policies",
    "object_name": "object name for the summary",
    "cache_dir": "greedy: visibility cache folder (default: ~/.cache/viewplan/visibility)",
    "cell": "robot cell YAML ('default': the shipped UR5 + turntable); starts robot_node",
    "speedup": "robot_node: real-time factor of the simulated motion (default 1)",
    "robot": "with a cell: sim (robot_node, default) or external (a real arm answers)",
}


def params_file(task: str) -> Path:
    """The shipped parameter file of a task."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {TASKS}")
    return PARAMS_DIR / f"{task}.yaml"


def load_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """``{node: {parameter: value}}`` from a nav2-style file; a clear error for bad files."""
    file = Path(path)
    if file.is_dir():
        raise ValueError(f"parameter file {file} is a folder; give a YAML file")
    if not file.is_file():
        raise FileNotFoundError(f"parameter file not found: {file}")
    try:
        data = yaml.safe_load(file.read_text()) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"parameter file {file} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"parameter file {file}: expected 'node_name: ros__parameters: ...'")
    out = {}
    for node, section in data.items():
        if node not in GRAPH_NODES:
            raise ValueError(f"parameter file {file}: unknown node {node!r}; nodes are "
                             f"{GRAPH_NODES}")
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ValueError(f"parameter file {file}: {node} needs a 'ros__parameters:' mapping")
        known = NODE_PARAMETERS.get(node, frozenset()) | RCLPY_PARAMETERS
        for name, value in section["ros__parameters"].items():
            if name not in known:
                raise ValueError(f"parameter file {file}: {node} has no parameter {name!r}"
                                 f"{did_you_mean(name, known)}; ROS would ignore it")
            if value is None:
                raise ValueError(f"parameter file {file}: {node} {name!r} has no value (an "
                                 f"empty '{name}:'); give one ('' for text) or leave it out")
        out[node] = dict(section["ros__parameters"])
    _share(out, file)
    return out


def _share(params: dict[str, dict[str, Any]], file: Path) -> None:
    """Give each :data:`SHARED_PARAMETERS` value a file sets to every node that declares it;
    refuse one set to different values in different nodes, naming them."""
    for name, nodes in SHARED_PARAMETERS.items():
        given = {node: params[node][name] for node in nodes
                 if name in params.get(node, {})}
        try:
            values = {node: coerce(name, value) for node, value in given.items()}
        except ValueError as exc:
            raise ValueError(f"parameter file {file}: {exc}") from None
        if len({repr(value) for value in values.values()}) > 1:
            listed = ", ".join(f"{node} {value!r}" for node, value in values.items())
            raise ValueError(f"parameter file {file}: {name!r} differs between nodes ({listed}); "
                             f"the graph has one {name}: give every node the same value")
        if given:
            value = next(iter(given.values()))
            for node in nodes:
                params.setdefault(node, {}).setdefault(name, value)


def graph_parameters(task: str = "coverage", params_path: str | Path | None = None,
                     **choices: Any) -> dict[str, dict[str, Any]]:
    """Every node's parameters: the task's file, then the user's ``choices`` (None: not
    chosen). Without a chosen budget the RoI task takes 4 + 2(n - 1) for ``n_rois``.
    robot_node is in the result only with a robot cell (see :func:`graph_nodes`)."""
    unknown = set(choices) - set(ROUTES)
    if unknown:
        raise ValueError(f"unknown graph choice(s) {sorted(unknown)}; known: {sorted(ROUTES)}")
    params = {node: {} for node in GRAPH_NODES}
    for node, values in load_params_file(params_path or params_file(task)).items():
        params[node].update(values)
    file_task = params["tracker_node"].get("task", task)
    if file_task != task:
        raise ValueError(f"parameter file {params_path} is for task {file_task!r}, not {task!r}")
    chosen = {k: v for k, v in choices.items() if v is not None}
    if task == "roi" and "max_views" not in chosen and "n_rois" in chosen:
        n_rois = chosen["n_rois"]
        if isinstance(n_rois, bool) or not isinstance(n_rois, int) or n_rois < 1:
            raise ValueError(f"n_rois must be a whole number >= 1, got {n_rois!r}")
        chosen["max_views"] = roi_view_budget(n_rois)
    if chosen.get("cell") in ("", None):
        chosen.pop("cell", None)
    if "cell" in chosen:
        chosen["cell"] = resolve_cell(chosen["cell"])
        params["inspector_node"]["use_robot"] = True
    robot = chosen.pop("robot", "sim")
    if robot not in ROBOT_CHOICES:
        raise ValueError(f"robot {robot!r} is not one of {ROBOT_CHOICES}")
    if not params["inspector_node"].get("use_robot"):  # no cell: no robot to apply them to
        unused = [name for name in ("speedup",) if name in chosen] + (
            [f"robot {robot}"] if robot != "sim" else [])
        if unused:
            raise ValueError(f"{', '.join(unused)} apply with a robot cell (cell); none given")
    for name, value in chosen.items():
        for node in ROUTES[name]:
            params[node][name] = value
    _fill_task(params, task)
    _fill_robot(params, simulated=robot == "sim")
    try:
        params = {node: {name: coerce(name, value) for name, value in values.items()}
                  for node, values in params.items()}
    except ValueError as exc:
        raise ValueError(f"parameter file {params_path or params_file(task)}: {exc}") from None
    _check_sensor(params)
    return params


def _check_sensor(params: dict[str, dict[str, Any]]) -> None:
    """The camera model every node gets, checked as the core checks it (near < far, ...)
    before any process starts: a node refusing it at start-up said so only in its log,
    and the inspection failed with 'no object loaded'."""
    from ..core.sensor import SensorModel

    for node, values in params.items():
        given = {name: values[name] for name in SENSOR_PARAMETERS if name in values}
        try:
            SensorModel(**given)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{node}: sensor parameters {given}: {exc}") from None


def _fill_task(params: dict[str, dict[str, Any]], task: str) -> None:
    """What the task defines, where a (user's) file leaves it out: the task itself, the
    working range, the radius, the fixed first view. The task argument always wins."""
    from ..core.inspection import TaskConfig

    core = TaskConfig.from_flat(task)
    for node in ("tracker_node", "planner_node"):
        params[node]["task"] = task
    for node in ("scanner_node", "tracker_node", "planner_node"):
        params[node].setdefault("near", core.sensor.near)
        params[node].setdefault("far", core.sensor.far)
    params["planner_node"].setdefault("max_radius", core.max_radius)
    params["inspector_node"].setdefault("initial_acquisition", core.initial_view is not None)


def resolve_cell(cell: str) -> str:
    """The cell file a choice names (``core.cell_planning.cell_file``: ``default`` is the
    shipped cell), as an absolute path, so every node and process reads the same file."""
    from ..core.cell_planning import cell_file

    path = cell_file(cell)
    if not path.is_file():  # said before any node starts (they died at start-up)
        raise ValueError(f"cell file not found: {path}")
    return str(path)


def _fill_robot(params: dict[str, dict[str, Any]], simulated: bool = True) -> None:
    """With the robot (inspector ``use_robot``): robot_node, the scanner on the robot's pose,
    one cell for robot, planner and scanner, the scanned object as the robot's obstacle.
    Without it, or with a real arm (``simulated`` false): no robot_node."""
    if not params["inspector_node"].get("use_robot"):
        params.pop(ROBOT_NODE, None)
        return
    robot = params[ROBOT_NODE]
    params["scanner_node"].setdefault("pose_source", "robot")
    from ..core.cell_planning import DEFAULT_CELL_CHOICE

    cell = robot.get("cell") or params["planner_node"].get("cell") or DEFAULT_CELL_CHOICE
    robot["cell"] = resolve_cell(cell) if cell == DEFAULT_CELL_CHOICE else cell
    params["planner_node"].setdefault("cell", robot["cell"])
    params["scanner_node"].setdefault("cell", robot["cell"])
    for name in OBJECT_PARAMETERS:
        if name in params["scanner_node"]:
            robot.setdefault(name, params["scanner_node"][name])
    if not simulated:
        params.pop(ROBOT_NODE)


def graph_nodes(params: dict[str, dict[str, Any]]) -> tuple[str, ...]:
    """The nodes to start for these parameters, in start order."""
    return tuple(node for node in GRAPH_NODES if node in params)


def coerce(name: str, value: Any) -> Any:
    """``value`` as the type the parameter is declared with (ints for doubles, also in lists
    of doubles, text for strings); a list of mixed types, which rclpy would refuse with a
    parser traceback in the node's process, is refused naming it; anything else as it is,
    for rclpy to judge."""
    if name in FLOAT_PARAMETERS and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if name in FLOAT_ARRAY_PARAMETERS and isinstance(value, list):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                 for v in value]
    if isinstance(value, list) and len({type(v) for v in value}) > 1:
        raise ValueError(f"parameter {name!r}: {value!r} mixes types; a ROS parameter list "
                         f"holds one type")
    if name in STRING_PARAMETERS and not isinstance(value, str):
        return str(value)
    return value


def launch_parameters(arguments: dict[str, str]) -> dict[str, dict[str, Any]]:
    """:func:`graph_parameters` from launch-argument strings ('' = not given)."""
    values = {}
    for name, text in arguments.items():
        if text in ("", None):
            continue
        if name in STRING_PARAMETERS or name == "params_file":
            values[name] = str(text)  # never parsed: 'a: b.stl' or '1234' stay names
        else:
            try:
                values[name] = coerce(name, yaml.safe_load(text))
            except yaml.YAMLError as exc:
                raise ValueError(f"launch argument {name}:={text!r} is not a value: {exc}"
                                 ) from exc
    task = str(values.pop("task", "coverage"))
    path = values.pop("params_file", None)
    return graph_parameters(task, str(path) if path else None, **values)
