"""One set of node parameters per task: the launcher, the launch file and the core agree."""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.core.policies import DEFAULT_POLICY
from viewplan_ros.nodes.graph import GraphConfig
from viewplan_ros.nodes.graph_params import (
    FLOAT_ARRAY_PARAMETERS, FLOAT_PARAMETERS, LAUNCH_ARGUMENTS, NODE_PARAMETERS,
    RCLPY_PARAMETERS, ROUTES, STRING_PARAMETERS, graph_parameters, load_params_file,
    params_file,
)

REPO = Path(__file__).resolve().parent.parent
LAUNCH_FILE = REPO / "launch_scripts" / "inspection.launch.py"


class _Recorder:
    """Stands in for a launch action: keeps its arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


def _launch_nodes(arguments: dict[str, str]) -> dict[str, dict]:
    """Run inspection.launch.py against minimal stand-ins for launch / launch_ros (not on the
    package index) and return the parameters it gives each node."""
    class Configuration:
        def __init__(self, name: str) -> None:
            self.name = name

        def perform(self, context) -> str:
            return context.launch_configurations.get(self.name, "")

    modules = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    modules["launch"].LaunchDescription = lambda entities: list(entities)
    for action in ("DeclareLaunchArgument", "OpaqueFunction", "SetEnvironmentVariable"):
        setattr(modules["launch.actions"], action, type(action, (_Recorder,), {}))
    modules["launch.substitutions"].LaunchConfiguration = Configuration
    modules["launch_ros.actions"].Node = type("Node", (_Recorder,), {})
    saved = {name: sys.modules.get(name) for name in modules}
    sys.modules.update(modules)
    try:
        spec = importlib.util.spec_from_file_location("inspection_launch", LAUNCH_FILE)
        launch = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(launch)
        entities = launch.generate_launch_description()
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
    declared = {e.args[0] for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert declared == set(LAUNCH_ARGUMENTS)
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    context = types.SimpleNamespace(launch_configurations=arguments)
    nodes = opaque[0].kwargs["function"](context)
    out = {}
    for node in nodes:
        (params,) = node.kwargs["parameters"]
        out[node.kwargs["name"]] = params
        assert node.kwargs["executable"] == node.kwargs["name"]
    return out


CASES = [
    ({}, GraphConfig()),
    ({"task": "coverage", "policy": "greedy", "motor_seed": "5", "max_views": "7",
      "target_coverage": "90", "seed": "3", "object_name": "1234"},
     GraphConfig(task="coverage", policy="greedy", motor_seed=5, max_views=7,
                 target_coverage=90, seed=3, object_name="1234")),
    ({"task": "roi", "policy": "sl", "n_rois": "3", "roi_points": "50",
      "mesh": "/m/a: b.stl", "target_size": "1"},
     GraphConfig(task="roi", policy="sl", n_rois=3, roi_points=50, mesh="/m/a: b.stl",
                 target_size=1)),
    ({"task": "roi", "checkpoint": "/c/7.pt", "action_mode": "critic"},
     GraphConfig(task="roi", checkpoint="/c/7.pt", action_mode="critic")),
    ({"task": "roi", "policy": "sl", "sl_mode": "regress"},
     GraphConfig(task="roi", policy="sl", sl_mode="regress")),
    ({"policy": "rl", "critic_draws": "32", "rl_stall_cone_deg": "60", "rl_stall_gain": "0.02"},
     GraphConfig(policy="rl", critic_draws=32, rl_stall_cone_deg=60, rl_stall_gain=0.02)),
]


@pytest.mark.parametrize("arguments, config", CASES)
def test_launch_file_and_launcher_give_every_node_the_same_parameters(arguments, config
                                                                      ) -> None:
    """``ros2 launch ... task:=roi`` used to give the planner no task and the scanner the
    coverage range; now both ways go through one function."""
    launched = _launch_nodes(arguments)
    wanted = config.parameters()
    assert _typed(launched) == _typed(wanted)  # values and types (rclpy refuses 90 for 90.0)
    task = arguments.get("task", "coverage")
    near = TaskConfig.from_flat(task).sensor.near
    assert all(launched[n]["near"] == near for n in ("scanner_node", "tracker_node",
                                                     "planner_node"))
    assert launched["planner_node"]["task"] == launched["tracker_node"]["task"] == task


def test_rl_serving_choices_reach_the_planner_over_its_file() -> None:
    """``viewplan inspect --critic-draws/--rl-stall`` and the launch arguments of the same
    names replace the parameter file's values, in the planner only."""
    shipped = load_params_file(params_file("coverage"))["planner_node"]
    params = GraphConfig(critic_draws=32, rl_stall_cone_deg=60.0, rl_stall_gain=0.02
                         ).parameters()
    assert (params["planner_node"]["critic_draws"], params["planner_node"]["rl_stall_cone_deg"],
            params["planner_node"]["rl_stall_gain"]) == (32, 60.0, 0.02)
    assert shipped["critic_draws"] != 32 and shipped["rl_stall_cone_deg"] != 60.0
    assert all("critic_draws" not in params[n] for n in params if n != "planner_node")
    assert GraphConfig().parameters()["planner_node"]["critic_draws"] == shipped["critic_draws"]


