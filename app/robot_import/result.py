"""What an import found: the legs, joint map, feet, limits, mass and warnings, and the robot
folder it would write (``ImportResult.save`` writes it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from app.model.robot_files import ROBOT_FILE
from app.robot_import.feet import FootPoint
from app.robot_import.folder import RobotFolder

URDF_FILE = "robot.urdf"


@dataclass(frozen=True)
class LegReport:
    """One leg as found: its URDF joints, geometry at the zero pose (body frame) and foot."""

    joints: dict[str, str]  # hip / shoulder / knee -> URDF joint
    hip_xyz_m: tuple[float, float, float]
    link_lengths_m: tuple[float, float, float]  # hip->shoulder, shoulder->knee, knee->foot
    foot: FootPoint
    foot_body_m: tuple[float, float, float]  # the foot's contact point at the zero pose

    def to_dict(self) -> dict:
        return {
            "joints": self.joints,
            "hip_xyz_m": list(self.hip_xyz_m),
            "link_lengths_m": list(self.link_lengths_m),
            "foot_link": self.foot.link,
            "foot_xyz_m": list(self.foot.xyz_m),
            "foot_radius_m": self.foot.sphere_radius_m,
            "foot_source": self.foot.source,
            "foot_body_m": list(self.foot_body_m),
        }


@dataclass(frozen=True)
class ImportResult:
    """Everything the importer found, and the robot folder it would write."""

    name: str
    source: str
    urdf_robot_name: str
    base_link: str
    forward: str
    forward_source: str  # given | names | map | assumed
    label_source: str  # names | positions | map
    base_rotation: tuple[tuple[float, float, float], ...]
    joint_map: dict[str, str]
    legs: dict[str, LegReport]
    joint_limits: dict[str, dict[str, float | None]]
    mass_kg: float
    estimated_mass_kg: float  # of mass_kg: the links that had none, estimated from their shape
    estimated_links: tuple[str, ...]
    servo: str
    warnings: tuple[str, ...]
    folder: RobotFolder = field(repr=False)

    @property
    def feet(self) -> dict[str, dict]:
        return {
            leg: {
                "link": report.foot.link,
                "xyz_m": list(report.foot.xyz_m),
                "radius_m": report.foot.sphere_radius_m,
            }
            for leg, report in self.legs.items()
        }

    @property
    def urdf_text(self) -> str:
        return self.folder.text(URDF_FILE)

    def robot_json(self) -> dict:
        return self.folder.json(ROBOT_FILE)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "source": self.source,
            "urdf_robot_name": self.urdf_robot_name,
            "base_link": self.base_link,
            "forward": self.forward,
            "forward_source": self.forward_source,
            "label_source": self.label_source,
            "base_rotation": [list(row) for row in self.base_rotation],
            "joint_map": self.joint_map,
            "legs": {leg: report.to_dict() for leg, report in self.legs.items()},
            "joint_limits": self.joint_limits,
            "mass_kg": self.mass_kg,
            "estimated_mass_kg": self.estimated_mass_kg,
            "estimated_links": list(self.estimated_links),
            "servo": self.servo,
            "warnings": list(self.warnings),
        }

    def mass_summary(self) -> str:
        """The total mass and the share of it that came from estimates, in one line."""
        share = self.estimated_mass_kg / self.mass_kg if self.mass_kg > 0 else 0.0
        inertias = len(self.estimated_links)
        return (
            f"{self.mass_kg:.3f} kg, of which {self.estimated_mass_kg:.3f} kg "
            f"({100 * share:.0f} %) estimated (links without a mass); {inertias} link "
            "inertia(s) estimated"
        )

    def save(self, overwrite: bool = False, robots_dir: Path | None = None) -> Path:
        """Write the robot folder into the user's robot library; returns its path."""
        return self.folder.save(overwrite=overwrite, robots_dir=robots_dir)
