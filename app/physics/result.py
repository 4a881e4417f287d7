"""The outcome of one physics check: metrics, time series, and the simulated motion."""

from __future__ import annotations

import csv
import io
from dataclasses import asdict, dataclass

import numpy as np

from app.model.geometry import JOINTS, LEGS, ServoSpec
from app.physics.metrics import PhysicsMetrics, RunRecord, roll_pitch_yaw
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitParams, GaitPlan

JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)


@dataclass(frozen=True)
class PhysicsResult:
    """A simulated run. Series are sampled every ``settings.sample_interval_s`` from t = 0,
    when the gait starts after settling, in the gait's world frame (``app.physics.metrics``)."""

    params: GaitParams
    settings: SimulationSettings
    robot_name: str
    servo: ServoSpec
    record: RunRecord
    metrics: PhysicsMetrics
    wall_time_s: float
    physics_steps: int

    # --- what the designer reads ---------------------------------------------------------

    @property
    def times_s(self) -> np.ndarray:
        return self.record.times_s

    @property
    def body_pos_m(self) -> np.ndarray:
        """(S, 3) body frame origin in the world."""
        return self.record.body_pos_m

    @property
    def body_quat_wxyz(self) -> np.ndarray:
        """(S, 4) body orientation in the world, (w, x, y, z)."""
        return self.record.body_quat_wxyz

    @property
    def joint_angles_rad(self) -> np.ndarray:
        """(S, 4, 3) simulated joint angles, same convention as ``GaitPlan.joint_angles_rad``."""
        return self.record.joint_angles_rad

    @property
    def body_rpy_rad(self) -> np.ndarray:
        """(S, 3) roll, pitch, yaw."""
        return roll_pitch_yaw(self.record.body_quat_wxyz)

    @property
    def forward_speed_mps(self) -> np.ndarray:
        """(S,) forward speed averaged over the last gait cycle (over the run so far at first)."""
        t, x = self.record.times_s, self.record.body_pos_m[:, 0]
        back = np.searchsorted(t, t - self.params.period_s - 1e-9)
        span = t - t[back]
        speed = np.divide(x - x[back], span, out=np.zeros_like(x), where=span > 0)
        if speed.size > 1:
            speed[0] = speed[1]
        return speed

    @property
    def real_time_factor(self) -> float:
        simulated = self.physics_steps * self.settings.timestep_s
        return simulated / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def is_for(self, plan: GaitPlan) -> bool:
        """True while ``plan`` is what this result simulated (else it is stale)."""
        return (
            plan.params == self.params
            and plan.robot.name == self.robot_name
            and (plan.robot.servo == self.servo)
        )

    def pose_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(body position (3,), body quaternion wxyz (4,), joint angles (4, 3)) nearest ``t_s``."""
        t = self.record.times_s
        k = int(np.clip(np.rint(t_s / self.settings.sample_interval_s), 0, t.size - 1))
        return self.body_pos_m[k], self.body_quat_wxyz[k], self.joint_angles_rad[k]

    def chart_series(self, max_points: int = 2000) -> dict[str, list[float]]:
        """Columns for a uPlot chart: time (s), roll and pitch (deg), forward speed (m/s)."""
        step = max(1, int(np.ceil(self.times_s.size / max_points)))
        rpy = np.degrees(self.body_rpy_rad[::step])
        return {
            "t_s": self.times_s[::step].round(6).tolist(),
            "roll_deg": rpy[:, 0].round(4).tolist(),
            "pitch_deg": rpy[:, 1].round(4).tolist(),
            "forward_speed_mps": self.forward_speed_mps[::step].round(6).tolist(),
            "planned_speed_mps": [self.metrics.planned_speed_mps] * len(rpy),
        }

    # --- output ---------------------------------------------------------------------------

    def summary(self) -> str:
        m = self.metrics
        speed = f"{m.mean_forward_speed_mps:.3f} of {m.planned_speed_mps:.3f} m/s planned"
        fell = f"FELL at {m.fell_at_s:.2f} s ({m.fall_reason})" if m.fell else "stayed up"
        return (
            f"{self.settings.cycles} cycles ({self.settings.interpolation}): {speed}, "
            f"roll max {np.degrees(m.roll_max_rad):.1f}°, pitch max "
            f"{np.degrees(m.pitch_max_rad):.1f}°, {fell}"
        )

    def to_dict(self, series: bool = False) -> dict:
        data = {
            "robot": self.robot_name,
            "servo": asdict(self.servo),
            "params": self.params.model_dump(mode="json"),
            "settings": self.settings.model_dump(mode="json"),
            "metrics": self.metrics.to_dict(),
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.real_time_factor,
        }
        if series:
            data["series"] = self.series_dict()
        return data

    def series_dict(self) -> dict:
        """Every sample: time, body pose, joint angles, commands, torques, feet, contacts."""
        names = list(JOINT_NAMES)
        S = self.times_s.size
        return {
            "legs": list(LEGS),
            "joint_names": names,
            "t_s": self.times_s.tolist(),
            "body_pos_m": self.body_pos_m.tolist(),
            "body_quat_wxyz": self.body_quat_wxyz.tolist(),
            "body_rpy_rad": self.body_rpy_rad.tolist(),
            "joint_angles_rad": self.joint_angles_rad.reshape(S, 12).tolist(),
            "commanded_rad": self.record.commanded_rad.reshape(S, 12).tolist(),
            "joint_torque_nm": self.record.joint_torque_nm.reshape(S, 12).tolist(),
            "feet_m": self.record.feet_m.tolist(),
            "foot_contact": self.record.foot_contact.tolist(),
        }

    def csv_columns(self) -> list[str]:
        names = JOINT_NAMES
        return (
            ["t_s", "body_x_m", "body_y_m", "body_z_m", "roll_rad", "pitch_rad", "yaw_rad"]
            + ["body_qw", "body_qx", "body_qy", "body_qz"]
            + [f"{n}_rad" for n in names]
            + [f"{n}_cmd_rad" for n in names]
            + [f"{n}_torque_nm" for n in names]
            + [f"{leg}_foot_{axis}_m" for leg in LEGS for axis in "xyz"]
            + [f"{leg}_contact" for leg in LEGS]
        )

    def to_csv(self) -> str:
        S = self.times_s.size
        columns = np.concatenate(
            [
                self.times_s[:, None],
                self.body_pos_m,
                self.body_rpy_rad,
                self.body_quat_wxyz,
                self.joint_angles_rad.reshape(S, 12),
                self.record.commanded_rad.reshape(S, 12),
                self.record.joint_torque_nm.reshape(S, 12),
                self.record.feet_m.reshape(S, 12),
            ],
            axis=1,
        )
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(self.csv_columns())
        contact = self.record.foot_contact.astype(int)
        for k in range(S):
            writer.writerow([f"{v:.6f}" for v in columns[k] + 0.0] + contact[k].tolist())
        return out.getvalue()
