"""``viewplan generate-motors`` and ``generate-parts``: the procedural object families on
disk."""
from __future__ import annotations

import argparse

from .common import positive_int, seed_int


def register(sub) -> None:
    gen = sub.add_parser("generate-motors", help="write procedural starter motors as STL",
                         description="Generate starter motors (STL) and a manifest.json.")
    gen.add_argument("--count", type=positive_int, required=True, help="number of motors")
    gen.add_argument("--seed", type=seed_int, default=0, help="seed of the whole set")
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--variant-probability", type=float, default=0.3,
                     help="share of damaged/incomplete motors (real returns)")
    gen.add_argument("--overwrite", action="store_true",
                     help="replace a set already in --out (refused without)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(func=run_generate_motors)

    parts = sub.add_parser(
        "generate-parts", help="write procedural mechanical parts as STL",
        description="Generate mechanical parts (brackets, housings, flanges, gears, shafts, "
                    "covers) as STL and a manifest.json (per-part seed, kind, parameters, "
                    "damage, triangle count, extents).")
    parts.add_argument("--count", type=positive_int, required=True, help="number of parts")
    parts.add_argument("--seed", type=seed_int, default=0, help="seed of the whole set")
    parts.add_argument("--out", required=True, help="output folder")
    # checked when the command runs: the kinds' table lives with the (heavy) generator
    parts.add_argument("--kind", default=None,
                       help="only this kind, e.g. gear (default: each part's kind drawn from "
                            "its seed); an unknown kind is an error that lists the kinds")
    parts.add_argument("--variant-probability", type=float, default=0.3,
                       help="share of damaged parts (real returns)")
    parts.add_argument("--overwrite", action="store_true",
                       help="replace a set already in --out (refused without)")
    parts.add_argument("--quiet", action="store_true", help="no progress bar")
    parts.set_defaults(func=run_generate_parts)


def _check_probability(value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"--variant-probability must lie in [0, 1], got {value}")


def run_generate_motors(args: argparse.Namespace) -> int:
    from ..core.motors import write_motor_set

    _check_probability(args.variant_probability)
    manifest = write_motor_set(args.out, args.count, args.seed, args.variant_probability,
                               progress=not args.quiet, overwrite=args.overwrite)
    print(f"wrote {args.count} motors and {manifest}")
    return 0


def run_generate_parts(args: argparse.Namespace) -> int:
    from ..core.parts import KINDS, write_part_set

    _check_probability(args.variant_probability)
    if args.kind is not None and args.kind not in KINDS:
        raise ValueError(f"--kind {args.kind!r} is not a part kind; choose one of "
                         f"{', '.join(KINDS)}")
    manifest = write_part_set(args.out, args.count, args.seed, kind=args.kind,
                              variant_probability=args.variant_probability,
                              progress=not args.quiet, overwrite=args.overwrite)
    print(f"wrote {args.count} parts and {manifest}")
    return 0
