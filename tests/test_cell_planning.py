"""Planning under a robot cell: feasible proposals, restricted greedy and optimum, reachable
coverage, cycle time, joint-space order, the inspect/evaluate/limits commands, the planner
node's ``cell`` parameter and the environment under a cell (small settings throughout)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter

from viewplan_ros.cli import main as viewplan
from viewplan_ros.core import optimum as opt
from viewplan_ros.core.cell import Cell
from viewplan_ros.core.cell_planning import (
    CellPlanner, CellPolicy, FeasibleCandidates, NoFeasibleView, ViewSearch, cycle_time,
    load_cell, move_time_matrix, reachable_coverage,
)
from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.policies import GreedyPolicy, PlanningRequest, Policy
from viewplan_ros.core.poses import INITIAL_VIEW, spherical_pose
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.trajectory import order_cost, order_views
from viewplan_ros.core.visibility import build_cache
from viewplan_ros.learning.envs import InspectionEnv
from viewplan_ros.learning.evaluation import Limits, evaluate_policy
from viewplan_ros.learning.limits import cell_report
from viewplan_ros.learning.objects import motor_split
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import msg_to_pose
from viewplan_ros.nodes.planner_node import PlannerNode
from viewplan_ros.nodes.tracker_node import TrackerNode
from test_nodes_inprocess import FAST_TRACKER, _capture_into_tracker
from test_visibility import COVERAGE, SENSOR, SPEC

#: Below the table top: no arm reaches it as proposed.
BELOW = spherical_pose(0.4, 2.9, 0.35)


class Fixed(Policy):
    """Proposes the given poses, all at once."""

    name = "fixed"

    def __init__(self, poses) -> None:
        self.poses = list(poses)

    def plan(self, request: PlanningRequest):
        return list(self.poses)


@pytest.fixture(scope="module")
def motor():
    return load_object(motor_seed=3)[0]


@pytest.fixture(scope="module")
def cell(motor) -> Cell:
    return Cell.default().with_object(motor)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cell_caches")


@pytest.fixture(scope="module")
def cache(motor, cache_dir):
    return build_cache(motor, SENSOR, COVERAGE, SPEC, cache_dir=cache_dir)


@pytest.fixture(scope="module")
def feasible(cell, motor, cache_dir) -> FeasibleCandidates:
    return FeasibleCandidates(cell, motor, cache_dir)


def test_infeasible_proposals_become_the_nearest_feasible_view(cell) -> None:
    assert not cell.feasible(BELOW).ok
    policy = CellPolicy(Fixed([BELOW]), cell)
    (view,) = policy.plan_realised(PlanningRequest(state=np.zeros((0, 4))))
    assert view.replaced and view.reason and view.checks > 1
    assert cell.feasible(view.camera, cell.home).ok
    np.testing.assert_allclose(cell.camera_pose(view.config).position, view.camera.position,
                               atol=1e-3)
    # the nearest: turned upwards from the proposal by no more than the search needed
    turn = math.acos(np.clip(view.camera.position @ BELOW.position
                             / np.linalg.norm(view.camera.position)
                             / np.linalg.norm(BELOW.position), -1, 1))
    assert turn <= view.distance + 1e-3 and view.camera.position[2] > BELOW.position[2]
    assert np.array_equal(policy.planner.current, view.config)  # the next plan starts there
    # two proposals that would both become the same view: the second is the next nearest
    request = PlanningRequest(state=np.zeros((0, 4)))
    twice = CellPolicy(Fixed([BELOW, BELOW]), cell).plan_realised(request)
    assert np.linalg.norm(twice[0].camera.position - twice[1].camera.position) > 0.01
    # a feasible proposal is taken as it is
    easy = spherical_pose(*INITIAL_VIEW)
    (same,) = CellPolicy(Fixed([easy]), cell).plan_realised(request)
    assert not same.replaced and np.allclose(same.camera.position, easy.position, atol=1e-3)
    with pytest.raises(NoFeasibleView, match="not feasible"):
        CellPlanner(cell, ViewSearch(step_deg=5, max_deg=5)).realise(BELOW)


def test_greedy_chooses_only_feasible_candidates(motor, cell, cache, feasible,
                                                 cache_dir) -> None:
    mask = feasible.mask(cache)
    assert 0 < mask.sum() < len(cache)  # the cell rules some views out, not all
    assert list(cache_dir.glob("feasible_*.npy"))  # kept beside the cache, read back:
    assert np.array_equal(FeasibleCandidates(cell, motor, cache_dir).mask(cache), mask)
    greedy = GreedyPolicy(Scanner(motor, SENSOR), cache_dir=str(cache_dir))
    assert greedy.restrict(feasible)
    wanted = np.ones(cache.num_points, bool)
    request = PlanningRequest(state=np.zeros((0, 4)), uncovered=cache.gt_points,
                              seen_threshold=cache.seen_threshold)
    (pose,) = greedy.plan(request)
    gains = np.where(mask, cache.gains(wanted), -1)
    np.testing.assert_allclose(pose.position, cache.pose(int(np.argmax(gains))).position)
    assert mask[int(np.argmax(gains))]


def test_optimum_under_the_cell_stays_within_reachable(cache, feasible) -> None:
    mask = feasible.mask(cache)
    reach = reachable_coverage(cache, mask)
    assert reach <= cache.reachable_coverage() + 1e-9
    target = math.floor(reach) - 5.0
    free = opt.minimum_views(cache, target, time_limit=20)
    best = opt.minimum_views(cache, target, time_limit=20, candidates=mask)
    assert best.reachable and best.proven
    assert best.reachable_coverage == pytest.approx(reach, abs=1e-3)
    assert all(mask[j] for j in best.chosen) and best.best_views >= free.best_views
    seen = np.zeros(cache.num_points, bool)
    for j in best.chosen:
        seen |= cache.seen(j)
    assert target <= 100.0 * seen.mean() <= reach + 1e-9
    beyond = opt.minimum_views(cache, min(100.0, reach + 1.0), candidates=mask)
    assert not beyond.reachable and "not reachable" in beyond.message


def test_cycle_time_is_motion_plus_capture(cell) -> None:
    views = [spherical_pose(*INITIAL_VIEW), spherical_pose(2.5, 1.2, 0.45)]
    planner = CellPlanner(cell)
    configs = []
    for view in views:
        configs.append(planner.realise(view).config)
        planner.current = configs[-1]
    cycle = cycle_time(cell, configs)
    assert cycle.motion_time > 0 and cycle.joint_path_length > 0 and not cycle.blocked
    assert cycle.capture_time == pytest.approx(cell.capture_time * 2)
    assert cycle.cycle_time == pytest.approx(cycle.motion_time + cycle.capture_time)
    assert cycle.motion_time == pytest.approx(sum(cycle.move_times))
    assert cycle.to_dict()["cycle_time_s"] == pytest.approx(cycle.cycle_time, abs=1e-3)


def test_joint_space_order_is_no_slower_than_the_cartesian_one(cell) -> None:
    poses = [spherical_pose(phi, theta, 0.4) for phi, theta in
             ((0.0, 0.8), (2.2, 1.3), (0.4, 1.4), (4.0, 0.9))]
    planner = CellPlanner(cell)
    views = [planner.realise(p) for p in poses]
    start = np.array(cell.home)
    joint = planner.order(views, start)
    cartesian, _ = order_views(np.array([v.camera.position for v in views]),
                               cell.camera_pose(start).position)
    cost, start_cost = move_time_matrix(cell, np.array([v.config for v in views]), start)
    index = [next(i for i, v in enumerate(views) if v is w) for w in joint]
    assert order_cost(cost, index, start_cost) <= order_cost(cost, cartesian, start_cost) + 1e-9
    timed_joint = cycle_time(cell, [v.config for v in joint], start)
    timed_cartesian = cycle_time(cell, [views[i].config for i in cartesian], start)
    assert timed_joint.motion_time <= timed_cartesian.motion_time + 1e-6
    # a multi-view plan (SL: one pose per RoI) comes back in that order
    request = PlanningRequest(state=np.zeros((0, 4)))
    planned = CellPolicy(Fixed(poses), cell).plan_realised(request)
    assert [v.requested for v in planned] == [w.requested for w in joint]


def test_inspect_under_a_cell_end_to_end(tmp_path, capsys) -> None:
    code = viewplan(["inspect", "--backend", "core", "--policy", "heuristic", "--budget", "3",
                     "--cell", "default", "--report-dir", str(tmp_path), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    cell = summary["cell"]
    assert cell["name"] == "ur5_turntable" and cell["views"] == summary["num_views"] == 3
    assert cell["cycle_time_s"] == pytest.approx(cell["motion_time_s"] + cell["capture_time_s"],
                                                abs=2e-3)
    assert cell["joint_path_length_rad"] > 0 and "reachable_coverage" in cell
    assert all(v["joints"] is not None for v in summary["views"])
    saved = json.loads((tmp_path / "inspection.json").read_text())
    assert saved["cell"]["cycle_time_s"] == cell["cycle_time_s"]
    assert (tmp_path / "inspection.png").stat().st_size > 10_000
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nrobot: {urdf: /nowhere/ur5.urdf}\n")
    assert viewplan(["inspect", "--backend", "core", "--cell", str(bad)]) == 2
    assert "cell file" in capsys.readouterr().err


def test_environment_under_a_cell_steps() -> None:
    config = TaskConfig.from_flat("coverage", state_points=64, gt_points=600, sensor=SENSOR)
    objects = motor_split("test", 1)
    env = InspectionEnv(objects, config, cell=Cell.default())
    obs, info = env.reset(seed=0)
    assert len(env.configs) == 1 and env.object_cell.feasible(env.episode.poses[0]).ok
    below = config.action_box.to_unit(np.array([0.4, 2.9, 0.35]))
    obs, reward, _, _, info = env.step(below)
    assert env.episode.views == 2 and len(env.configs) == 2
    assert env.object_cell.feasible(env.episode.poses[1]).ok  # taken as the cell reaches it
    strict = InspectionEnv(objects, config, cell=Cell.default(), infeasible="penalty")
    strict.reset(seed=0)
    _, reward, _, _, _ = strict.step(below)
    assert reward == pytest.approx(-strict.penalty) and strict.episode.poses[-1] is None
    assert len(strict.configs) == 1
    with pytest.raises(ValueError, match="infeasible mode"):
        InspectionEnv(objects, config, cell=Cell.default(), infeasible="ignore")


def test_evaluation_and_report_cell_vs_free(tmp_path) -> None:
    config = TaskConfig.from_flat("coverage", state_points=128, gt_points=600, sensor=SENSOR)
    cell = load_cell("default")
    objects = motor_split("test", 1)
    limits = Limits(config, str(tmp_path), time_limit=20, cell=cell)
    result = evaluate_policy("greedy", objects, config, 1, limits=limits, cell=cell)
    row = result["rows"][0]
    assert row["reachable_coverage"] <= row["free_space_reachable_coverage"] + 1e-9
    assert 0 < row["feasible_candidates"] < row["candidates"]
    assert row["cycle"]["cycle_time_s"] > row["cycle"]["capture_time_s"] > 0
    assert result["mean_coverage_short_of_reachable"] <= 2.0  # the bar for greedy
    with pytest.raises(ValueError, match="same cell"):
        evaluate_policy("greedy", objects, config, 1, limits=limits)
    out = tmp_path / "cell_coverage.json"
    report = cell_report({"test_motors": objects}, ["greedy", "random"], config, cell,
                         {"test_motors": 1}, out, cache_dir=str(tmp_path), time_limit=20)
    data = report["sets"]["test_motors"]
    assert set(data["policies"]) == {"greedy", "random"}
    assert data["policies"]["random"]["free"]["executable_share"] < 1.0
    assert data["greedy_within_tolerance"] is True
    table = out.with_suffix(".md").read_text()
    assert table.count("| test_motors |") == 5  # two rows per policy and the verdict
    assert (tmp_path / "cell_coverage_test_motors.png").stat().st_size > 10_000
    assert json.loads(out.read_text())["cell"] == "ur5_turntable"


def test_planner_plans_feasible_views_and_keeps_its_cell(make_graph, sphere_path,
                                                         tmp_path) -> None:
    graph = make_graph({"mesh": sphere_path, "policy": "random", "cell": "default",
                        **FAST_TRACKER}, TrackerNode, PlannerNode)
    planner = graph.nodes[1]
    assert isinstance(planner.policy, CellPolicy)
    _capture_into_tracker(graph, sphere_path)
    body = Cell.default().with_object(load_object(str(sphere_path))[0])
    for _ in range(3):
        plan = graph.next_view()
        assert plan.header.frame_id == ifc.WORLD_FRAME and len(plan.poses) == 1
        assert body.feasible(msg_to_pose(plan.poses[0].pose)).ok
    bad = tmp_path / "bad_cell.yaml"
    bad.write_text(Cell.default().path.read_text().replace(
        "rpy: [0.0, 0.0, 0.0]}   # camera_optical", "rpy: [0.0, 9.0, 0.0]}   # camera_optical"))
    for value in (str(bad), str(tmp_path / "missing.yaml")):
        result = planner.set_parameters([Parameter("cell", value=value)])[0]
        assert not result.successful and "cell" in result.reason
        assert planner.get_parameter("cell").value == "default"
        assert isinstance(planner.policy, CellPolicy)
    assert "camera.hand_eye.rpy" in planner.set_parameters(
        [Parameter("cell", value=str(bad))])[0].reason
    assert planner.set_parameters([Parameter("cell", value="")])[0].successful
    assert not isinstance(planner.policy, CellPolicy)  # free space again


def test_planner_with_a_bad_cell_does_not_start(ros_domain, tmp_path) -> None:
    from test_nodes_inprocess import Graph

    graph = Graph(ros_domain, {"cell": str(tmp_path / "missing.yaml")})
    try:
        with pytest.raises(InvalidParameterValueException, match="cell file not found"):
            graph.add(PlannerNode)
    finally:
        graph.close()
