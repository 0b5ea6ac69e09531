"""Learning inputs that are wrong or would destroy work get a clear error, never a silent
default: run folders that hold results, config typos, broken YAML, broken SL checkpoints,
and Ctrl-C in the dataset command."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from test_learning import _tiny_config as tiny_run_config
from viewplan_ros.learning.policy_io import CheckpointError
from viewplan_ros.learning.sl_dataset import load_dataset
from viewplan_ros.learning import sl_training, training
from viewplan_ros.learning.sl_training import load_regressor, train_sl
from viewplan_ros.learning.training import CONFIG_DIR, load_config, train

REPO = Path(__file__).resolve().parent.parent


def _tiny_config(steps: int = 50) -> dict:
    """test_learning's tiny run (one motor, no validation), too short for a gradient step."""
    return tiny_run_config(steps)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``folder`` with its size and modification time."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*"))}


def _old_results(run: Path) -> None:
    """What an earlier run leaves behind, plus a file of the user's own."""
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "sac_99000_steps.zip").write_bytes(b"old")
    (run / "checkpoints" / "replay_buffer.pkl").write_bytes(b"old")
    for name in ("best", "final"):
        (run / name).mkdir()
        (run / name / "policy.pt").write_bytes(b"old")
    for name in ("config.yaml", "eval.csv", "progress.csv", "monitor.monitor.csv",
                 "training.json", "events.out.tfevents.1.host.1.0"):
        (run / name).write_text("old\n")
    (run / "notes.txt").write_text("my notes\n")


# -- 1. run folders ------------------------------------------------------------------------

def test_train_refuses_a_run_folder_with_results(tmp_path) -> None:
    _old_results(tmp_path)
    before = _snapshot(tmp_path)
    with pytest.raises(ValueError, match="--resume to continue or --overwrite") as err:
        train(_tiny_config(), tmp_path, device="cpu", progress=False)
    assert type(err.value).__name__ == "RunFolderError" and str(tmp_path) in str(err.value)
    assert _snapshot(tmp_path) == before  # checked before anything is written


def test_train_overwrite_removes_only_what_a_run_writes(tmp_path) -> None:
    _old_results(tmp_path)
    train(_tiny_config(50), tmp_path, device="cpu", progress=False, overwrite=True)
    assert json.loads((tmp_path / "training.json").read_text())["timesteps"] == 50
    assert not (tmp_path / "checkpoints" / "sac_99000_steps.zip").exists()
    assert not (tmp_path / "checkpoints" / "replay_buffer.pkl").exists()
    assert not (tmp_path / "best").exists() and not (tmp_path / "eval.csv").exists()
    assert not (tmp_path / "events.out.tfevents.1.host.1.0").exists()
    assert (tmp_path / "final" / "policy.pt").read_bytes() != b"old"
    assert (tmp_path / "notes.txt").read_text() == "my notes\n"


def test_resume_without_a_checkpoint_is_an_error(tmp_path) -> None:
    (tmp_path / "notes.txt").write_text("my notes\n")
    before = _snapshot(tmp_path)
    with pytest.raises(ValueError, match="no checkpoint"):
        train(_tiny_config(), tmp_path, device="cpu", resume=True, progress=False)
    assert _snapshot(tmp_path) == before
    with pytest.raises(ValueError, match="no checkpoint"):
        train(_tiny_config(), tmp_path / "new", device="cpu", resume=True, progress=False)
    assert not (tmp_path / "new").exists()


def test_resume_with_another_config_is_refused_naming_the_keys(tmp_path) -> None:
    """A resume whose config changes the network or the seed would export a policy.yaml of
    the new config over the old weights: refused before anything is touched, naming the
    keys; the run's config.yaml stays as it was."""
    cfg = dict(_tiny_config(), eval={"every": 1000, "episodes": 4})
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "sac_50_steps.zip").write_bytes(b"a checkpoint")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    before = _snapshot(tmp_path)
    other = dict(cfg, seed=5, net_arch=[64, 64], total_timesteps=80, torch_threads=2)
    with pytest.raises(ValueError, match=r"these keys differ: net_arch, seed\. Only"):
        train(other, tmp_path, device="cpu", resume=True, progress=False)
    validated = dict(cfg, eval={"every": 500, "episodes": 8})  # best/ would mix two measures
    with pytest.raises(ValueError, match=r"these keys differ: eval\.episodes\. Only"):
        train(validated, tmp_path, device="cpu", resume=True, progress=False)
    assert _snapshot(tmp_path) == before


