"""One place for each thing: the policy registry, the task built from flat values, the CLI."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from viewplan_ros.cli import build_parser
from viewplan_ros.cli.common import task_from_args
from viewplan_ros.core.inspection import (
    COVERAGE_MAX_RADIUS, ROI_GT_POINTS, ROI_MAX_RADIUS, STATE_POINTS, InspectionEpisode,
    TaskConfig,
)
from viewplan_ros.core.policies import (
    POLICIES, POLICY_NAMES, HeuristicPolicy, PlanningRequest, PolicyOptions, make_policy,
)
from viewplan_ros.core.reward import roi_view_budget
from viewplan_ros.core.sensor import ROI_RANGE, SensorModel
from viewplan_ros.nodes.graph_params import load_params_file, params_file

REPO = Path(__file__).resolve().parent.parent


def _choices(*argv: str) -> tuple:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[argv[0]]
    return tuple(next(a for a in sub._actions if a.dest == argv[1]).choices)


def test_policy_names_exist_once_and_every_front_end_offers_them() -> None:
    assert POLICY_NAMES == tuple(POLICIES)
    assert _choices("inspect", "policy") == POLICY_NAMES
    assert _choices("evaluate", "policy") == POLICY_NAMES
    assert _choices("bench", "policy") == POLICY_NAMES
    with pytest.raises(ValueError, match="telepathy.*rl"):
        make_policy("telepathy")


def test_every_serving_choice_is_an_option_some_policy_reads() -> None:
    """The CLI refuses a serving choice no chosen policy reads by asking the registry; a
    name there that PolicyOptions lacks would never reach a policy."""
    from dataclasses import fields

    from viewplan_ros.core.policies import SERVING_OPTIONS, serving_readers

    assert set(SERVING_OPTIONS) <= {f.name for f in fields(PolicyOptions)}
    assert {o for e in POLICIES.values() for o in e.serving} == set(SERVING_OPTIONS)
    assert serving_readers("critic_draws") == ("rl",) and serving_readers("sl_mode") == ("sl",)


def test_evaluate_and_limits_send_the_state_the_tracker_node_sends() -> None:
    """They measure what the nodes serve: the same V2 state size unless told otherwise
    (it was 512 against the tracker's 2048, and nbv's surface gate plans differently)."""
    for task in ("coverage", "roi"):
        assert load_params_file(params_file(task))["tracker_node"]["state_points"] == (
            STATE_POINTS)
    assert TaskConfig().state_points == TaskConfig.from_flat("roi").state_points == STATE_POINTS
    parser = build_parser()
    for command in ("evaluate", "limits"):
        assert task_from_args(parser.parse_args([command])).state_points == STATE_POINTS
        args = parser.parse_args([command, "--state-points", "512"])
        assert task_from_args(args).state_points == 512


def test_registry_builds_every_mesh_free_policy_and_says_what_greedy_needs() -> None:
    for name, entry in POLICIES.items():
        if entry.needs_scanner or entry.needs_checkpoint:
            continue
        assert make_policy(name, PolicyOptions(seed=1)).name == name
    with pytest.raises(ValueError, match="scanner"):
        make_policy("greedy")


def test_heuristic_reset_forgets_the_last_inspection() -> None:
    rng = np.random.default_rng(0)
    xyz = rng.normal(size=(400, 3)) * 0.05
    state = np.column_stack([xyz, -np.ones(len(xyz))])
    request = PlanningRequest(state=state)
    policy = HeuristicPolicy()
    first = policy.plan(request)[0].position
    second = policy.plan(request)[0].position  # the same unseen points: a revisit counts less
    assert not np.allclose(first, second)
    policy.reset()
    np.testing.assert_allclose(policy.plan(request)[0].position, first)


def test_planning_requests_refuse_non_finite_input_by_name() -> None:
    state = np.column_stack([np.random.default_rng(0).normal(size=(32, 3)), -np.ones(32)])
    PlanningRequest(state=state, start_position=np.zeros(3))  # fine
    PlanningRequest(state=np.zeros((0, 4)))  # no state yet: fine
    broken = state.copy()
    broken[[3, 7], 1] = [np.nan, np.inf]
    with pytest.raises(ValueError, match="2 of 32 rows with NaN or inf"):
        PlanningRequest(state=broken)
    with pytest.raises(ValueError, match="start_position must be finite"):
        PlanningRequest(state=state, start_position=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="centre must be finite"):
        PlanningRequest(state=state, centre=np.array([np.inf, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        PlanningRequest(state=np.zeros(4))


def test_task_from_flat_values_has_the_task_defaults() -> None:
    roi = TaskConfig.from_flat("roi", n_rois=3, gt_points=0, max_views=0)
    assert (roi.sensor.near, roi.sensor.far) == ROI_RANGE
    assert roi.max_radius == ROI_MAX_RADIUS and roi.initial_view is None
    assert roi.coverage.gt_points == ROI_GT_POINTS
    assert roi.reward.max_views == roi_view_budget(3) == 8
    coverage = TaskConfig.from_flat("coverage", max_views=None, target_coverage=None)
    assert coverage == TaskConfig()
    assert coverage.max_radius == COVERAGE_MAX_RADIUS
    custom = TaskConfig.from_flat("roi", sensor=SensorModel(near=0.1, far=0.2), max_views=2,
                                  target_coverage=80.0)
    assert (custom.sensor.near, custom.reward.max_views, custom.reward.target_coverage) == (
        0.1, 2, 80.0)
    for bad in ({"max_views": -1}, {"target_coverage": 0.0}, {"n_rois": 0}):
        with pytest.raises(ValueError):
            TaskConfig.from_flat("roi", **bad)
    with pytest.raises(ValueError, match="unknown task"):
        TaskConfig.from_flat("survey")


def test_episode_says_whether_its_rois_were_given(sphere) -> None:
    from viewplan_ros.core.coverage import CoverageConfig, GroundTruth

    truth = GroundTruth.from_mesh(sphere, CoverageConfig(gt_points=300))
    config = TaskConfig.roi_task(1, 20, state_points=64)
    assert not InspectionEpisode(truth, config).rois_given
    given = InspectionEpisode(truth, config, rois=[np.arange(10)])
    assert given.rois_given
    given.reset(seed=3)
    assert list(given.rois[0]) == list(range(10))


def test_evaluate_refuses_no_episodes_and_policies_outside_their_task() -> None:
    from viewplan_ros.learning.evaluation import evaluate_policy
    from viewplan_ros.learning.objects import motor_split

    objects = motor_split("test", 1)
    with pytest.raises(ValueError, match="at least one episode"):
        evaluate_policy("heuristic", objects, TaskConfig(), 0)
    with pytest.raises(ValueError, match="roi"):
        evaluate_policy("sl", objects, TaskConfig(), 1)


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--episodes", "0"], "must be >= 1"),
    (["evaluate", "--budget", "-2"], "must be >= 1"),
    (["inspect", "--backend", "core", "--budget", "0"], "must be >= 1"),
    (["inspect", "--policy", "telepathy"], "invalid choice"),
    (["inspect", "--target", "nan"], "must lie in (0, 100]"),
    (["inspect", "--task", "roi", "--n-rois", "0"], "must be >= 1"),
    (["generate-motors", "--count", "0", "--out", "x"], "must be >= 1"),
    (["evaluate", "--seed", "-3"], "--seed: must be a whole number in [0, 2147483647]"),
    (["evaluate", "--policy-seed", "-1"], "--policy-seed: must be a whole number in [0,"),
    (["train", "--config", "sac_coverage_demo.yaml", "--seed", "-1"],
     "--seed: must be a whole number in [0,"),
    (["inspect", "--motor-seed", "-2"], "--motor-seed: must be a whole number in [0,"),
    (["inspect", "--motor-seed", "4294967296"],
     "--motor-seed: must be a whole number in [0, 4294967295]"),
    (["evaluate", "--motor-set", "-1"], "--motor-set: must be a whole number in [0,"),
    (["evaluate", "--policy", "sl", "--task", "roi", "--checkpoint", "/nowhere/model.pt"],
     "--checkpoint is read by rl and nbv, not by sl (sl takes --checkpoint-sl)"),
    (["evaluate", "--policy", "random", "--checkpoint", "/nowhere/policy.pt"],
     "--checkpoint is read by rl and nbv, not by random"),
    (["evaluate", "--policy", "rl", "--checkpoint-sl", "/nowhere/model.pt"],
     "--checkpoint-sl is read by sl only, not by rl"),
    (["plot", "--evals", "viewplan_ros/checkpoints/reports/limits.json", "--out",
      "/nowhere/plot.png"], "limits.json is not an 'evaluate --out' result (no policy"),
    (["evaluate", "--policy", "heuristic", "--out", "tests"], "tests is a folder; give a file"),
    (["evaluate", "--policy", "heuristic", "--out", "README.md/result.json"],
     "README.md is a file, not a folder"),
    (["inspect", "--backend", "core", "--report-dir", "README.md"],
     "README.md is a file, not a folder"),
    (["evaluate", "--policy", "heuristic", "--out", "/proc/vp/result.json"],
     "/proc/vp: nothing can be written in /proc"),  # refused before the episodes
    (["inspect", "--backend", "core", "--report-dir", "/proc/vp_report"],
     "/proc/vp_report: nothing can be written in /proc"),
    (["plot", "--evals", "viewplan_ros/checkpoints/reports/limits.json", "--out",
      "figure.xyz"], "figure.xyz: matplotlib writes no '.xyz' figure; use one of"),
    (["limits", "--motors", "1", "--parts", "0", "--policy", "heuristic", "--out", "lim/r.md"],
     "lim/r.md would be written twice (the JSON report at lim/r.md, its table at lim/r.md)"),
    (["evaluate", "--policy", "heuristic", "--overwrite"],
     "--overwrite replaces an --out file; none given"),
    (["inspect", "--backend", "core", "--overwrite"],
     "--overwrite replaces a --report-dir report; none given"),
    (["evaluate", "--task", "roi", "--policy", "rl", "--checkpoint",
      "viewplan_ros/checkpoints/sac_coverage_demo"],
     "sac_coverage_demo was trained for the coverage task, not roi"),
    (["inspect", "--backend", "core", "--params", "x.yaml", "--log-dir", "logs"],
     "--params, --log-dir only apply to --backend graph"),
    (["inspect", "--n-rois", "2"], "--n-rois and --roi-points apply to --task roi"),
    (["inspect", "--critic-draws", "0"], "--critic-draws: must be >= 1"),
    # options the chosen policy does not read: refused, not ignored
    (["inspect", "--backend", "core", "--policy", "heuristic", "--checkpoint",
      "/nowhere/policy.pt"], "--checkpoint is read by rl, sl and nbv, not by heuristic"),
    (["inspect", "--policy", "greedy", "--action-mode", "critic"],
     "--action-mode is read by rl, not by greedy"),
    (["inspect", "--policy", "nbv", "--sl-mode", "aim"], "--sl-mode is read by sl, not by nbv"),
    (["inspect", "--policy", "heuristic", "--rl-stall", "10", "0.5"],
     "--rl-stall is read by rl, not by heuristic"),
    (["evaluate", "--policy", "heuristic", "--policy", "nbv", "--critic-draws", "64"],
     "--critic-draws is read by rl, not by heuristic, nbv"),
    (["evaluate", "--policy", "heuristic", "--rl-stall", "10", "0.5"],
     "--rl-stall is read by rl, not by heuristic"),
    (["inspect", "--backend", "core", "--policy", "rl", "--critic-draws", "5000"],
     "critic draws must be a whole number in [1, 1024], got 5000"),
    (["evaluate", "--policy", "rl", "--action-mode", "mean", "--critic-draws", "64"],
     "64 critic draws given, but"),
    (["inspect", "--backend", "core", "--policy", "rl", "--rl-stall", "95", "0.01"],
     "stall rule: cone 95.0 deg must lie in [0, 90)"),
])
def test_cli_refuses_counts_below_one_with_the_reason(argv, message) -> None:
    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", *argv], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_plot_checks_the_file_it_writes(tmp_path) -> None:
    """``--out fig`` is written as fig.png: that is the name checked (a folder fig.png made
    savefig fail after the work)."""
    (tmp_path / "fig.png").mkdir()
    evaluation = REPO / "viewplan_ros/checkpoints/reports/limits_test_motors.json"
    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", "plot", "--evals",
                          str(evaluation), "--out", str(tmp_path / "fig")], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and f"{tmp_path / 'fig.png'} is a folder" in out.stderr, out


def test_evaluate_limits_and_plot_refuse_to_replace_a_result_unless_asked(tmp_path) -> None:
    """A result that exists is refused by name before any work (no progress shown), and
    stays as it was; limits' default --out is the shipped report, so a bare run in a clone
    must not replace it (the CLI runs here in a folder that has stand-ins for two of its
    files at that path). --overwrite: test_learning."""
    reports = tmp_path / "viewplan_ros" / "checkpoints" / "reports"
    reports.mkdir(parents=True)
    evaluation = REPO / "viewplan_ros/checkpoints/reports/limits_test_motors.json"
    kept = {reports / name: f"kept {name}" for name in (
        "limits.md", "limits_test_motors.png", "result.json", "figure.png", "inspection.json")}
    for path, text in kept.items():
        path.write_text(text)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    for argv, message in (
            (["evaluate", "--policy", "heuristic", "--out", str(reports / "result.json")],
             "result.json already exists: give another --out or --overwrite to replace"),
            (["limits", "--motors", "1", "--parts", "0"],
             "viewplan_ros/checkpoints/reports/limits.md, viewplan_ros/checkpoints/reports/"
             "limits_test_motors.png already exist: give another --out or --overwrite"),
            (["plot", "--evals", str(evaluation), "--out", str(reports / "figure.png")],
             "figure.png already exists: give another --out or --overwrite"),
            # matplotlib writes "figure" as figure.png: the file checked is that one
            (["plot", "--evals", str(evaluation), "--out", str(reports / "figure")],
             "figure.png already exists: give another --out or --overwrite"),
            # an earlier inspection's report was replaced after the inspection
            (["inspect", "--backend", "core", "--policy", "heuristic", "--report-dir",
              str(reports)], "inspection.json already exists: give another --report-dir or")):
        out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", *argv], cwd=tmp_path,
                             env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 2 and message in out.stderr, (argv, out.stderr)
        assert out.stdout == "" and "episode" not in out.stderr, (argv, out)  # no work begun
    assert {p: p.read_text() for p in reports.iterdir()} == kept


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "--policy", "heuristic", "--motors", "2", "--mesh", "prat.stl"],
     "mesh file not found: prat.stl"),  # not when an episode first draws it
    (["cache", "build", "--motors", "2", "--mesh", "tests"], "mesh path is not a file: tests"),
    (["evaluate", "--policy", "random", "--policy", "sl", "--episodes", "2"],
     "policy 'sl' plans only the roi task, not 'coverage'"),
    (["evaluate", "--policy", "random", "--policy", "rl", "--checkpoint", "/nowhere/x.pt",
      "--episodes", "2"], "checkpoint not found: /nowhere/x.pt"),
])
def test_cli_refuses_what_it_would_fail_on_later_before_any_work(argv, message) -> None:
    """A bad mesh or a policy that cannot run is named before the first episode or cache
    (no progress shown), not after the work before it."""
    out = subprocess.run([sys.executable, "-m", "viewplan_ros.cli", *argv], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert out.stderr.splitlines() == [next(line for line in out.stderr.splitlines()
                                            if message in line)], out.stderr  # no progress
