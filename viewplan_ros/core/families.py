"""What every procedural object family shares: named relations between parameters, the
check of values against limits and relations, and writing a seeded set to disk.

The starter motors (``core/motors``) and the mechanical parts (``core/parts``) both go
through these, so their errors read alike and their manifests have the same fields.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable

if TYPE_CHECKING:
    import trimesh


@dataclass(frozen=True)
class Relation:
    """A named rule between parameters that keeps an object plausible."""

    name: str
    text: str
    holds: Callable[[dict[str, float]], bool]


def check_values(specs: Iterable[Any], params: dict[str, float],
                 relations: Iterable[Relation], is_integer: Callable[[Any], bool],
                 label: str = "") -> None:
    """Raise ValueError naming the first missing or unknown parameter, value outside its
    limits, non-whole integer or violated relation; ``label`` prefixes the message."""
    specs = list(specs)
    prefix = f"{label}: " if label else ""
    names = {spec.name for spec in specs}
    missing = sorted(names - set(params))
    if missing:
        raise ValueError(f"{prefix}missing parameters: {', '.join(missing)}")
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"{prefix}unknown parameters: {', '.join(unknown)}")
    for spec in specs:
        value = float(params[spec.name])
        if not math.isfinite(value) or not spec.low <= value <= spec.high:
            raise ValueError(
                f"{prefix}parameter {spec.name}={value!r} outside its limits "
                f"[{spec.low}, {spec.high}] {spec.unit}")
        if is_integer(spec) and value != round(value):
            raise ValueError(f"{prefix}parameter {spec.name}={value!r} must be a whole number")
    for relation in relations:
        if not relation.holds(params):
            raise ValueError(f"{prefix}relation {relation.name} violated: {relation.text}")


#: The file nouns of the object families' sets (``motor_0000.stl``, ``part_0000.stl``).
SET_NOUNS = ("motor", "part")


def _set_files(manifest: Path) -> list[str] | None:
    """The files an object set's ``manifest`` lists ([] if there is none); None when it is
    not an object set's manifest (a list of records with ``file``)."""
    if not manifest.exists():
        return []
    try:
        records = json.loads(manifest.read_text(encoding="utf-8"))
    except (ValueError, OSError):
        return None
    if not (isinstance(records, list) and all(isinstance(r, dict) and isinstance(
            r.get("file"), str) and "/" not in r["file"] for r in records)):
        return None
    return [r["file"] for r in records]


def write_object_set(out_dir: str | Path, count: int, noun: str,
                     build: Callable[[int], tuple[trimesh.Trimesh, dict]],
                     progress: bool = True, overwrite: bool = False) -> Path:
    """Write ``<noun>_XXXX.stl`` (binary) for index 0..count-1 and ``manifest.json``;
    ``build(index)`` returns the mesh and its record (seed, parameters, variant, ...), to
    which file, triangle_count, extents and watertight are added. Returns the manifest.
    A folder that already holds a manifest or one of these files is refused (ValueError,
    naming them) unless ``overwrite``: another set's manifest would be lost."""
    if int(count) != count or count < 1:
        raise ValueError(f"count must be a whole number >= 1, got {count!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    manifest = out / "manifest.json"
    listed = _set_files(manifest)  # None: a manifest that is not an object set's
    if listed is None:
        raise ValueError(f"{manifest} is not the manifest of a motor or part set (an SL "
                         f"dataset's?): use another folder; --overwrite does not replace it")
    # an object set's files: those its manifest lists, and any set's <noun>_XXXX.stl (a run
    # stopped before its manifest); a user's own riser_0001.stl is none of them
    there = sorted(set(listed) | {p.name for noun in SET_NOUNS
                                  for p in out.glob(f"{noun}_[0-9][0-9][0-9][0-9].stl")})
    there = [name for name in there if (out / name).is_file()]
    there = (["manifest.json"] if manifest.exists() else []) + there
    if there and not overwrite:  # any set's files: a motors folder is no place for parts
        shown = ", ".join(there[:3]) + (f" and {len(there) - 3} more" if len(there) > 3 else "")
        stopped = "" if manifest.exists() else " (a run stopped before its manifest?)"
        raise ValueError(f"{out} already holds {shown}{stopped}: use another folder or "
                         f"--overwrite to make the set again")
    for name in there:  # overwrite: the set is this one alone (no file of a larger old one)
        (out / name).unlink()
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    records = []
    for index in tqdm(range(int(count)), desc=f"{noun}s", unit=noun, file=sys.stderr,
                      disable=not (progress and count > 1)):
        mesh, fields = build(index)
        name = f"{noun}_{index:04d}.stl"
        mesh.export(out / name, file_type="stl")
        records.append({"file": name, **fields, "triangle_count": int(len(mesh.faces)),
                        "extents": [float(v) for v in mesh.extents],
                        "watertight": bool(mesh.is_watertight)})
    manifest = out / "manifest.json"
    manifest.write_text(json.dumps(records, indent=2) + "\n", encoding="utf-8")
    return manifest