def test_resume_continues_the_runs_logs(tmp_path) -> None:
    """SB3 starts monitor.monitor.csv and progress.csv afresh: a resumed run kept only its
    own episodes and rows, the first run's were gone."""
    cfg = dict(_tiny_config(30), save_replay_buffer=True)
    train(cfg, tmp_path, device="cpu", progress=False)
    monitor, progress = (tmp_path / "monitor.monitor.csv").read_text(), (
        tmp_path / "progress.csv").read_text()
    assert len(monitor.splitlines()) > 2
    train(dict(cfg, total_timesteps=60), tmp_path, device="cpu", resume=True, progress=False)
    assert json.loads((tmp_path / "training.json").read_text())["timesteps"] == 60
    resumed = (tmp_path / "monitor.monitor.csv").read_text()
    assert resumed.startswith(monitor) and len(resumed.splitlines()) > len(monitor.splitlines())
    assert resumed.count("#{") == 1  # one header: rows appended, not a second file in it
    assert len(progress.splitlines()) > 1
    continued = (tmp_path / "progress.csv").read_text()
    assert continued.startswith(progress) and len(continued) > len(progress)
    (tmp_path / "monitor.monitor.csv").unlink()  # a log that is gone starts afresh, headed
    train(dict(cfg, total_timesteps=90), tmp_path, device="cpu", resume=True, progress=False)
    assert (tmp_path / "monitor.monitor.csv").read_text().startswith('#{"t_start"')


def test_a_progress_log_cut_short_is_continued_on_a_line_of_its_own(tmp_path) -> None:
    log = tmp_path / "progress.csv"
    log.write_text("a,b\n1,2\n3,")  # the last row cut short by a crash
    writer = training._ContinuedCSV(str(log))
    writer.write({"a": 5, "b": 6}, {})
    writer.close()
    assert log.read_text() == "a,b\n1,2\n3,\n5,6\n"


def test_a_resume_or_overwrite_that_cannot_start_leaves_the_folder_as_it_was(
        tmp_path) -> None:
    """A checkpoint cut short, a missing or broken config.yaml, a device or a mesh that is
    not there: each failed after the monitor log had been cut to its header (or, with
    --overwrite, after the earlier run had been removed), and the corrected rerun was then
    refused for the config.yaml the failed start had written."""
    cfg = _tiny_config(30)
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "sac_30_steps.zip").write_bytes(b"PK\x03\x04 cut short")
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    (tmp_path / "monitor.monitor.csv").write_text('#{"t_start": 1}\nr,l,t\n1.0,3,0.5\n')
    before = _snapshot(tmp_path)
    with pytest.raises(ValueError, match=r"checkpoint .*sac_30_steps\.zip does not load"):
        train(cfg, tmp_path, device="cpu", resume=True, progress=False)
    assert _snapshot(tmp_path) == before
    (tmp_path / "config.yaml").write_text("seed: [1\n")
    before = _snapshot(tmp_path)
    with pytest.raises(ValueError, match=r"run config .*config\.yaml, line 2.*not valid YAML"):
        train(cfg, tmp_path, device="cpu", resume=True, progress=False)
    (tmp_path / "config.yaml").unlink()
    with pytest.raises(ValueError, match="holds checkpoints but no config.yaml"):
        train(cfg, tmp_path, device="cpu", resume=True, progress=False)
    assert _snapshot(tmp_path) == {k: v for k, v in before.items() if k != "config.yaml"}

    old = tmp_path / "old"
    old.mkdir()
    _old_results(old)
    before = _snapshot(old)
    with pytest.raises(ValueError, match="'foo' is not a torch device"):
        train(cfg, old, device="foo", progress=False, overwrite=True)
    with pytest.raises(ValueError, match="mesh file not found: /nowhere.stl"):
        train(dict(cfg, meshes=["/nowhere.stl"]), old, device="cpu", progress=False,
              overwrite=True)
    assert _snapshot(old) == before


