"""Build the little quadruped's visual meshes with trimesh, sized from its URDF.

Run after editing the URDF:  uv run python assets/robots/little_quadruped/build_meshes.py

The shapes come from ``app.robot_import.paper_urdf.paper_meshes``, the same code that draws a
robot built from its dimensions (``trotter robot new``): every link frame sits on its joint
axis, the meshes hang along -z from it, so the body is 23 cm long, the legs hang straight at
zero angles and the foot's lowest point is the foot link's origin, the point the planner puts
on the ground.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from app.robot_import.paper_urdf import paper_dimensions, paper_meshes  # noqa: E402


def build(robot_dir: Path = HERE) -> dict[str, trimesh.Trimesh]:
    dims = paper_dimensions(robot_dir / "little_quadruped.urdf")
    return paper_meshes(dims["l1"], dims["l2"], dims["l3"], dims["body"])


def main() -> None:
    out = HERE / "meshes"
    out.mkdir(exist_ok=True)
    for name, mesh in build().items():
        mesh.export(out / f"{name}.stl")
        print(
            f"{name}.stl: {len(mesh.faces)} faces, extents {np.round(mesh.extents, 3).tolist()} m"
        )


if __name__ == "__main__":
    main()
