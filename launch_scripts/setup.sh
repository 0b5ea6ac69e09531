#!/usr/bin/env bash
# Set up everything viewplan_ros needs, idempotently: system libraries (apt), a virtual
# environment at .venv/ with the pinned Python packages, and the package itself (editable).
# A second run reuses what the first installed: it only reinstalls when the pins change.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PYTHON="${PYTHON:-python3}"
log() { echo "[setup] $*" >&2; }

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

# System packages: libusb for `import open3d`, tcmalloc to speed up training, venv support.
missing=()
for pkg in libusb-1.0-0 libtcmalloc-minimal4; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if ! "$PYTHON" -c 'import ensurepip, venv' >/dev/null 2>&1; then
  missing+=("python3-venv")
fi
if [ ${#missing[@]} -gt 0 ]; then
  log "installing system packages: ${missing[*]}"
  as_root apt-get update -qq
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

"$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
  || { log "Python 3.10 or newer is needed, found $("$PYTHON" --version)"; exit 1; }

if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV"
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -qq --upgrade pip
fi

STAMP="$VENV/.viewplan-installed"
WANT="$(cat "$ROOT/launch_scripts/requirements.txt" "$ROOT/setup.py" "$ROOT/setup.cfg" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ] || ! "$VENV/bin/python" -c 'import viewplan_ros' 2>/dev/null; then
  log "installing pinned Python packages (first run: about a minute)"
  "$VENV/bin/python" -m pip install -qq --disable-pip-version-check -r "$ROOT/launch_scripts/requirements.txt"
  "$VENV/bin/python" -m pip install -qq --disable-pip-version-check --no-deps -e "$ROOT"
  echo "$WANT" > "$STAMP"
else
  log "environment up to date ($VENV)"
fi
