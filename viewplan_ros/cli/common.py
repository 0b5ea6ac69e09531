"""Argument types and helpers the command groups share."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path


def positive_int(text: str) -> int:
    """An integer >= 1 (budgets, counts, episodes): 0 or less is refused by argparse."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def seed_int(text: str, limits: tuple[int, int] | None = None) -> int:
    """A seed in SEED_RANGE (a negative one would fail deep in numpy or gymnasium)."""
    from ..core.inspection import SEED_RANGE

    low, high = limits or SEED_RANGE
    value = int(text)
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"must be a whole number in [{low}, {high}], got {value}")
    return value


def object_seed_int(text: str) -> int:
    """A generated object's seed, in OBJECT_SEED_RANGE: the uint32 seeds a set's manifest
    records (3757552657) were refused as beyond SEED_RANGE."""
    from ..core.inspection import OBJECT_SEED_RANGE

    return seed_int(text, OBJECT_SEED_RANGE)


def output_file(text: str) -> str:
    """A file to write results to, checked before the work that makes them: not a folder,
    and no file where a folder above it would have to be."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    output_dir(str(path.parent))
    return text


def refuse_existing(paths: list[Path], overwrite: bool, option: str = "--out") -> None:
    """Before the work: ValueError naming the ``paths`` that exist unless ``overwrite`` (a
    result someone kept is not replaced by a rerun's without being asked)."""
    there = [str(p) for p in paths if p.exists()]
    if there and not overwrite:
        raise ValueError(f"{', '.join(there)} already exist{'s' if len(there) == 1 else ''}: "
                         f"give another {option} or --overwrite to replace")


def output_dir(text: str) -> str:
    """A folder to write results into, checked before the work that makes them: no file in
    its place or above it, and the nearest folder that exists takes a new file (a run that
    only failed at its end lost every result: a read-only disk, /proc)."""
    path = Path(text)
    blocking = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise argparse.ArgumentTypeError(f"{blocking} is a file, not a folder")
    nearest = next((p for p in (path, *path.parents) if p.is_dir()), Path.cwd())
    try:
        with tempfile.TemporaryFile(dir=nearest):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"{text}: nothing can be written in {nearest} ({exc.strerror or exc})") from None
    return text


def figure_file(text: str) -> str:
    """:func:`output_file` for a figure. matplotlib writes a name without a suffix as
    ``name.png``: that is the name checked (and told), not the one given; a suffix it
    cannot write is refused naming those it can."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(text)
    if not path.suffix:
        path = path.with_suffix(".png")
    output_file(str(path))  # the file that will be written
    formats = FigureCanvasBase.get_supported_filetypes()
    if path.suffix[1:].lower() not in formats:
        raise argparse.ArgumentTypeError(
            f"{text}: matplotlib writes no {path.suffix!r} figure; use one of "
            f"{', '.join('.' + f for f in sorted(formats))}")
    return str(path)


def check_checkpoint_options(policies: list[str], checkpoint: str | None,
                             checkpoint_sl: str | None = None, sl_separate: bool = True
                             ) -> None:
    """A checkpoint option that none of the chosen policies reads is an error, not ignored
    (the result would be the shipped policy's under the given path's name). ``sl_separate``:
    sl reads ``--checkpoint-sl`` (evaluate), not ``--checkpoint`` (inspect: one for all)."""
    from ..core.policies import POLICY_NAMES, policy_entry

    readers = [n for n in POLICY_NAMES if policy_entry(n).needs_checkpoint
               and not (sl_separate and n == "sl")]
    if checkpoint and not set(policies) & set(readers):
        hint = " (sl takes --checkpoint-sl)" if sl_separate and "sl" in policies else ""
        raise ValueError(f"--checkpoint is read by {_listed(readers)}, not by "
                         f"{', '.join(policies)}{hint}")
    if checkpoint_sl and "sl" not in policies:
        raise ValueError(f"--checkpoint-sl is read by sl only, not by {', '.join(policies)}")


def _listed(names: list[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    return " and ".join(names) if len(names) < 3 else f"{', '.join(names[:-1])} and {names[-1]}"


def check_serving_options(policies: list[str], args: argparse.Namespace,
                          stall_default: tuple[float, float] | None = None) -> None:
    """A serving option that none of the chosen policies reads is an error, not ignored (the
    result would be the policy's own default under the option's name); ``stall_default``:
    the parser's default of ``--rl-stall``, which is not a choice."""
    from ..core.policies import SERVING_OPTIONS, serving_readers

    for option in SERVING_OPTIONS:
        readers = serving_readers(option)
        value = getattr(args, option, None)
        if value is None or (option == "rl_stall" and stall_default is not None
                             and tuple(value) == tuple(stall_default)):
            continue
        if not set(policies) & set(readers):
            raise ValueError(f"--{option.replace('_', '-')} is read by {' and '.join(readers)}"
                             f", not by {', '.join(policies)}")


