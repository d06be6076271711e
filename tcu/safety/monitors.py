"""Plausibility and communication monitors: raw fault flags per cycle, keyed like the DTC
table (tcu/diagnostics/dtc.py). Debounce and DTC status belong to the DtcManager; the
controller's reactions use the debounced state.
"""

from __future__ import annotations

import math

from tcu.signals import Phase, TcuInputs, TcuOutputs
from tcu.vehicle_model import RAD_S_PER_RPM, VehicleModel, shaft_of

MESSAGE_GROUPS = {
    "ENGINE_STATUS": "engine",
    "WHEEL_SPEEDS": "chassis",
    "DRIVER_CONTROLS": "chassis",
    "TRANS_SPEEDS": "transmission",
    "CLUTCH_GEAR_STATUS": "transmission",
}
ROLLER_TOLERANCE_MM = 4.0
SPEED_TOLERANCE_RPM = 150.0
LOCKED_TOLERANCE_RPM = 80.0
FLOOD_FRAMES_PER_CYCLE = 15
# A torque reduction is answered when the engine torque is within max(25 Nm, 25 %) of what
# the engine ECU's interface promises for the request; the engine gets 80 ms to get there. A
# fast (spark) request promises the request itself; a slow (air-path) one, the request through
# the throttle / manifold lag (150 ms first order on the engine data sheet; the monitor allows
# twice that), from the torque the engine gave when the request began.
TORQUE_ANSWER_TIME_S = 0.08
TORQUE_ANSWER_AIR_TIME_CONSTANT_S = 0.3
TORQUE_ANSWER_MARGIN_NM = 25.0
TORQUE_ANSWER_MARGIN_FRACTION = 0.25
_LINK_KINDS = ("timeout", "crc", "counter")
# The monitors' flag keys, built once (in the order they are reported).
_GROUPS = tuple(dict.fromkeys(MESSAGE_GROUPS.values()))
_LINK_KEYS = tuple((group, tuple(f"{k}.{group}" for k in _LINK_KINDS)) for group in _GROUPS)
_ALL_LINKS_OK = {key: False for _, keys in _LINK_KEYS for key in keys}
_ROLLER_KEYS = ("actuator.cl1_position", "actuator.cl2_position")
_SHAFT_KEYS = ("sensor.is1_speed", "sensor.is2_speed")
_THERMAL_KEYS = (
    ("thermal.cl1_warn", "thermal.cl1_critical"),
    ("thermal.cl2_warn", "thermal.cl2_critical"),
)


def expected_air_gain(dt: float) -> float:
    """Share of the way to a slow (air-path) request the engine is expected to go in dt."""
    return -math.expm1(-dt / TORQUE_ANSWER_AIR_TIME_CONSTANT_S) if dt > 0.0 else 0.0


def expected_answer(lagged: float, req: float, fast: bool, dt: float) -> tuple[float, float]:
    """One step of what the engine should give for a torque reduction request: (the slow
    request's lagged value, carried to the next step; the torque expected now). A fast
    (spark) request promises the request itself; a slow (air-path) one, the request through
    the air-path lag from ``lagged``, never below the request."""
    if fast:
        return req, req
    lagged += (req - lagged) * expected_air_gain(dt)
    return lagged, max(lagged, req)


