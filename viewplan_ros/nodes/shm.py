"""Fast DDS shared-memory segments that node processes ended without their teardown left.

A participant's segment (``/dev/shm/fastrtps_<16 hex>``, 32 MB with our profile) is removed
by its own teardown; a process killed (SIGKILL) or cut short (``spin_node``'s bounded
teardown, ``os._exit``) leaves it, and the pages it touched stay in RAM until a reboot
(about 10 MB each here: 2.5 GB after a day of test runs). While its participant lives, it
holds an ``flock`` on the segment's ``_el`` file, so a segment whose lock nobody holds is
such a leftover: ``fastdds shm clean`` removes the same, by the same test.
"""
from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
#: A participant's segment; port segments (``fastrtps_port7411``) are shared and kept.
SEGMENT = re.compile(r"fastrtps_[0-9a-f]{16}")
#: A lock file younger than this may belong to a participant that is still creating it.
MIN_AGE_S = 2.0


def remove_orphaned_segments(folder: Path = SHM_DIR, min_age_s: float = MIN_AGE_S) -> list[str]:
    """Remove every participant segment in ``folder`` whose lock no process holds; the
    names removed. Anything that cannot be read or removed is left as it is."""
    removed = []
    now = time.time()
    for lock in sorted(folder.glob("fastrtps_*_el")):
        name = lock.name[:-len("_el")]
        if not SEGMENT.fullmatch(name):
            continue
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                continue  # its participant is alive
            _unlink(folder, name)
            removed.append(name)
        except OSError:
            continue
        finally:
            os.close(fd)
    return removed


def held_segments(pid: int | str = "self", folder: Path = SHM_DIR) -> list[str]:
    """The participant segments process ``pid`` holds: the ``_el`` files it has open with
    its flock on that descriptor (``/proc/<pid>/fdinfo``). Fast DDS's watchdog opens a
    peer's lock file for a moment to test it: that one is open, but not locked through it."""
    names = []
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return names
    for fd in fds:
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        where, _, base = target.rpartition("/")
        if not (where == str(folder) and base.endswith("_el")
                and SEGMENT.fullmatch(base[:-3])):
            continue
        try:
            info = Path(f"/proc/{pid}/fdinfo/{fd.name}").read_text()
        except OSError:
            continue
        if any(line.startswith("lock:") and "FLOCK" in line and "->" not in line
               for line in info.splitlines()):  # "->": one waiting for it, not holding it
            names.append(base[:-3])
    return sorted(set(names))


def remove_own_segments(folder: Path = SHM_DIR) -> list[str]:
    """Before a process exits without its teardown (``os._exit``): its own segments, which
    nobody could tell from a live one's until it is gone. Mapped as they are, peers keep
    what they have opened; the names go."""
    names = held_segments("self", folder)
    for name in names:
        _unlink(folder, name)
    return names


def _unlink(folder: Path, name: str) -> None:
    """A segment and its lock file, the segment first (a lock file alone is harmless)."""
    for path in (folder / name, folder / f"{name}_el"):
        try:
            path.unlink()
        except OSError:
            pass
