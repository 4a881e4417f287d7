"""Import benchmark (issue 12): importing a URDF takes under 1 s.

    uv run pytest tests/bench --bench -s -k import

The robot: the Unitree-style sample (12 joints, 17 links) with its meshes in a ROS package
beside the URDF (``package://``), each mesh a 20 480-face sphere scaled to the link, as a
real description package's are. Baselines in the same run: ``yourdfpy.URDF.load`` of the same
file, without and with its meshes. Also timed: a xacro with a leg macro (xacrodoc) and the
built-in robot. Figures go to tests/bench/results/import.json.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import trimesh
import yourdfpy

from app.robot_import import import_urdf
from tests.bench.report import report
from tests.support.urdf_samples import XACRO_FOOT, XACRO_LEGS, Sample

RUNS = 15
TARGET_S = 1.0
BUILTIN_URDF = Path(__file__).parents[2] / "assets/robots/little_quadruped/little_quadruped.urdf"


def _median(function, runs: int = RUNS) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _sample_robot(folder: Path) -> Path:
    sample = Sample(style="unitree", meshes="package")
    package = folder / sample.package
    (package / "meshes").mkdir(parents=True)
    (package / "package.xml").write_text(f"<package><name>{sample.package}</name></package>")
    for mesh, extents in {
        "trunk": (0.4, 0.1, 0.1),
        "hip": (0.06, 0.06, 0.06),
        "thigh": (0.04, 0.04, 0.2),
        "shank": (0.03, 0.03, 0.2),
    }.items():
        sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.5)
        sphere.apply_scale(extents).export(package / "meshes" / f"{mesh}.stl")
    path = package / "urdf" / "dog.urdf"
    path.parent.mkdir()
    path.write_text(sample.urdf())
    return path


def test_import_under_one_second(tmp_path: Path) -> None:
    path = _sample_robot(tmp_path)
    start = time.perf_counter()
    result = import_urdf(path)
    first_s = time.perf_counter() - start
    assert len([p for p in result.folder.files if p.startswith("meshes/")]) == 4
    assert not [w for w in result.warnings if not w.startswith("servo map")]

    import_s = _median(lambda: import_urdf(path))
    bare_s = _median(lambda: yourdfpy.URDF.load(str(path), load_meshes=False))
    meshes_s = _median(lambda: yourdfpy.URDF.load(str(path), load_meshes=True))
    builtin_s = _median(lambda: import_urdf(BUILTIN_URDF, name="copy"))

    (tmp_path / "x" / "parts").mkdir(parents=True)
    (tmp_path / "x" / "parts" / "foot.xacro").write_text(XACRO_FOOT)
    xacro_path = tmp_path / "x" / "dog.urdf.xacro"
    xacro_path.write_text(XACRO_LEGS)
    start = time.perf_counter()
    import_urdf(xacro_path)
    xacro_first_s = time.perf_counter() - start
    xacro_s = _median(lambda: import_urdf(xacro_path), runs=7)

    report(
        "import",
        [
            ("import_urdf, sample with 4 x 20k-face meshes, median", import_s, "s", "< 1 s"),
            ("  first import in this process", first_s, "s", ""),
            ("baseline: yourdfpy.URDF.load, no meshes, median", bare_s, "s", ""),
            ("baseline: yourdfpy.URDF.load with meshes, median", meshes_s, "s", ""),
            ("import_urdf, built-in robot, median", builtin_s, "s", "< 1 s"),
            ("import_urdf, xacro with a leg macro, median", xacro_s, "s", "< 1 s"),
            ("  first xacro import (loads xacrodoc)", xacro_first_s, "s", ""),
        ],
    )
    assert import_s < TARGET_S
    assert first_s < TARGET_S
    assert builtin_s < TARGET_S
    assert xacro_s < TARGET_S