@pytest.mark.parametrize("change, message", [
    ({"n_envs": 0}, "n_envs must be a whole number >= 1, got 0"),
    ({"eval": {"every": 0}}, "eval.every must be a whole number >= 1"),
    ({"eval": {"episodes": 0}}, "eval.episodes must be a whole number >= 1"),
    ({"total_timesteps": -5}, "total_timesteps must be a whole number >= 1"),
    ({"seed": -1}, "seed must be a whole number >= 0"),
    ({"net_arch": "big"}, "net_arch must be a list of layer widths >= 1, got 'big'"),
    ({"meshes": "/a/teapot.stl"}, "meshes must be a list of mesh files"),
    ({"motors": {"train": "many"}}, "motors.train must be a whole number >= 0, got 'many'"),
    ({"task": {"state_points": "lots"}}, "task.state_points must be a whole number >= 1"),
    ({"task": {"target_coverage": 0}}, r"task.target_coverage must be a number in \(0, 100\]"),
    ({"bf16": "yes"}, "bf16 must be true or false"),
    ({"sac": {"learning_rate": "linear_abc"}}, "sac.learning_rate must be a number > 0 or"),
    ({"sac": {"learning_rate": True}}, "sac.learning_rate must be a number > 0 or"),
])
def test_config_values_of_the_wrong_kind_are_refused_naming_the_key(tmp_path, change: dict,
                                                                    message: str) -> None:
    """Each ended in a traceback (IndexError, ZeroDivisionError, a TypeError from torch),
    ran one character of a path at a time, or exported an untrained policy: now refused
    before anything is written, naming the key and the file."""
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"base": str(CONFIG_DIR / "sac_coverage_v2.yaml"),
                                    **change}))
    with pytest.raises(ValueError, match=f"{path}.*{message}"):
        load_config(path)
    for good in ({"sac": {"learning_rate": "linear_0.001"}}, {"ppo": {"clip_range": 0.2}},
                 {"task": {"max_views": 0}}, {"net_arch": []},
                 {"ppo": {"clip_range": "2e-1"}}):  # YAML's text for 2e-1
        training.validate_config(good, "good")
    # one reading for the check and for training: "2e-1" passed the check, then failed
    assert training._algo_kwargs({"ppo": {"clip_range": "2e-1"}}, "ppo")["clip_range"] == 0.2
    with pytest.raises(ValueError, match="ppo.clip_range must be a number > 0"):
        training.validate_config({"ppo": {"clip_range": "linear_"}}, "bad")


def test_whole_numbers_written_as_floats_are_taken_as_ints(tmp_path) -> None:
    """rl-baselines3-zoo writes step counts as 1.0e6 or !!float 1e6; they were refused (a
    float), and YAML's text 1e6 (no dot) too."""
    path = tmp_path / "zoo.yaml"
    path.write_text(f"base: {CONFIG_DIR / 'sac_coverage_v2.yaml'}\ntotal_timesteps: 1.0e6\n"
                    f"eval:\n  every: 2e3\nnet_arch: [64.0, 64]\n")
    cfg = load_config(path)
    assert (cfg["total_timesteps"], cfg["eval"]["every"], cfg["net_arch"]) == (
        1_000_000, 2000, [64, 64])
    assert all(type(v) is int for v in (cfg["total_timesteps"], cfg["eval"]["every"],
                                        *cfg["net_arch"]))
    path.write_text(f"base: {CONFIG_DIR / 'sac_coverage_v2.yaml'}\nseed: .inf\n")
    with pytest.raises(ValueError, match="seed must be a whole number >= 0, got inf"):
        load_config(path)
    path.write_text(f"base: {CONFIG_DIR / 'sac_coverage_v2.yaml'}\ntotal_timesteps: 2.5\n")
    with pytest.raises(ValueError, match="total_timesteps must be a whole number >= 1, got 2.5"):
        load_config(path)


def test_train_seed_overrides_the_config_and_is_refused_with_resume(tmp_path, monkeypatch,
                                                                    capsys) -> None:
    """``viewplan train --seed`` trains the config with another seed (the config file
    unchanged); with --resume it is refused before anything is touched: a resumed run keeps
    the seed it was started with."""
    from viewplan_ros.cli import main

    monkeypatch.setenv("VIEWPLAN_NO_TCMALLOC", "1")
    given: list[dict] = []
    monkeypatch.setattr(training, "train", lambda cfg, run_dir, **_: given.append(cfg)
                        or Path(run_dir) / "final" / "policy.pt")
    argv = ["train", "--config", "sac_coverage_demo.yaml", "--run-dir", str(tmp_path / "run"),
            "--quiet"]
    assert main(argv + ["--seed", "7"]) == 0 and main(argv) == 0
    assert [cfg["seed"] for cfg in given] == [7, load_config("sac_coverage_demo.yaml")["seed"]]
    capsys.readouterr()
    assert main(argv + ["--seed", "7", "--resume"]) == 2 and len(given) == 2
    assert "--seed starts a new run" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


