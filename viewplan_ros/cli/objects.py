"""``viewplan generate-motors``: the procedural object families on disk."""
from __future__ import annotations

import argparse

from .common import positive_int


def register(sub) -> None:
    gen = sub.add_parser("generate-motors", help="write procedural starter motors as STL",
                         description="Generate starter motors (STL) and a manifest.json.")
    gen.add_argument("--count", type=positive_int, required=True, help="number of motors")
    gen.add_argument("--seed", type=int, default=0, help="seed of the whole set")
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--variant-probability", type=float, default=0.3,
                     help="share of damaged/incomplete motors (real returns)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=run_generate_motors)


def run_generate_motors(args: argparse.Namespace) -> int:
    from ..core.motors import write_motor_set

    if not 0.0 <= args.variant_probability <= 1.0:
        raise ValueError(f"--variant-probability must lie in [0, 1], got "
                         f"{args.variant_probability}")
    manifest = write_motor_set(args.out, args.count, args.seed, args.variant_probability,
                               progress=not args.quiet)
    print(f"wrote {args.count} motors and {manifest}")
    return 0
