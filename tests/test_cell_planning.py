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
    CellPlanner, CellPolicy, FeasibleCandidates, NoFeasibleView, ViewSearch, cell_digest,
    cell_scanner, cycle_time, load_cell, move_time_matrix, reachable_coverage,
)
from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.core.objects import load_object
from viewplan_ros.core.policies import GreedyPolicy, PlanningRequest, Policy
from viewplan_ros.core.poses import INITIAL_VIEW, CameraPose, spherical_pose
from viewplan_ros.core.scanner import Scanner
from viewplan_ros.core.trajectory import order_cost, order_views
from viewplan_ros.core.visibility import build_cache, cache_key, find_caches, object_key
from viewplan_ros.learning.envs import InspectionEnv
from viewplan_ros.learning.evaluation import Limits, evaluate_policy
from viewplan_ros.learning.limits import cell_report
from viewplan_ros.learning.objects import motor_split
from viewplan_ros.nodes import interfaces as ifc
from viewplan_ros.nodes.conversions import msg_to_pose
from viewplan_ros.nodes.graph_params import graph_parameters
from viewplan_ros.nodes.planner_node import PlannerNode
from viewplan_ros.nodes.scanner_node import ScannerNode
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


def _look_at(position, target) -> CameraPose:
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return CameraPose(np.asarray(position, float), np.stack([x, np.cross(z, x), z], axis=1))