# -- 2. configs ----------------------------------------------------------------------------

@pytest.mark.parametrize("text, key, hint", [
    ("total_timestep: 50\n", "total_timestep", "total_timesteps"),
    ("task: {task: coverage, state_point: 64}\n", "task.state_point", "state_points"),
    ("encoder: {name: pcn, unseen_sumary: true}\n", "encoder.unseen_sumary", "unseen_summary"),
    ("motors: {trian: 3}\n", "motors.trian", "train"),
    ("eval: {every: 10, episode: 2}\n", "eval.episode", "episodes"),
    ("sac: {learning_rat: 0.001}\n", "sac.learning_rat", "learning_rate"),
    ("ppo: {n_step: 64}\n", "ppo.n_step", "n_steps"),
    ("sac: {seed: 3}\n", "sac.seed", "top-level"),
    ("task: 5\n", "task", "mapping"),
], ids=["top", "task", "encoder", "motors", "eval", "sac", "ppo", "sac-reserved", "section"])
def test_config_typos_are_refused_with_key_hint_and_file(tmp_path, text, key, hint) -> None:
    file = tmp_path / "typo.yaml"
    file.write_text("algo: sac\n" + text)
    with pytest.raises(ValueError) as err:
        load_config(file)
    message = str(err.value)
    assert repr(key) in message and hint in message and str(file) in message, message


def test_config_typo_in_a_base_names_the_base_file(tmp_path) -> None:
    (tmp_path / "base.yaml").write_text("algo: sac\nchekpoint_every: 10\n")
    (tmp_path / "child.yaml").write_text("base: base.yaml\nseed: 1\n")
    with pytest.raises(ValueError, match=r"base\.yaml.*checkpoint_every"):
        load_config(tmp_path / "child.yaml")


SHIPPED_CONFIGS = sorted((REPO / "viewplan_ros" / "checkpoints").glob("*/config.yaml"))


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("sac_*.yaml"))
                         + sorted(CONFIG_DIR.glob("ppo_*.yaml"))
                         + [p for p in SHIPPED_CONFIGS if not p.parent.name.startswith("nbv")],
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_configs_pass(path) -> None:
    cfg = load_config(path)
    assert cfg["algo"] in ("sac", "ppo") and "base" not in cfg