def _typed(params: dict) -> dict:
    return {node: {k: (type(v).__name__, v) for k, v in values.items()}
            for node, values in params.items()}


def test_a_users_file_without_task_values_gets_them_from_the_task(tmp_path) -> None:
    path = tmp_path / "cell.yaml"
    path.write_text("scanner_node:\n  ros__parameters: {cloud_frame: camera}\n"
                    "planner_node:\n  ros__parameters: {target_coverage: 85}\n")
    params = graph_parameters("roi", path)
    assert params["tracker_node"]["task"] == params["planner_node"]["task"] == "roi"
    assert params["scanner_node"]["near"] == TaskConfig.from_flat("roi").sensor.near
    assert params["inspector_node"]["initial_acquisition"] is False
    assert params["planner_node"]["target_coverage"] == 85.0
    assert isinstance(params["planner_node"]["target_coverage"], float)


@pytest.mark.parametrize("task", ["coverage", "roi"])
def test_parameter_files_agree_with_the_core_task(task: str) -> None:
    """Working range, radius, budget and first view of each file are the core's."""
    params = load_params_file(params_file(task))
    core = TaskConfig.from_flat(task)
    for node in ("scanner_node", "tracker_node", "planner_node"):
        assert (params[node]["near"], params[node]["far"]) == (core.sensor.near, core.sensor.far)
    assert params["tracker_node"]["task"] == params["planner_node"]["task"] == task
    assert params["planner_node"]["policy"] == params["inspector_node"]["policy"] == (
        DEFAULT_POLICY)  # the one default: planner node and viewplan inspect use it too
    assert params["planner_node"]["max_radius"] == core.max_radius
    assert params["planner_node"]["max_views"] == params["inspector_node"]["max_views"] == (
        core.reward.max_views)
    assert params["planner_node"]["target_coverage"] == core.reward.target_coverage
    assert params["inspector_node"]["initial_acquisition"] == (core.initial_view is not None)
    if core.initial_view is not None:
        assert tuple(params["inspector_node"]["initial_view"]) == core.initial_view


def test_roi_budget_follows_the_number_of_rois() -> None:
    for n in (1, 2, 3):
        params = graph_parameters("roi", n_rois=n)
        budget = TaskConfig.from_flat("roi", n_rois=n).reward.max_views
        assert params["planner_node"]["max_views"] == params["inspector_node"]["max_views"] == (
            budget)
    assert graph_parameters("roi", n_rois=3, max_views=9)["planner_node"]["max_views"] == 9


def test_every_choice_reaches_nodes_that_declare_it() -> None:
    """A routed choice is a real parameter of each node it goes to (checked against the
    nodes' own declarations, so the table cannot drift from the nodes)."""
    import rclpy
    from rclpy.context import Context

    from rclpy.parameter import Parameter

    from viewplan_ros.nodes.inspector_node import InspectorNode
    from viewplan_ros.nodes.planner_node import PlannerNode
    from viewplan_ros.nodes.robot_node import RobotNode
    from viewplan_ros.nodes.scanner_node import ScannerNode
    from viewplan_ros.nodes.tracker_node import TrackerNode

    context = Context()
    rclpy.init(context=context, args=["--ros-args", "-p", "gt_points:=200"])
    try:
        classes = {"scanner_node": ScannerNode, "tracker_node": TrackerNode,
                   "planner_node": PlannerNode, "inspector_node": InspectorNode,
                   "robot_node": RobotNode}
        declared = {}
        for name, cls in classes.items():
            node = cls(context=context)
            declared[name] = node.get_parameters_by_prefix("")
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    for choice, nodes in ROUTES.items():
        for node in nodes:
            assert choice in declared[node], (choice, node)
    for task in ("coverage", "roi"):
        for node, values in load_params_file(params_file(task)).items():
            extra = set(values) - set(declared[node])
            assert not extra, (task, node, extra)
    floats = {n for node in declared.values() for n, p in node.items()
              if p.type_ == Parameter.Type.DOUBLE}
    strings = {n for node in declared.values() for n, p in node.items()
               if p.type_ == Parameter.Type.STRING}
    assert FLOAT_PARAMETERS == floats and STRING_PARAMETERS == strings
    assert FLOAT_ARRAY_PARAMETERS == {n for node in declared.values() for n, p in node.items()
                                      if p.type_ == Parameter.Type.DOUBLE_ARRAY}
    assert {node: set(names) - RCLPY_PARAMETERS for node, names in declared.items()} == {
        node: set(names) for node, names in NODE_PARAMETERS.items()}


