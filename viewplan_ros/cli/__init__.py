"""``viewplan``: one command-line entry point; each command group lives in its own module
(inspection, objects, bench, cache, rl, sl) and registers its subcommands in :data:`GROUPS`."""
from __future__ import annotations

import argparse
import sys

from . import bench, cache, inspection, nbv, objects, rl, sl

#: The dispatch table: every group adds its subcommands (``register``) and the function
#: each one runs (``args.func``).
GROUPS = (inspection, objects, bench, cache, rl, sl, nbv)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="viewplan", description="View planning for the visual inspection of used products."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"viewplan {args.command}: interrupted (finished work is kept; train and "
              f"train-nbv continue with --resume, dataset and cache build when run again)",
              file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, TimeoutError, RuntimeError, OSError) as exc:
        print(f"viewplan {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
