"""Shift schedule (seed Fig. 8.11): upshift lines over pedal × vehicle speed, downshift lines
below them by a hysteresis, kickdown, and the manual-mode limits."""

from __future__ import annotations

from tcu.control_limits import clutch_of
from tcu.shift_profiles import interp as _interp


class ShiftSchedule:
    def __init__(self, cal: dict, shaft_rpm_at, redline_rpm: float):
        self.pedal = cal["pedal_pct"]
        self.up = [cal[f"up_{n}_{n + 1}_kph"] for n in range(1, 6)]
        for n, line in enumerate(self.up, start=1):
            if len(line) != len(self.pedal):
                raise ValueError(f"tcu.schedule.up_{n}_{n + 1}_kph needs {len(self.pedal)} values")
        self.hyst = cal["hysteresis_kph"]
        self.kickdown_pedal = cal["kickdown_pedal_pct"]
        self.kickdown_rpm = cal["downshift_target_rpm"]
        self.kickdown_max_rpm = cal["kickdown_max_rpm"]
        self.predict_horizon_s = cal["kickdown_predict_horizon_s"]
        self.predict_min_rate = cal["kickdown_predict_min_rate_pct_s"]
        self.manual_min_rpm = cal["manual_min_rpm"]
        self.manual_overspeed_rpm = cal["manual_overspeed_rpm"]
        self.shaft_rpm_at = shaft_rpm_at
        self.redline = redline_rpm

    def upshift_kph(self, gear: int, pedal_pct: float) -> float:
        return _interp(self.pedal, self.up[gear - 1], pedal_pct)

    def downshift_kph(self, gear: int, pedal_pct: float) -> float:
        """Speed below which gear -> gear-1 is requested."""
        return self.upshift_kph(gear - 1, pedal_pct) - _interp(self.pedal, self.hyst, pedal_pct)

    def kickdown_asked(self, kickdown: bool, pedal_pct: float) -> bool:
        """The driver asks for a kickdown: the switch, or the pedal at the kickdown point."""
        return kickdown or pedal_pct >= self.kickdown_pedal

    def automatic(self, gear: int, speed_kph: float, pedal_pct: float, kickdown: bool) -> int:
        """Desired gear in D."""
        if gear < 1:
            return 1
        if self.kickdown_asked(kickdown, pedal_pct):
            # Lowest gear whose engine speed stays below the kickdown target.
            for g in range(1, gear):
                if self.shaft_rpm_at(g, speed_kph) < self.kickdown_rpm:
                    return g
        g = gear
        while g < 6 and speed_kph > self.upshift_kph(g, pedal_pct):
            g += 1
        if g != gear:
            return g
        while g > 1 and speed_kph < self.downshift_kph(g, pedal_pct):
            g -= 1
        return g

    def kickdown_step(self, gear: int, desired: int, speed_kph: float) -> int:
        """The gear a kickdown from ``gear`` to ``desired`` shifts to in one shift: a target on
        the same shaft (6→4) becomes one gear lower, on the other shaft (6→3), while that one
        stays below kickdown_max_rpm; else the gear between (6→5)."""
        if clutch_of(desired) != clutch_of(gear):
            return desired
        lower = desired - 1
        if (
            desired < gear
            and lower >= 1
            and self.shaft_rpm_at(lower, speed_kph) < self.kickdown_max_rpm
        ):
            return lower
        return gear + (1 if desired > gear else -1)

    def predicted_kickdown(self, gear: int, speed_kph: float, pedal_pct: float, rate_pct_s: float):
        """The gear a kickdown would shift to if the pedal, going down at ``rate_pct_s``, is
        to pass the kickdown point within predict_horizon_s (None: no kickdown expected, or
        it would stay in ``gear``). A DCT pre-selects it on the idle shaft, so that the
        synchroniser has done its work when the shift is decided."""
        if gear < 2 or rate_pct_s < self.predict_min_rate:
            return None
        if pedal_pct + rate_pct_s * self.predict_horizon_s < self.kickdown_pedal:
            return None
        desired = self.automatic(gear, speed_kph, 100.0, True)
        if desired >= gear:
            return None
        step = self.kickdown_step(gear, desired, speed_kph)
        return step if step < gear else None

    def manual(self, gear: int, speed_kph: float, request: int) -> int:
        """Desired gear in M after a +1/−1 request, with lugging and overspeed protection."""
        g = min(max(gear + request, 1), 6)
        if request < 0 and self.shaft_rpm_at(g, speed_kph) > self.manual_overspeed_rpm:
            g = gear  # refused: would overspeed the engine
        if request > 0 and g > 1 and self.shaft_rpm_at(g, speed_kph) < self.manual_min_rpm:
            g = gear  # refused: would lug the engine
        while g < 6 and self.shaft_rpm_at(g, speed_kph) > self.manual_overspeed_rpm + 150:
            g += 1  # forced upshift at the redline
        while g > 1 and self.shaft_rpm_at(g, speed_kph) < self.manual_min_rpm - 250:
            g -= 1  # forced downshift before lugging
        return g
