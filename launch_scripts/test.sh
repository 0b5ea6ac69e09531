#!/usr/bin/env bash
# Set up, then run every test. Each run gets its own ROS domain on localhost only.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/launch_scripts/setup.sh"
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
exec python -m pytest tests "$@"