@pytest.mark.parametrize("path", sorted(CONFIG_DIR.glob("nbv_*.yaml"))
                         + [p for p in SHIPPED_CONFIGS if p.parent.name.startswith("nbv")],
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_nbv_configs_pass(path) -> None:
    """The view-gain policy's configs have their own schema (learning.nbv)."""
    from viewplan_ros.learning.nbv import load_nbv_config

    cfg = load_nbv_config(path)
    assert cfg["candidates"]["directions"] > 0 and "base" not in cfg


def test_nbv_and_sl_configs_extend_a_base_as_training_configs_do(tmp_path) -> None:
    """``base:`` works for every kind of config, checked file by file: a typo names the
    file it is in, a bad or circular base is refused with the reason."""
    from viewplan_ros.learning.nbv import load_nbv_config

    (tmp_path / "more.yaml").write_text("base: %s\nparts: {train: 48}\n"
                                        % (CONFIG_DIR / "nbv_coverage.yaml"))
    cfg, shipped = load_nbv_config(tmp_path / "more.yaml"), load_nbv_config("nbv_coverage.yaml")
    assert cfg["parts"] == {**shipped["parts"], "train": 48}
    assert {k: v for k, v in cfg.items() if k != "parts"} == {
        k: v for k, v in shipped.items() if k != "parts"}
    (tmp_path / "base.yaml").write_text("epochs: 3\nbatch_sise: 8\n")
    (tmp_path / "sl.yaml").write_text("base: base.yaml\nepochs: 5\n")
    with pytest.raises(ValueError, match=r"base\.yaml.*'batch_sise'"):
        sl_training.load_sl_config(tmp_path / "sl.yaml")
    (tmp_path / "base.yaml").write_text("epochs: 3\n")
    assert sl_training.load_sl_config(tmp_path / "sl.yaml") == {"epochs": 5}
    (tmp_path / "loop.yaml").write_text("base: loop.yaml\nepochs: 5\n")
    with pytest.raises(ValueError, match="comes back to itself"):
        sl_training.load_sl_config(tmp_path / "loop.yaml")
    (tmp_path / "odd.yaml").write_text("base: [a, b]\n")
    with pytest.raises(ValueError, match="'base' must name a config file"):
        load_config(tmp_path / "odd.yaml")
    (tmp_path / "gone.yaml").write_text("base: nowhere.yaml\n")
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        load_nbv_config(tmp_path / "gone.yaml")


def test_sl_config_keys_are_checked(tmp_path) -> None:
    cfg = sl_training.load_sl_config("sl_cpu.yaml")
    assert cfg["epochs"] == 16
    with pytest.raises(ValueError, match=r"'epoch'.*'epochs'"):
        train_sl(tmp_path / "no_data", "pcn", tmp_path / "run", {"epoch": 3}, progress=False)
    assert not (tmp_path / "run").exists()
    (tmp_path / "sl.yaml").write_text("data: somewhere\nbatch_sise: 8\n")
    with pytest.raises(ValueError, match=r"sl\.yaml.*'batch_sise'.*'batch_size'"):
        sl_training.load_sl_config(tmp_path / "sl.yaml")
    # values of the wrong kind: ZeroDivisionError, a missing model.pt.part, before
    for text, message in (("batch_size: 0", "batch_size must be a whole number >= 1"),
                          ("val_fraction: 1.5", r"val_fraction must be a number in \(0, 1\)"),
                          ("epochs: -1", "epochs must be a whole number >= 1"),
                          ("phi_encoding: polar", "phi_encoding must be one of"),
                          ("head: 256", "head must be a list of layer widths")):
        (tmp_path / "sl.yaml").write_text(text + "\n")
        with pytest.raises(ValueError, match=f"sl\\.yaml: {message}"):
            sl_training.load_sl_config(tmp_path / "sl.yaml")
    # YAML reads 1e-3 (no dot) as text, which float() has always read: still a number
    (tmp_path / "sl.yaml").write_text("learning_rate: 1e-3\nhuber_delta: 2\n")
    assert sl_training.load_sl_config(tmp_path / "sl.yaml")["learning_rate"] == 0.001


@pytest.mark.parametrize("module, loader", [(training, "load_config"),
                                            (sl_training, "load_sl_config")], ids=["rl", "sl"])
def test_malformed_or_non_mapping_yaml_names_file_and_line(tmp_path, module, loader) -> None:
    loader = getattr(module, loader)
    bad = tmp_path / "broken.yaml"
    bad.write_text("algo: sac\nseed: 0\ntask: {state: v2\n")
    with pytest.raises(ValueError, match=r"broken\.yaml.*line \d+"):
        loader(bad)
    listed = tmp_path / "listed.yaml"
    listed.write_text("- algo\n- sac\n")
    with pytest.raises(ValueError, match=r"listed\.yaml.*mapping"):
        loader(listed)


# -- 3. SL checkpoints ---------------------------------------------------------------------

@pytest.mark.parametrize("text, message", [
    ("{}\n", "encoder"),
    ("- encoder\n- head\n", "mapping"),
    ("encoder: pcn\nsizes: cpu\n", "head"),
    ("head: [8]\n", "encoder"),
    ("encoder: [pcn\n", "line"),
    ("encoder: nonet\nhead: [8]\n", "nonet"),
], ids=["empty", "list", "no-head", "no-encoder", "unreadable", "unknown-encoder"])
def test_broken_sl_model_yaml_is_a_checkpoint_error(tmp_path, text, message) -> None:
    (tmp_path / "model.pt").write_bytes(b"weights")
    (tmp_path / "model.yaml").write_text(text)
    with pytest.raises(CheckpointError, match="model.yaml") as err:
        load_regressor(tmp_path / "model.pt")
    assert message in str(err.value), str(err.value)


# -- 4. Ctrl-C in `viewplan dataset` -------------------------------------------------------

#: 8 shards of 10: after the first one lands, seconds of work are left for Ctrl-C to stop
#: (with 4 a loaded machine finished the last ones between the check and the signal).
DATASET_SAMPLES = 80


def _dataset_command(out: Path) -> list[str]:
    return [sys.executable, "-m", "viewplan_ros.cli", "dataset", "--motors", "2",
            "--samples", str(DATASET_SAMPLES), "--shard-size", "10", "--workers", "2",
            "--state-points", "64",
            "--out", str(out)]


def _env() -> dict[str, str]:
    """launch_scripts/env.sh: the venv first on PATH."""
    return dict(os.environ, PATH=f"{REPO / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")


def _interrupt_after_first_shard(out: Path) -> subprocess.CompletedProcess | None:
    """Ctrl-C as a terminal sends it: SIGINT to the whole process group, pool workers
    included. None if the run finished before the signal could land."""
    proc = subprocess.Popen(_dataset_command(out), cwd=REPO, env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("shard_*[0-9].npz")) and proc.poll() is None:
        assert time.monotonic() < deadline, "no shard written in 120 s"
        time.sleep(0.01)
    finished = proc.poll() is not None or len(list(out.glob("shard_*[0-9].npz"))) == (
        DATASET_SAMPLES // 10)
    if not finished:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("the dataset command did not stop after Ctrl-C")
    if finished:
        return None
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def test_ctrl_c_in_dataset_stops_cleanly_and_resumes(tmp_path) -> None:
    for attempt in range(3):  # a fast machine may finish all shards before the signal
        out = tmp_path / f"data{attempt}"
        result = _interrupt_after_first_shard(out)
        if result is not None:
            break
    else:
        pytest.skip("the dataset finished before Ctrl-C could land, three times")
    stderr = result.stderr
    assert "PoolWorker" not in stderr, stderr  # workers ignore SIGINT: no traceback from them
    if result.returncode == 130:  # cli.main catches KeyboardInterrupt: a clean stop
        assert "Traceback" not in stderr, stderr
    else:  # a cli.main that does not catch it: the parent's KeyboardInterrupt, nothing else
        assert result.returncode == -signal.SIGINT, (result.returncode, stderr)
        assert stderr.rstrip().endswith("KeyboardInterrupt") and "generate_dataset" in stderr
    assert not list(out.glob("*.tmp*")), list(out.iterdir())  # no half-written shard
    for shard in out.glob("shard_*.npz"):
        assert len(np.load(shard)["labels"]) == 10  # every shard left is whole
    again = subprocess.run(_dataset_command(out), cwd=REPO, env=_env(), text=True,
                           capture_output=True, timeout=300)
    assert again.returncode == 0, again.stderr
    data = load_dataset(out)
    assert sorted(data["sample_ids"].tolist()) == list(range(DATASET_SAMPLES))
    assert yaml.safe_load((out / "manifest.json").read_text())["samples"] == DATASET_SAMPLES


def test_training_objects_take_parts_and_augmentation_but_never_shared_meshes(
        shared_meshes) -> None:
    cfg = {"motors": {"set_seed": 0, "train": 2, "val": 1}, "parts": {"train": 3, "val": 1},
           "augment": {"max_tilt_deg": 4.0, "copies": 2}}
    training.validate_config(cfg)
    train_objects = training.object_list(cfg, "train")
    names = [o.name for o in train_objects]
    assert len(names) == 2 * (2 + 3) and all("_aug" in n for n in names)
    assert {o.family for o in train_objects} == {"motor", "part"}
    val = training.object_list(cfg, "val")  # validation objects are never augmented
    assert [o.family for o in val] == ["motor", "part"] and all("_aug" not in o.name
                                                                for o in val)
    shared = sorted(str(p) for p in shared_meshes.glob("*.*") if p.suffix.lower() == ".stl")
    with pytest.raises(ValueError, match="shared"):
        training.object_list({"meshes": shared[:1]}, "train")
    with pytest.raises(training.ConfigError, match="augment.copy"):
        training.validate_config({"augment": {"copy": 2}})


def test_a_checkpoint_of_another_algorithm_is_named_not_a_traceback(tmp_path) -> None:
    """validate (and --resume) on a zip of the other algorithm ended in AttributeError
    'ActorCriticPolicy' object has no attribute 'actor'."""
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32).save(
        tmp_path / "sac_64_steps")
    SAC("MlpPolicy", gym.make("Pendulum-v1"), buffer_size=100).save(tmp_path / "ppo_64_steps")
    for cls, name in ((SAC, "sac_64_steps.zip"), (PPO, "ppo_64_steps.zip")):
        with pytest.raises(training.RunFolderError, match=f"checkpoint .*{name} does not load"):
            training._load_checkpoint(cls, tmp_path / name, None, "cpu")
