"""Loading inspection objects: any mesh trimesh reads, centred and scaled to metres."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh


#: The smallest object a target size may scale to [m]: below it the ground truth holds a
#: handful of points and the sensor's noise is the object's size.
MIN_TARGET_SIZE = 0.01
#: The largest object taken as it is [m] (no target size): twice the farthest view radius
#: (``inspection.COVERAGE_MAX_RADIUS``), beyond which every view lies inside it. Larger, or
#: below MIN_TARGET_SIZE, a file is in other units (mm, inches) far more often than not: a
#: teapot read as 63 m was inspected to 0 % without a word.
MAX_AS_IS_SIZE = 2.0


class MeshLoadError(ValueError):
    """A mesh file that is missing, unreadable or holds no triangles."""


def check_mesh_file(path: str | Path) -> Path:
    """``path`` if it names a non-empty file, else MeshLoadError saying what is wrong: run
    before long work on a list of meshes, so a typo fails first, not hours in."""
    file = Path(path)
    if not file.exists():
        raise MeshLoadError(f"mesh file not found: {file}")
    if not file.is_file():
        raise MeshLoadError(f"mesh path is not a file: {file}")
    if file.stat().st_size == 0:
        raise MeshLoadError(f"mesh file is empty: {file}")
    return file


def load_mesh(
    path: str | Path, centre: bool = True, target_size: float | None = None
) -> trimesh.Trimesh:
    """Read a mesh file (STL, PLY, OBJ, ...) as one triangle mesh.

    Real files come in mm or inches, so ``target_size`` rescales the largest bounding-box
    extent to that many metres; ``centre`` moves the bounding-box centre to the origin, the
    point the spherical views look at. Scenes with several parts are merged.
    """
    file = check_mesh_file(path)
    try:
        mesh = trimesh.load(file, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise MeshLoadError(f"cannot read mesh file {file}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshLoadError(f"mesh file holds no triangles: {file}")
    return prepare_mesh(mesh, centre=centre, target_size=target_size, name=str(file))


def prepare_mesh(
    mesh: trimesh.Trimesh,
    centre: bool = True,
    target_size: float | None = None,
    name: str = "mesh",
) -> trimesh.Trimesh:
    """Copy, drop degenerate faces, centre and scale (see :func:`load_mesh`)."""
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshLoadError(f"{name} has non-finite vertex coordinates")
    out = mesh.copy()
    out.update_faces(out.nondegenerate_faces())
    out.remove_unreferenced_vertices()
    if len(out.faces) == 0:
        raise MeshLoadError(f"{name} has only degenerate triangles")
    if centre:
        out.apply_translation(-out.bounds.mean(axis=0))
    extent = float(out.extents.max())
    if target_size is None and not MIN_TARGET_SIZE <= extent <= MAX_AS_IS_SIZE:
        raise MeshLoadError(
            f"{name} is {extent:.4g} across as it is (its units read as metres): "
            f"{'larger' if extent > MAX_AS_IS_SIZE else 'smaller'} than an object this "
            f"system inspects ({MIN_TARGET_SIZE:g} to {MAX_AS_IS_SIZE:g} m). In millimetres or "
            f"inches? Give a target size (--target-size, parameter target_size) in metres, "
            f"e.g. 0.2, to scale its largest extent to it")
    if target_size is not None:
        if not (np.isfinite(target_size) and target_size >= MIN_TARGET_SIZE):
            raise MeshLoadError(f"target size must be a number of metres >= "
                                f"{MIN_TARGET_SIZE:g}: {target_size}")
        if extent <= 0:
            raise MeshLoadError(f"{name} has zero extent and cannot be scaled")
        out.apply_scale(target_size / extent)
    return out
