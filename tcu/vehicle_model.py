"""The TCU's nominal knowledge of the car: ratios, which shaft carries which gear, road load."""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.81
RAD_S_PER_RPM = math.pi / 30.0


def shaft_of(gear: int) -> int:
    """1 for odd gears (solid shaft, CL1), 2 for even gears and reverse (hollow shaft, CL2)."""
    return 1 if gear in (1, 3, 5) else 2


@dataclass(frozen=True)
class VehicleModel:
    ratios: tuple[float, ...]  # index by gear 1..6, and -1 (reverse) via ratio()
    reverse_overall: float
    final_drive_1: float
    final_drive_2: float
    tyre_radius_m: float
    mass_kg: float
    aero_k: float
    rolling_resistance: float
    efficiency: float
    engine_inertia: float
    drum_inertia: float
    shaft_inertia: tuple[float, float]
    output_inertia: float
    wheel_inertia: float

    @classmethod
    def from_config(cls, cfg: dict) -> VehicleModel:
        v, gb, dl, road = cfg["vehicle"], cfg["gearbox"], cfg["driveline"], cfg["road"]
        return cls(
            ratios=tuple(gb["ratios"]),
            reverse_overall=gb["reverse_ratio"] * gb["final_drive_2"],
            final_drive_1=gb["final_drive_1"],
            final_drive_2=gb["final_drive_2"],
            tyre_radius_m=v["tyre_radius_m"],
            mass_kg=v["mass_kg"],
            aero_k=0.5 * v["air_density_kgpm3"] * v["drag_coefficient"] * v["frontal_area_m2"],
            rolling_resistance=road["rolling_resistance"],
            efficiency=gb["efficiency"],
            engine_inertia=cfg["engine"]["inertia_kgm2"],
            drum_inertia=dl["drum_inertia_kgm2"],
            shaft_inertia=(dl["solid_shaft_inertia_kgm2"], dl["hollow_shaft_inertia_kgm2"]),
            output_inertia=dl["output_inertia_kgm2"],
            wheel_inertia=v["wheel_inertia_kgm2"],
        )

    def overall_ratio(self, gear: int) -> float:
        """Input-shaft speed / output speed for a gear (negative for reverse), 0 for neutral."""
        if gear == 0:
            return 0.0
        if gear == -1:
            return -self.reverse_overall
        fd = self.final_drive_2 if gear in (3, 4) else self.final_drive_1
        return self.ratios[gear - 1] * fd

    def accel_per_nm(self, gear: int) -> float:
        """Vehicle acceleration per Nm of clutch torque through ``gear`` (m/s² per Nm): the
        output's jerk is this times the clutch torque's rate."""
        return abs(self.overall_ratio(gear)) / (self.mass_kg * self.tyre_radius_m)

    def shaft_rpm_at(self, gear: int, vehicle_speed_kph: float) -> float:
        """Input-shaft speed of ``gear`` at a vehicle speed (magnitude, rpm)."""
        wheel_rad_s = vehicle_speed_kph / 3.6 / self.tyre_radius_m
        return abs(self.overall_ratio(gear) * wheel_rad_s) / RAD_S_PER_RPM

    def road_force_n(self, speed_mps: float) -> float:
        """Rolling + aero resistance (grade comes from the accelerometer)."""
        roll = self.rolling_resistance * self.mass_kg * G if abs(speed_mps) > 0.05 else 0.0
        sign = 1.0 if speed_mps >= 0 else -1.0
        return sign * (roll + self.aero_k * speed_mps * speed_mps)