def _crosses(body, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Which segments origin -> point pass through the closed mesh ``body`` (sampled)."""
    t = np.linspace(0.02, 0.98, 60)
    samples = origin + t[None, :, None] * (points - origin)[:, None, :]
    return body.contains(samples.reshape(-1, 3)).reshape(len(points), -1).any(axis=1)


def test_the_turntable_hides_what_it_covers() -> None:
    """Known answer: a camera below the plate top (above the table top) looking up at the
    default motor's underside sees it in free space and sees none of it through the plate
    under the cell; whatever it still sees is in plain sight, and exactly what free space
    shows at those pixels. The ground truth is the object's alone in both."""
    motor, _ = load_object()
    cell = Cell.default().with_object(motor)
    occluders = cell.occluders()
    plate_top = occluders.bounds[1, 2]
    assert plate_top == pytest.approx(motor.vertices[:, 2].min())
    view = _look_at([0.38, 0.0, plate_top - 0.06], [0.0, 0.0, plate_top])
    assert (cell.object_pose_cell() @ np.append(view.position, 1.0))[2] > cell.table_top
    free = Scanner(motor).scan(view)
    inside = cell_scanner(cell, motor).scan(view)
    underside = free.points[:, 2] < plate_top + 0.005
    assert underside.sum() > 100                               # free space: seen
    assert not np.any(inside.points[:, 2] < plate_top + 0.005)  # cell: hidden by the plate
    assert 0 < inside.num_points < free.num_points
    # the points it keeps are the same pixels' free-space points, none behind the plate
    shared = np.isin(free.pixel_index, inside.pixel_index)
    assert np.array_equal(free.pixel_index[shared], inside.pixel_index)
    np.testing.assert_array_equal(free.points[shared], inside.points)
    assert not _crosses(occluders, view.position, inside.points[::50]).any()
    assert _crosses(occluders, view.position, free.points[underside][::5]).all()
    assert np.all(np.isnan(inside.depth.reshape(-1)[free.pixel_index[~shared]]))
    # a camera inside the turntable sees nothing at all
    assert cell_scanner(cell, motor).scan(_look_at([0.0, 0.05, plate_top - 0.06],
                                                   [0.0, 0.0, 0.0])).num_points == 0


def test_caches_under_the_cell_are_apart_from_free_space(motor, cell, cache, cache_dir,
                                                         feasible) -> None:
    """A cache among the cell's occluders has its own key and file (free-space keys are what
    they always were), the same ground truth, and sees a subset of what free space sees;
    both share one feasible mask (the same candidate views)."""
    occluders = cell.occluders()
    under = build_cache(motor, SENSOR, COVERAGE, SPEC, cache_dir=cache_dir,
                        occluders=occluders)
    assert under.key != cache.key and under.key == cache_key(motor, SENSOR, COVERAGE, 0, SPEC,
                                                             occluders)
    assert cache.key == cache_key(motor, SENSOR, COVERAGE, 0, SPEC)
    assert object_key(motor, SENSOR) != object_key(motor, SENSOR, occluders)
    assert [c.key for c in find_caches(motor, SENSOR, cache_dir)] == [cache.key]
    assert [c.key for c in find_caches(motor, SENSOR, cache_dir, occluders)] == [under.key]
    np.testing.assert_array_equal(under.gt_points, cache.gt_points)
    np.testing.assert_array_equal(under.views, cache.views)
    assert np.all(under.bits & ~cache.bits == 0)     # nothing seen that free space misses
    assert under.union().sum() < cache.union().sum()  # the underside on the plate is gone
    mask = feasible.mask(cache)
    masks = set(cache_dir.glob("feasible_*.npy"))
    assert len(masks) == 1
    again = FeasibleCandidates(cell, motor, cache_dir).mask(under)
    assert np.array_equal(again, mask)
    assert set(cache_dir.glob("feasible_*.npy")) == masks   # read, not computed again
    assert reachable_coverage(under, mask) < reachable_coverage(cache, mask)
    # the mask's key: the cell's content and the object, not where the files lie
    copy = cache_dir / "copy" / "cell.yaml"
    copy.parent.mkdir(exist_ok=True)
    copy.write_text(Cell.default().path.read_text())
    assert cell_digest(Cell.load(copy), motor) == cell_digest(cell, motor)
    assert "file://" not in cell.fingerprint() and cell_digest(cell) != cell_digest(cell, motor)


def test_free_space_cache_keys_are_what_they_were() -> None:
    """The occluders are only in the keys of caches under a cell: a free-space key is the
    one computed before they existed (pinned), so every cache on disk stays valid."""
    import trimesh

    from viewplan_ros.core.coverage import CoverageConfig
    from viewplan_ros.core.sensor import SensorModel
    from viewplan_ros.core.visibility import CandidateSpec

    box = trimesh.creation.box((0.1, 0.2, 0.3))
    assert object_key(box, SensorModel()) == (
        "91335b3a560ecdc718799c12c073a66bc6e489606b3940de7521e46f80e77c86")
    assert cache_key(box, SensorModel(), CoverageConfig(), 0, CandidateSpec()) == (
        "65082e1c80274bd870ea3f58281801f97058206f2bbfb80bed04f4ef9838bfbe")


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
    # which candidate it is, found by its pose: feasible, and no feasible one gains more
    gains = cache.gains(wanted)
    chosen = [i for i in range(len(cache))
              if np.allclose(cache.pose(i).position, pose.position, atol=1e-9)
              and np.allclose(cache.pose(i).rotation, pose.rotation, atol=1e-9)]
    assert chosen and all(mask[i] for i in chosen)
    assert gains[chosen[0]] == max(gains[i] for i in range(len(cache)) if mask[i])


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


def test_order_by_cost_beyond_the_exact_size_is_near_the_brute_force_optimum() -> None:
    """Above EXACT_ORDER_MAX elements order_by_cost runs 2-opt: never worse than its seed,
    and on these 8 elements within 5 % of the optimum by brute force."""
    import itertools

    from viewplan_ros.core.trajectory import EXACT_ORDER_MAX, order_by_cost

    rng = np.random.default_rng(3)
    n = EXACT_ORDER_MAX + 1
    points = rng.uniform(-1.0, 1.0, (n, 3))
    cost = np.linalg.norm(points[:, None] - points[None], axis=2) * (1.0 + rng.uniform(
        0.0, 0.3, (n, n)))   # asymmetric, as move times are
    start_cost = rng.uniform(0.5, 1.5, n)
    seed = list(rng.permutation(n))
    order, total = order_by_cost(cost, start_cost, seeds=(seed,))
    assert sorted(order) == list(range(n))
    assert total == pytest.approx(order_cost(cost, order, start_cost))
    assert total <= order_cost(cost, seed, start_cost) + 1e-9
    best = min(order_cost(cost, list(p), start_cost) for p in itertools.permutations(range(n)))
    assert best <= total <= 1.05 * best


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


def test_inspect_names_the_command_that_builds_its_cell_cache(sphere_path, tmp_path, capsys,
                                                              monkeypatch) -> None:
    """Without the cache its cell figures need, inspect prints the cache build command; that
    command builds exactly the cache the next inspection reads."""
    monkeypatch.setenv("VIEWPLAN_CACHE", str(tmp_path / "caches"))
    argv = ["inspect", "--backend", "core", "--policy", "heuristic", "--budget", "2",
            "--mesh", str(sphere_path), "--cell", "default"]
    assert viewplan(argv) == 0
    line = next(t for t in capsys.readouterr().out.splitlines() if t.startswith("cell "))
    assert "reachable coverage unknown" in line
    command = line.split("occluders; ")[1].split(" builds it")[0].split()
    assert command[:3] == ["viewplan", "cache", "build"] and str(sphere_path) in command
    assert viewplan(command[1:] + ["--json"]) == 0
    capsys.readouterr()
    assert viewplan(argv) == 0
    line = next(t for t in capsys.readouterr().out.splitlines() if t.startswith("cell "))
    assert "reachable coverage unknown" not in line and "reachable coverage" in line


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
    # scanned among the cell's occluders; the ground truth is the free space one
    assert env.scanner.occluders is not None
    free = InspectionEnv(objects, config)
    free.reset(seed=0)
    assert free.scanner.occluders is None and free.scanner.mesh is env.scanner.mesh
    np.testing.assert_array_equal(free.episode.ground_truth.points,
                                  env.episode.ground_truth.points)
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
    assert json.loads(out.read_text())["state_points"] == config.state_points
    assert f"V2 state of {config.state_points} points" in table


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


def test_scanner_scans_in_the_cell_it_is_given(make_graph, sphere_path, tmp_path) -> None:
    """The graph gives the scanner the cell as it gives planner and robot; a cell value
    that does not load is refused with the reason and the old scanner stays."""
    params = graph_parameters("coverage", cell="default")
    assert params["scanner_node"]["cell"] == params["planner_node"]["cell"] == params[
        "robot_node"]["cell"]
    assert "cell" not in graph_parameters("coverage")["scanner_node"]
    graph = make_graph({"mesh": str(sphere_path), "cell": "default"}, ScannerNode)
    scanner = graph.nodes[0]
    assert scanner.scanner is not None and scanner.scanner.occluders is not None
    before = scanner.scanner
    result = scanner.set_parameters([Parameter("cell", value=str(tmp_path / "no.yaml"))])[0]
    assert not result.successful and "cell file not found" in result.reason
    assert scanner.scanner is before and scanner.get_parameter("cell").value == "default"
    assert scanner.set_parameters([Parameter("cell", value="")])[0].successful
    assert scanner.scanner.occluders is None  # free space again


def test_no_feasible_view_near_a_proposal_asks_the_policy_again(cell) -> None:
    """A proposal with nothing feasible near it (inside the object: every neighbour is
    too) is not an error while the policy has a next choice: it is asked again."""

    class Sequence(Policy):
        name = "sequence"

        def __init__(self, poses) -> None:
            self.poses, self.asked = list(poses), 0

        def plan(self, request: PlanningRequest):
            self.asked += 1
            return [self.poses.pop(0)]

    inside = CameraPose(np.zeros(3), np.eye(3))
    good = spherical_pose(*INITIAL_VIEW)
    inner = Sequence([inside, good])
    policy = CellPolicy(inner, cell, search=ViewSearch(max_checks=20))
    chosen = policy.plan(PlanningRequest(state=np.zeros((0, 4))))
    assert inner.asked == 2 and len(chosen) == 1
    assert np.linalg.norm(chosen[0].position) > 0.2
    stubborn = CellPolicy(Fixed([inside]), cell, search=ViewSearch(max_checks=20))
    with pytest.raises(NoFeasibleView):
        stubborn.plan(PlanningRequest(state=np.zeros((0, 4))))


def test_graph_inspection_of_rois_under_a_cell_gives_no_whole_surface_figure(sphere, capsys
                                                                             ) -> None:
    """The graph backend does not know which ground-truth points the tracker's RoIs are, so
    its RoI inspection reports the reachable coverage as unknown, saying why, never the
    whole surface's figure beside the RoIs' coverage."""
    import argparse

    from viewplan_ros.cli.inspection import _graph_cell, show_cell

    args = argparse.Namespace(cell="default", task="roi", n_rois=1, cache_dir=None)
    summary = {"cell": {"cycle_time_s": 1.0, "motion_time_s": 0.5, "capture_time_s": 0.5,
                        "joint_path_length_rad": 1.0}}
    _graph_cell(args, summary, sphere)
    assert summary["cell"]["reachable_coverage"] is None
    assert "--backend core" in summary["cell"]["reachable_unknown"]
    show_cell(summary["cell"])
    assert "reachable coverage unknown (the RoIs' share is known to the core backend only" \
        in capsys.readouterr().out  # the reason, not the cache hint
