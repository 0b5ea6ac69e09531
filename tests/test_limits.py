"""Evaluation against the limit: every episode's optimum, views over it, unreachable targets,
and the limits report (JSON, table, plot with the optimum as the floor)."""
from __future__ import annotations

import json

import pytest

from viewplan_ros.core.inspection import TaskConfig
from viewplan_ros.learning.evaluation import Limits, evaluate_policy
from viewplan_ros.learning.limits import limits_report
from viewplan_ros.learning.objects import motor_split
from test_visibility import COVERAGE, SENSOR


@pytest.fixture(scope="module")
def config() -> TaskConfig:
    return TaskConfig.from_flat("coverage", state_points=256, sensor=SENSOR,
                                gt_points=COVERAGE.gt_points)


@pytest.fixture(scope="module")
def limits(config, tmp_path_factory) -> Limits:
    return Limits(config, str(tmp_path_factory.mktemp("caches")), time_limit=20)


def test_every_episode_gets_its_optimum_and_no_policy_beats_it(config, limits) -> None:
    objects = motor_split("test", 2)
    for name in ("greedy", "heuristic"):
        result = evaluate_policy(name, objects, config, 2, limits=limits)
        assert result["unreachable_episodes"] == 0 and result["reachable_episodes"] == 2
        for row in result["rows"]:
            assert row["target_reachable"] and row["optimum_proven"]
            assert row["free_optimum_views"] <= row["optimum_views"]
            if row["success"]:  # the optimum is a floor: no plan that reached it was shorter
                assert row["views"] >= row["optimum_views"]
                assert row["views_over_optimum"] == row["views"] - row["optimum_views"]
        assert result["mean_views_over_optimum"] >= 0
    assert len(limits.cached_objects) == 2  # one cache per object, shared by both policies


def test_greedy_builds_the_cache_it_plans_on_whatever_the_folder_held(
        config, limits, tmp_path) -> None:
    """Without --optimum greedy still plans on each object's full cache, built where missing:
    not on its coarser fallback scan (3.84 views on 160 validation parts; the caches 3.52)."""
    objects = motor_split("test", 1)
    built = []
    alone = evaluate_policy("greedy", objects, config, 2, cache_dir=str(tmp_path),
                            cache_progress=lambda name, done, total: built.append(name))
    assert len(list(tmp_path.glob("*.npz"))) == 1 and set(built) == {objects[0].name}
    with_limits = evaluate_policy("greedy", objects, config, 2, limits=limits)
    assert [r["actions"] for r in alone["rows"]] == [r["actions"] for r in with_limits["rows"]]
    again = evaluate_policy("greedy", objects, config, 2, cache_dir=str(tmp_path))
    assert again["rows"] == alone["rows"]  # read back, not rebuilt


def test_targets_no_plan_reaches_within_the_budget_are_reported_apart(config, limits) -> None:
    tight = config.with_budget(2)  # the optimum needs 3 or more views on these motors
    result = evaluate_policy("heuristic", motor_split("test", 1), tight, 2,
                             limits=Limits(tight, limits.cache_dir, 20))
    assert result["unreachable_episodes"] == 2 and result["reachable_episodes"] == 0
    assert result["success_rate_reachable"] is None and result["success_rate"] == 0.0
    assert all(not r["target_reachable"] for r in result["rows"])


def test_limits_report_writes_json_table_and_plots(config, limits, tmp_path) -> None:
    out = tmp_path / "limits.json"
    report = limits_report({"test_motors": motor_split("test", 2)}, ["greedy", "random"],
                           config, {"test_motors": 2}, out, cache_dir=limits.cache_dir)
    saved = json.loads(out.read_text())
    assert saved["sets"]["test_motors"]["policies"].keys() == {"greedy", "random"}
    objects = saved["sets"]["test_motors"]["objects"]
    assert len(objects) == 2 and all(o["optimum_proven"] for o in objects.values())
    table = out.with_suffix(".md").read_text()
    assert table.count("| test_motors |") == 2
    # the state size the figures depend on is said, in the file and in the table
    assert saved["state_points"] == config.state_points == 256
    assert f"V2 state of {config.state_points} points" in table
    assert (tmp_path / "limits_test_motors.png").stat().st_size > 10_000
    assert report["sets"]["test_motors"]["policies"]["greedy"]["mean_views_over_optimum"] >= 0


