#!/usr/bin/env bash
# The main job: set up, then run a whole simulated inspection of the bundled default starter
# motor, printing coverage after every view and writing a report (JSON + PNG) to reports/demo.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/launch_scripts/setup.sh"
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
# its own report folder is replaced on every run; one the user names (--report-dir) is not
# (argparse takes any unambiguous prefix: --report, --report-d=DIR)
REPORT=(--report-dir "$ROOT/reports/demo" --overwrite)
for arg in "$@"; do
  option="${arg%%=*}"
  if [[ ${#option} -ge 4 && "--report-dir" == "$option"* ]]; then REPORT=(); fi
done
exec viewplan inspect ${REPORT[@]+"${REPORT[@]}"} "$@"
