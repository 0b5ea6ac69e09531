"""Argument types and helpers the command groups share."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path


def positive_int(text: str) -> int:
    """An integer >= 1 (budgets, counts, episodes): 0 or less is refused by argparse."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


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


def add_object_args(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--mesh", help="mesh file to inspect (STL, PLY, OBJ; default: bundled motor)")
    group.add_argument("--motor-seed", type=int, help="inspect a freshly generated starter motor")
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