def test_roi_episodes_get_the_optimum_of_their_own_rois(tmp_path) -> None:
    config = TaskConfig.from_flat("roi", n_rois=2, roi_points=40, state_points=128,
                                  sensor=SENSOR.with_range(0.15, 0.30), gt_points=600)
    limits = Limits(config, str(tmp_path), time_limit=20)
    result = evaluate_policy("heuristic", motor_split("test", 1), config, 2, limits=limits)
    rows = result["rows"]
    assert all(r["candidates"] == 1440 for r in rows)  # look-at and off-centre aims
    assert all(r["free_optimum_views"] == r["optimum_views"] for r in rows)  # no fixed view
    assert all(1 <= r["optimum_views"] <= r["views"] or not r["success"] for r in rows)
    assert len(limits.cached_objects) == 1


def test_roi_first_view_is_judged_against_the_best_single_candidate(tmp_path) -> None:
    """best_first_view_roi_coverage: the most of the RoIs any one candidate sees (SL's
    single-shot metric at its limit); greedy on the same cache takes that very view first."""
    config = TaskConfig.from_flat("roi", n_rois=1, roi_points=40, state_points=128,
                                  sensor=SENSOR.with_range(0.15, 0.30), gt_points=600)
    limits = Limits(config, str(tmp_path), time_limit=20)
    objects = motor_split("test", 1)
    greedy = evaluate_policy("greedy", objects, config, 2, limits=limits)
    heuristic = evaluate_policy("heuristic", objects, config, 2, limits=limits)
    for g, h in zip(greedy["rows"], heuristic["rows"]):
        assert 0.0 < g["best_first_view_roi_coverage"] <= 100.0
        assert g["first_view_roi_coverage"] == pytest.approx(g["best_first_view_roi_coverage"],
                                                             abs=0.01)
        assert h["best_first_view_roi_coverage"] == g["best_first_view_roi_coverage"]
    assert greedy["mean_best_first_view_roi_coverage"] == pytest.approx(
        greedy["mean_first_view_roi_coverage"], abs=0.01)
    out = tmp_path / "limits_roi.json"
    report = limits_report({"test_motors": objects}, ["greedy"], config, {"test_motors": 2}, out,
                           cache_dir=str(tmp_path))
    best = report["sets"]["test_motors"]["policies"]["greedy"]["mean_best_first_view_roi_coverage"]
    assert best == greedy["mean_best_first_view_roi_coverage"]
    assert f"({best:.1f} %) |" in out.with_suffix(".md").read_text()


def test_an_interrupted_report_leaves_the_earlier_one_whole(config, limits, tmp_path,
                                                           monkeypatch) -> None:
    """Ctrl-C in the second set: the first set's files had been written over the earlier
    report's (which kept its old table and second set), or left alone without a table, and
    the same command was then refused for them."""
    from viewplan_ros.learning import limits as limits_module

    sets = {"test_motors": motor_split("test", 1), "other_motors": motor_split("test", 1)}
    out = tmp_path / "limits.json"
    limits_report(sets, ["random"], config, {"test_motors": 1, "other_motors": 1}, out,
                  cache_dir=limits.cache_dir)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert len(before) == 6  # the report, its table, two files per set
    real, calls = limits_module.evaluate_policy, []

    def stopped(*args, **kwargs):
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(limits_module, "evaluate_policy", stopped)
    with pytest.raises(KeyboardInterrupt):
        limits_report(sets, ["heuristic"], config, {"test_motors": 1, "other_motors": 1}, out,
                      cache_dir=limits.cache_dir)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no .part left