def test_a_file_gives_one_object_camera_and_target_to_every_node(tmp_path) -> None:
    """A mesh, sensor value or target written for one node is the graph's: a scanner alone
    told another mesh scanned it while the tracker scored the default motor's ground truth
    and the summary said success."""
    path = tmp_path / "params.yaml"
    path.write_text("scanner_node:\n  ros__parameters: {mesh: part.stl, fov_x_deg: 50}\n"
                    "inspector_node:\n  ros__parameters: {target_coverage: 85}\n")
    params = graph_parameters("coverage", path)
    for node in ("scanner_node", "tracker_node", "planner_node"):
        assert (params[node]["mesh"], params[node]["fov_x_deg"]) == ("part.stl", 50.0), node
    assert params["planner_node"]["target_coverage"] == 85.0
    assert "mesh" not in params["inspector_node"]
    assert "seed" not in params["tracker_node"]  # each node's own stream: not shared
    path.write_text("scanner_node:\n  ros__parameters: {seed: 3}\n")
    assert "seed" not in graph_parameters("coverage", path)["tracker_node"]
    path.write_text("scanner_node:\n  ros__parameters: {mesh: a.stl}\n"
                    "tracker_node:\n  ros__parameters: {mesh: b.stl}\n")
    with pytest.raises(ValueError, match="'mesh' differs between nodes \\(scanner_node 'a.stl', "
                                         "tracker_node 'b.stl'\\)"):
        graph_parameters("coverage", path)
    path.write_text("planner_node:\n  ros__parameters: {target_coverage: 90}\n"
                    "inspector_node:\n  ros__parameters: {target_coverage: 90.0}\n")
    assert graph_parameters("coverage", path)["inspector_node"]["target_coverage"] == 90.0
    assert graph_parameters("coverage", path, mesh="c.stl")["tracker_node"]["mesh"] == "c.stl"
    # with a cell, a choice over the file reaches robot_node too: it must not hit the object
    # the scanner scans, not the file's (it got the file's 0.3 while the scanner scanned 0.2)
    path.write_text("scanner_node:\n  ros__parameters: {target_size: 0.3}\n")
    params = graph_parameters("coverage", path, cell="default", target_size=0.2, mesh="t.stl")
    assert {(params[n]["target_size"], params[n]["mesh"]) for n in (
        "scanner_node", "tracker_node", "planner_node", "robot_node")} == {(0.2, "t.stl")}
    assert "robot_node" not in graph_parameters("coverage", path, mesh="t.stl")


def test_empty_values_and_mixed_lists_in_a_file(tmp_path) -> None:
    """An empty ``mesh:`` is YAML null, which became the text 'None' (a missing file the
    user never named); ints among an array of doubles are doubles, as for a single one;
    a list of other mixed types is refused here, not by a parser traceback in the node."""
    path = tmp_path / "params.yaml"
    path.write_text("scanner_node:\n  ros__parameters:\n    mesh:\n")
    with pytest.raises(ValueError, match="scanner_node 'mesh' has no value"):
        graph_parameters("coverage", path)
    path.write_text("inspector_node:\n  ros__parameters: {initial_view: [1, 0.71, 0.47]}\n")
    view = graph_parameters("coverage", path)["inspector_node"]["initial_view"]
    assert view == [1.0, 0.71, 0.47] and all(type(v) is float for v in view)
    path.write_text("inspector_node:\n  ros__parameters: {initial_view: [0.5, a, 0.47]}\n")
    with pytest.raises(ValueError, match=f"parameter file {path}: parameter 'initial_view'.*"
                                         f"mixes types"):
        graph_parameters("coverage", path)