def add_rl_serving_args(parser: argparse.ArgumentParser,
                        stall_default: tuple[float, float] | None = None) -> None:
    """rl serving: the stall rule and the critic's draws (``stall_default`` None: as the
    planner's parameter file says, i.e. the shipped rule)."""
    from ..core.policies import RL_STALL

    parser.add_argument("--rl-stall", type=float, nargs=2, metavar=("CONE_DEG", "GAIN"),
                        default=stall_default,
                        help="rl: the stall rule, no view within CONE_DEG of a view after "
                        "which fewer than the share GAIN of the required state points turned "
                        f"seen (default {RL_STALL[0]:g} {RL_STALL[1]:g}; 0 0: off)")
    parser.add_argument("--critic-draws", type=positive_int, default=None, metavar="N",
                        help="rl, critic serving: actor draws the critics rank besides the "
                        "mean (default: as the checkpoint's policy.yaml says, else 16)")


def percent(text: str) -> float:
    """A coverage target in (0, 100] %."""
    value = float(text)
    if not (math.isfinite(value) and 0.0 < value <= 100.0):
        raise argparse.ArgumentTypeError(f"must lie in (0, 100] %, got {text}")
    return value


def positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def ray_address(text: str) -> str:
    """--ray's form, checked before any work (whether it answers: when the build starts)."""
    from ..core.distributed import parse_ray_address

    try:
        parse_ray_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[1]) from None
    return text


def nonneg_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def add_object_args(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--mesh",
                       help="mesh file to inspect (STL, PLY, OBJ; default: bundled motor)")
    group.add_argument("--motor-seed", type=object_seed_int,
                       help="inspect a freshly generated starter motor")
    parser.add_argument(
        "--target-size", type=positive_float, default=None,
        help="scale the object's largest extent to this many metres (real files: mm/inches)",
    )


def print_result(result: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key}: {value}")


def preload_tcmalloc() -> None:
    """Re-exec under tcmalloc when present: it roughly doubles CPU training speed."""
    lib = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4"
    if "tcmalloc" in os.environ.get("LD_PRELOAD", "") or not Path(lib).exists():
        return
    if os.environ.get("VIEWPLAN_NO_TCMALLOC"):
        return
    env = dict(os.environ, LD_PRELOAD=(lib + " " + os.environ.get("LD_PRELOAD", "")).strip())
    os.execve(sys.executable, [sys.executable, "-m", "viewplan_ros.cli", *sys.argv[1:]], env)


def add_object_set_args(parser: argparse.ArgumentParser, motors: int = 10) -> None:
    """Which objects a command runs on: generated motors and parts of a split, mesh files."""
    parser.add_argument("--motors", type=int, default=motors,
                        help="generated starter motors of --split (0: none)")
    parser.add_argument("--parts", type=int, default=0,
                        help="generated mechanical parts of --split (0: none)")
    parser.add_argument("--split", choices=("train", "val", "test"), default="test")
    parser.add_argument("--motor-set", type=seed_int, default=0,
                        help="seed of the generated sets (motors and parts)")
    parser.add_argument("--mesh", action="append", help="mesh file(s) (repeat for several)")
    parser.add_argument("--target-size", type=nonneg_float, default=0.2,
                        help="scale meshes to this largest extent [m] (0: as the file is)")


def object_set(args: argparse.Namespace) -> list:
    """The ObjectSpecs the object-set arguments name; an error when they name none."""
    from ..learning.objects import mesh_objects, object_split

    if args.motors < 0 or args.parts < 0:
        raise ValueError("--motors and --parts must be >= 0")
    objects = []
    if args.motors:
        objects += object_split("motor", args.split, args.motors, args.motor_set)
    if args.parts:
        objects += object_split("part", args.split, args.parts, args.motor_set)
    objects += mesh_objects(args.mesh or [], args.target_size)
    if not objects:
        raise ValueError("no objects: give --motors N, --parts N and/or --mesh FILE")
    return objects


def task_from_args(args: argparse.Namespace):
    """The TaskConfig of the task arguments (evaluate, cache, limits)."""
    from ..core.inspection import STATE_POINTS, TaskConfig

    return TaskConfig.from_flat(args.task, state=getattr(args, "state", "v2"),
                                state_points=getattr(args, "state_points", STATE_POINTS),
                                gt_points=args.gt_points or 0, n_rois=args.n_rois,
                                roi_points=args.roi_points, max_views=args.budget,
                                target_coverage=args.target)


def add_state_points_arg(parser: argparse.ArgumentParser) -> None:
    from ..core.inspection import STATE_POINTS

    parser.add_argument("--state-points", type=positive_int, default=STATE_POINTS,
                        help="m of the state every policy is sent (each subsamples it to its "
                        "own m; nbv's surface gate reads more of it); default: the "
                        f"tracker node's {STATE_POINTS}, so the figures are those served "
                        "(reports made before 2026-12-21 used 512: their commands "
                        "say so)")


def add_task_args(parser: argparse.ArgumentParser) -> None:
    from ..core.inspection import TASKS

    parser.add_argument("--task", choices=TASKS, default="coverage")
    parser.add_argument("--n-rois", type=positive_int, default=1)
    parser.add_argument("--roi-points", type=positive_int, default=150)
    parser.add_argument("--gt-points", type=positive_int, default=None,
                        help="ground-truth points (default: 8192 coverage, 1024 roi)")
    parser.add_argument("--budget", type=positive_int, default=None,
                        help="view budget, initial view included (default: 10; roi 4+2(n-1))")
    parser.add_argument("--target", type=percent, default=None, help="target coverage Ψ* [%%]")
