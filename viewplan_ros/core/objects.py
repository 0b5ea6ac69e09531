"""Which object to inspect: a mesh file, a generated motor, or the bundled default motor."""
from __future__ import annotations

from pathlib import Path

import trimesh

from .mesh_io import load_mesh, prepare_mesh

#: The bundled default object: generated starter motor of seed 0 (`viewplan generate-motors`).
DEFAULT_MOTOR = Path(__file__).resolve().parent.parent / "data" / "default_motor.stl"


def load_object(
    mesh: str | Path | None = None,
    motor_seed: int | None = None,
    target_size: float | None = None,
) -> tuple[trimesh.Trimesh, str]:
    """Mesh and a display name; a file wins over a motor seed, else the default motor."""
    if mesh is not None and motor_seed is not None:
        raise ValueError("give either a mesh file or a motor seed, not both")
    if motor_seed is not None:
        from .motors import generate_motor

        motor, _ = generate_motor(int(motor_seed))
        return prepare_mesh(motor, target_size=target_size, name=f"motor {motor_seed}"), (
            f"motor_seed_{motor_seed}"
        )
    path = Path(mesh) if mesh is not None else DEFAULT_MOTOR
    return load_mesh(path, centre=True, target_size=target_size), path.stem