def test_bad_parameter_files_are_refused_with_the_reason(tmp_path) -> None:
    cases = {"node: [1": "not valid YAML", "- 1\n": "expected",
             "camera_node:\n  ros__parameters: {}\n": "unknown node",
             "tracker_node: {task: roi}\n": "ros__parameters",
             "scanner_node:\n  ros__parameters: {depth_noise_sd: 0.005}\n":
             "scanner_node has no parameter 'depth_noise_sd' \\(did you mean 'depth_noise_std'"}
    for text, message in cases.items():
        path = tmp_path / "params.yaml"
        path.write_text(text)
        with pytest.raises(ValueError, match=message):
            graph_parameters("coverage", path)
    path.write_text("tracker_node:\n  ros__parameters: {task: roi}\n")
    with pytest.raises(ValueError, match="for task 'roi'"):
        graph_parameters("coverage", path)
    with pytest.raises(FileNotFoundError):
        graph_parameters("coverage", tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="is a folder; give a YAML file"):
        graph_parameters("coverage", tmp_path)
    path.write_bytes(bytes(range(128, 256)))  # binary: the file is named, no codec trace
    with pytest.raises(ValueError, match=f"parameter file {path} is not valid YAML"):
        graph_parameters("coverage", path)
    path.write_text("scanner_node:\n  ros__parameters: {near: 0.6, far: 0.2}\n")
    with pytest.raises(ValueError, match=r"scanner_node: sensor parameters .*near \(0.6 m\) "
                                         r"must be smaller than far \(0.2 m\)"):
        graph_parameters("coverage", path)  # before any node starts
    with pytest.raises(ValueError, match="unknown graph choice"):
        graph_parameters("coverage", bogus=1)
    with pytest.raises(ValueError, match="n_rois must be a whole number >= 1, got 'abc'"):
        graph_parameters("roi", n_rois="abc")  # launch n_rois:=abc: int()'s message before
    # launch speedup:=10 or robot:=external without a cell were dropped without a word
    with pytest.raises(ValueError, match="speedup, robot external apply with a robot cell"):
        graph_parameters("coverage", speedup=10.0, robot="external")
    with pytest.raises(ValueError, match="cell file not found: .*nowhere.yaml"):
        graph_parameters("coverage", cell=str(tmp_path / "nowhere.yaml"))


def test_inspect_takes_what_its_params_file_says_unless_told(tmp_path) -> None:
    """``viewplan inspect --params FILE`` put its own defaults (90 %, nbv, seed 0) over the
    file's target, policy and seed, where the launch file kept them: an inspection to 90 %
    for a file that said 50. Options given still win; without a file, the defaults."""
    from viewplan_ros.cli import build_parser
    from viewplan_ros.cli.inspection import _take_file_defaults

    path = tmp_path / "params.yaml"
    path.write_text("planner_node:\n  ros__parameters: {target_coverage: 50.0, policy: greedy, "
                    "seed: 5}\nscanner_node:\n  ros__parameters: {motor_seed: 7}\n")

    def parsed(*argv: str):
        args = build_parser().parse_args(["inspect", *argv])
        _take_file_defaults(args)
        return args

    args = parsed("--params", str(path))
    assert (args.target, args.policy, args.seed, args.motor_seed) == (50.0, "greedy", 5, 7)
    assert args.given == set()  # nothing put over the file: every node keeps its values
    args = parsed("--params", str(path), "--target", "80", "--policy", "heuristic")
    assert (args.target, args.policy, args.seed) == (80.0, "heuristic", 5)
    assert args.given == {"target", "policy"}
    args = parsed()
    assert (args.target, args.policy, args.seed) == (90.0, DEFAULT_POLICY, 0)


def test_a_motor_seed_from_a_set_manifest_is_taken() -> None:
    """A set's per-motor seeds are uint32 (3757552657 for set seed 0): --motor-seed and the
    nodes' motor_seed refused them as beyond 2**31 - 1."""
    from viewplan_ros.cli import build_parser
    from viewplan_ros.core.motors.files import motor_seed

    seed = motor_seed(0, 0)
    assert seed > 2**31 - 1  # the case that was refused
    assert build_parser().parse_args(["inspect", "--motor-seed", str(seed)]).motor_seed == seed
    assert graph_parameters("coverage", motor_seed=seed)["scanner_node"]["motor_seed"] == seed