class SafetyMonitors:
    def __init__(
        self, model: VehicleModel, warn_c: float, critical_c: float, actuator_rate_mm_per_s: float
    ):
        self.model = model
        self.actuator_rate = actuator_rate_mm_per_s
        self._expected_roller = [0.0, 0.0]  # where a healthy actuator would be now
        self._t_prev: float | None = None
        self.warn_c = warn_c
        self.critical_c = critical_c
        self._unknown_seen = 0
        self._reduction_since: float | None = None
        self._reduction_expected = 0.0  # what the engine should give now (slow request)
        self._gear_target_since: dict[int, tuple[int, float]] = {}

    def update(
        self, inp: TcuInputs, prev: TcuOutputs | None, t: float, temps_c: tuple[float, float]
    ) -> dict[str, bool]:
        # Communication, per message group: timeout / CRC / counter.
        link_faults = inp.link_faults
        if not link_faults:
            f = _ALL_LINKS_OK.copy()
        else:
            f = {}
            groups: dict[str, str | None] = {}
            for name, group in MESSAGE_GROUPS.items():
                kind = link_faults.get(name)
                if kind is not None and groups.get(group) is None:
                    groups[group] = kind
                groups.setdefault(group, None)
            for group, keys in _LINK_KEYS:
                kind = groups[group]
                if kind == "range":
                    kind = "crc"
                for k, key in zip(_LINK_KINDS, keys, strict=True):
                    f[key] = kind == k
        flood = inp.unknown_frames - self._unknown_seen
        self._unknown_seen = inp.unknown_frames
        f["bus.overload"] = flood > FLOOD_FRAMES_PER_CYCLE
        speeds_ok = inp.speeds_valid and inp.wheel_valid and inp.actuators_valid
        if speeds_ok:
            locked = None
            if prev is not None and prev.phase == Phase.LOCKED and prev.current_gear:
                locked = shaft_of(prev.current_gear) - 1
            self._speed_checks(inp, f, locked)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        if prev is not None and inp.actuators_valid:
            step = self.actuator_rate * dt
            expected = self._expected_roller
            for i, cmd, meas in (
                (0, prev.cl1_roller_cmd_mm, inp.cl1_roller_mm),
                (1, prev.cl2_roller_cmd_mm, inp.cl2_roller_mm),
            ):
                e = expected[i]
                e = min(max(cmd, e - step), e + step)  # the actuator's own rate limit
                expected[i] = e
                f[_ROLLER_KEYS[i]] = abs(meas - e) > ROLLER_TOLERANCE_MM
            f["gear.odd_engagement"] = self._gear_mismatch(
                0, prev.odd_gear_target, inp.odd_gear_engaged, t
            )
            f["gear.even_engagement"] = self._gear_mismatch(
                1, prev.even_gear_target, inp.even_gear_engaged, t
            )
        if prev is None or not inp.engine_valid:
            # The engine's torque is unknown: no verdict (the DTC neither sets nor heals),
            # and a request is judged afresh, from its 80 ms on, once it is known again.
            self._reduction_since = None
        else:
            self._torque_reduction(inp, prev, t, dt, f)
        if inp.engine_valid and inp.wheel_valid:
            f["driver.pedal_brake"] = inp.pedal_pct > 25.0 and inp.brake_pct > 25.0
        for i in (0, 1):
            warn_key, critical_key = _THERMAL_KEYS[i]
            f[warn_key] = temps_c[i] > self.warn_c
            f[critical_key] = temps_c[i] > self.critical_c
        return f

    def _torque_reduction(
        self, inp: TcuInputs, prev: TcuOutputs, t: float, dt: float, f: dict[str, bool]
    ) -> None:
        if prev.torque_req_mode != 1:
            self._reduction_since = None
            f["engine.torque_reduction"] = False
            return
        req = prev.torque_req_nm
        if self._reduction_since is None:
            self._reduction_since = t
            self._reduction_expected = inp.engine_torque_nm
        self._reduction_expected, expected = expected_answer(
            self._reduction_expected, req, prev.torque_req_fast, dt
        )
        answered = inp.engine_torque_nm <= expected + max(
            TORQUE_ANSWER_MARGIN_NM, TORQUE_ANSWER_MARGIN_FRACTION * abs(req)
        )
        f["engine.torque_reduction"] = (
            t - self._reduction_since > TORQUE_ANSWER_TIME_S and not answered
        )

    def _speed_checks(self, inp: TcuInputs, f: dict[str, bool], locked_clutch: int | None) -> None:
        m = self.model
        n_out = inp.output_speed_rpm
        # Output speed against the wheel speed (two independent sensors).
        n_out_from_wheel = inp.vehicle_speed_kph / 3.6 / m.tyre_radius_m / RAD_S_PER_RPM
        limit = 50.0 + 0.1 * abs(n_out_from_wheel)
        f["sensor.output_speed"] = abs(n_out - n_out_from_wheel) > limit
        for i, gear, n_shaft in (
            (0, inp.odd_gear_engaged, inp.shaft1_speed_rpm),
            (1, inp.even_gear_engaged, inp.shaft2_speed_rpm),
        ):
            key = _SHAFT_KEYS[i]
            if locked_clutch == i:
                # The driving clutch is locked: its shaft turns with the engine.
                n_e = inp.engine_speed_rpm
                if abs(n_shaft - n_e) > LOCKED_TOLERANCE_RPM + 0.02 * n_e:
                    f[key] = True
                    continue
            if gear == 0 or abs(n_out_from_wheel) < 30.0:
                continue  # not testable now: the DTC neither sets nor heals
            expected = abs(m.overall_ratio(gear) * n_out_from_wheel)
            f[key] = abs(n_shaft - expected) > SPEED_TOLERANCE_RPM + 0.08 * expected

    def _gear_mismatch(self, shaft: int, target: int, engaged: int, t: float) -> bool:
        last = self._gear_target_since.get(shaft)
        if last is None or last[0] != target:
            self._gear_target_since[shaft] = (target, t)
            return False
        # A gear change takes < 0.5 s when the clutch is open; longer means it is not obeying.
        return engaged != target and t - last[1] > 1.0
