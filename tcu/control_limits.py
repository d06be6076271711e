"""Fixed limits and small helpers shared by the controller's parts."""

from __future__ import annotations

from tcu.signals import Phase
from tcu.vehicle_model import shaft_of

TIE_UP_GUARD_NM = 20.0
LIMP_MAX_RPM = 5000.0  # limp home on one half: the lower neighbour only below this speed
OPEN_PHASES = (Phase.NEUTRAL_OPEN, Phase.COAST_OPEN, Phase.SAFE_OPEN)
REV_LIMIT_START_RPM = 3000.0
REV_LIMIT_END_RPM = 4500.0
REV_LIMIT_TORQUE_NM = 60.0
BRAKE_OVERRIDE_NM = 20.0
SHIFT_PHASES = (Phase.SHIFT_PREP, Phase.TORQUE_PHASE, Phase.INERTIA_PHASE, Phase.LOCKUP)
WALKING_SPEED_KPH = 5.0
COMMAND_FRAME_S = 0.010  # DBC cycle time of TCU_TORQUE_REQ and TCU_ACTUATOR_CMD (any TCU cycle)


def clutch_of(gear: int) -> int:
    """0 for CL1 (odd gears), 1 for CL2 (even gears and reverse)."""
    return shaft_of(gear) - 1
