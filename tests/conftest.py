"""Shared fixtures: small known meshes and the real meshes in ../shared/meshes."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

REPO = Path(__file__).resolve().parent.parent
SHARED_MESHES = Path(os.environ.get("VIEWPLAN_SHARED_MESHES", REPO.parent / "shared" / "meshes"))


def quad(z: float, half: float = 1.0) -> trimesh.Trimesh:
    """Square facing -z at height z (a wall in front of a camera looking along +z)."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return trimesh.Trimesh(v, [[0, 2, 1], [0, 3, 2]], process=False)


@pytest.fixture(scope="session")
def sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=5, radius=0.08)


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"shared meshes not found at {SHARED_MESHES}")
    return SHARED_MESHES
