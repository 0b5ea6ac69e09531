#!/usr/bin/env python3
"""Start scanner, tracker, planner and inspector as separate processes, run one inspection,
print its summary and stop every node cleanly (SIGINT, then SIGTERM; exit codes checked).

Usage: inspection_graph.py [--mesh FILE | --motor-seed S] [--policy P] [--task coverage|roi]
                           [--target 90] [--budget N] [--json] [--report-dir DIR]
(the same options as `viewplan inspect`; see --help)
"""
import sys

from viewplan_ros.cli import main

if __name__ == "__main__":
    options = [a.split("=", 1)[0] for a in sys.argv[1:] if a.startswith("--")]
    if any(len(o) > 3 and "--backend".startswith(o) for o in options):  # --back: argparse's
        # a later --backend core would win and run it all in this one process
        print("inspection_graph.py: error: --backend: this script runs the node graph; use "
              "viewplan inspect --backend core for the in-process loop", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(["inspect", "--backend", "graph", *sys.argv[1:]]))
