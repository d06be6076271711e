"""What ``report.json`` says about each injected fault: when it was detected, by which DTC,
what the TCU did about it and how long that took.

A fault is not always observable when it is injected: a stuck speed sensor reads right until
the speed moves away from the frozen value, an ignored torque reduction shows only when a
reduction is asked for, a stuck roller only when its command moves. ``t_observable``
(:func:`observable_from`, computed from the plant truth with the monitor's own tolerances) is
the first moment the fault shows; the reaction latency is counted from it (``t_injected`` is
kept) and bounded per kind by :func:`reaction_bounds`, which is built from the monitors'
debounce times.
"""

from __future__ import annotations

import numpy as np

from plant_sim.fault_injection import Fault
from tcu.diagnostics.dtc import DTC_TABLE
from tcu.safety.monitors import (
    LOCKED_TOLERANCE_RPM,
    MESSAGE_GROUPS,
    ROLLER_TOLERANCE_MM,
    SPEED_TOLERANCE_RPM,
    TORQUE_ANSWER_MARGIN_FRACTION,
    TORQUE_ANSWER_MARGIN_NM,
    TORQUE_ANSWER_TIME_S,
    expected_answer,
)
from tcu.signals import DriveMode, Phase

SIGNAL_KEYS = {
    "InputShaft1Speed": ("sensor.is1_speed",),
    "InputShaft2Speed": ("sensor.is2_speed",),
    "OutputSpeed": ("sensor.output_speed",),
    "VehicleSpeed": ("sensor.output_speed",),
    "Cl1RollerPos": ("actuator.cl1_position",),
    "Cl2RollerPos": ("actuator.cl2_position",),
    "OddGearEngaged": ("gear.odd_engagement",),
    "EvenGearEngaged": ("gear.even_engagement",),
    "BrakePedal": ("driver.pedal_brake",),
    "AccelPedalPos": ("driver.pedal_brake",),
}
_NAME = {d.fault_key: d for d in DTC_TABLE}
REACT_CYCLES = 2  # the debounced fault reaches the reaction within two cycles


def _debounced(fault_key: str, cycle_s: float, monitor_s: float = 0.0) -> float:
    """Bound from the moment a fault shows: the monitor's own wait, the DTC's set cycles (of
    the TCU cycle), one plant frame (its period is the TCU cycle's, DBC) and the reaction's
    cycles."""
    cycles = _NAME[fault_key].set_cycles + REACT_CYCLES
    return round(monitor_s + cycles * cycle_s + cycle_s, 3)


def reaction_bounds(cfg: dict) -> dict[str, float]:
    """Reaction bound per kind (s), from t_observable, for this configuration. Lost / invalid
    plant frames: both clutches open within 100 ms (the requirement; a frame failing CRC or
    counter is not used, i.e. lost). The others: the detecting monitor's debounce (README's
    DTC table); at the default 10 ms cycle the comments' figures."""
    cycle_s = cfg["tcu"]["cycle_ms"] / 1000.0
    rate = cfg["tcu"]["actuator_rate_mm_per_s"]
    return {
        "frame_loss": 0.1,
        "plant_silent": 0.1,
        "crc": 0.1,
        "counter_freeze": 0.1,
        "frame_delay": 0.1,
        "sensor_stuck": _debounced("sensor.is1_speed", cycle_s),  # 20 cycles: 0.23 s
        "sensor_implausible": _debounced("sensor.is1_speed", cycle_s),
        # 30 cycles, + the roller monitor's rate model reaching 4 mm off: 0.346 s
        "roller_stuck": _debounced("actuator.cl1_position", cycle_s, ROLLER_TOLERANCE_MM / rate),
        # the engine's 80 ms to answer, then 10 cycles: 0.21 s
        "torque_reduction_ignored": _debounced(
            "engine.torque_reduction", cycle_s, TORQUE_ANSWER_TIME_S
        ),
        "bus_flood": _debounced("bus.overload", cycle_s),  # 100 cycles: 1.03 s
        "mu_step": 10.0,  # friction adaptation, not a monitor
    }


_SHAFT_SIGNALS = {"InputShaft1Speed": 1, "InputShaft2Speed": 2}


def observable_from(f: Fault, trace: dict, t0: float, cfg: dict) -> float | None:
    """When the fault first shows (None: not within the trace), from the plant truth in the
    trace and the TCU's commands, with the rule of the monitor that detects it:

    - input shaft speed stuck / implausible: the sensor's reading (the truth at injection,
      or 60 % of the truth) is off by more than the speed monitor's tolerance while the
      monitor can test it (a gear engaged on that half with the output turning >= 30 rpm,
      or the TCU in LOCKED on a gear of that half: off the engine speed by its tolerance).
    - roller stuck: the roller is more than 4 mm from where a healthy actuator following
      the command at its rate would be.
    - torque reduction ignored: the start of the first reduction request that the engine
      does not answer (by the monitor's margin, against the request or, for a slow one, the
      request through the monitor's air-path lag) for the monitor's 80 ms and the DTC's set
      cycles after it; a shorter one cannot be told from a slow engine.
    - every other kind (frames, bus, friction): at injection.
    """
    t = np.asarray(trace["t_s"], float)
    after = t >= t0 - 1e-9
    if not after.any():
        return None
    i0 = int(np.argmax(after))
    shows = None
    if f.kind in ("sensor_stuck", "sensor_implausible") and f.arg in _SHAFT_SIGNALS:
        k = _SHAFT_SIGNALS[f.arg]
        truth = np.asarray(trace[f"shaft{k}_speed_rpm"], float)
        read = np.full_like(truth, truth[i0]) if f.kind == "sensor_stuck" else 0.6 * truth
        gear = np.asarray(trace["odd_gear" if k == 1 else "even_gear"], float)
        rpm_per_kph = 1.0 / 3.6 / cfg["vehicle"]["tyre_radius_m"] * 30.0 / np.pi
        n_out = np.abs(np.asarray(trace["vehicle_speed_kph"], float)) * rpm_per_kph
        testable = (gear != 0) & (n_out >= 30.0)
        off = np.abs(read - truth) > SPEED_TOLERANCE_RPM + 0.08 * np.abs(truth)
        n_e = np.asarray(trace["engine_speed_rpm"], float)
        # the monitor's locked-clutch check: the TCU in LOCKED on a gear of this half
        gear_now = np.asarray(trace["gear"], float)
        half = np.where(gear_now == 0, 0, np.where(np.isin(gear_now, (1, 3, 5)), 1, 2))
        locked = (np.asarray(trace["tcu_phase"], float) == int(Phase.LOCKED)) & (half == k)
        off_locked = np.abs(read - n_e) > LOCKED_TOLERANCE_RPM + 0.02 * n_e
        shows = (testable & off) | (locked & off_locked)
    elif f.kind == "roller_stuck":
        rate = cfg["tcu"]["actuator_rate_mm_per_s"]
        cmd = np.asarray(trace[f"{f.arg}_roller_cmd_mm"], float)
        pos = np.asarray(trace[f"{f.arg}_roller_mm"], float)
        expected = np.empty_like(cmd)
        e = pos[i0]
        for i in range(i0, len(t)):
            step = rate * (t[i] - t[i - 1]) if i > 0 else 0.0
            e = min(max(cmd[i], e - step), e + step)
            expected[i] = e
        expected[:i0] = pos[:i0]
        shows = np.abs(pos - expected) > ROLLER_TOLERANCE_MM
    elif f.kind == "torque_reduction_ignored":
        mode = np.asarray(trace["torque_req_mode"], float) == 1
        req = np.asarray(trace["torque_req_nm"], float)
        eng = np.asarray(trace["engine_torque_nm"], float)
        # (a trace rebuilt from a bus log without the column: every request taken as fast)
        fast = np.asarray(trace.get("torque_req_fast", np.ones(len(t))), float) == 1
        # what the engine should give: the request (fast), or the request through the air
        # path's lag from the torque at the start of the request (slow), as the monitor has it
        expected = req.copy()
        e = 0.0
        for k in range(len(t)):
            if not mode[k]:
                continue
            if k == 0 or not mode[k - 1]:
                e = eng[k]
            dt_k = t[k] - t[k - 1] if k else 0.0
            e, expected[k] = expected_answer(e, req[k], bool(fast[k]), dt_k)
        margin = np.maximum(TORQUE_ANSWER_MARGIN_NM, TORQUE_ANSWER_MARGIN_FRACTION * np.abs(req))
        unanswered = mode & (eng > expected + margin)
        cycle_s = cfg["tcu"]["cycle_ms"] / 1000.0
        need = TORQUE_ANSWER_TIME_S + _NAME["engine.torque_reduction"].set_cycles * cycle_s
        shows = np.zeros(len(t), dtype=bool)
        i = i0
        while i < len(t):  # request episodes from the injection on
            if not mode[i]:
                i += 1
                continue
            j = i
            while j < len(t) and mode[j]:
                j += 1
            run = 0
            for k in range(i, j):  # unanswered long enough after the start of the request
                run = run + 1 if unanswered[k] and t[k] - t[i] > TORQUE_ANSWER_TIME_S else 0
                if t[k] - t[i] >= need - 1e-9 and run * cycle_s >= need - TORQUE_ANSWER_TIME_S:
                    shows[i] = True
                    break
            if shows[i]:
                break
            i = j
    else:
        return float(t[i0])
    shows = shows & after
    return float(t[np.argmax(shows)]) if shows.any() else None


def expected_keys(f: Fault) -> tuple[str, ...]:
    if f.kind == "plant_silent":
        return ("timeout.engine", "timeout.chassis", "timeout.transmission")
    if f.kind in ("frame_loss", "frame_delay", "crc", "counter_freeze"):
        msg = f.arg.split(":")[0]
        group = MESSAGE_GROUPS.get(msg)
        if group is None:
            return ()  # a TCU frame: the plant's command check reacts, not a TCU DTC
        kind = {
            "frame_loss": "timeout",
            "frame_delay": "timeout",
            "crc": "crc",
            "counter_freeze": "counter",
        }[f.kind]
        return (f"{kind}.{group}",)
    if f.kind in ("sensor_stuck", "sensor_implausible"):
        return SIGNAL_KEYS.get(f.arg, ())
    if f.kind == "roller_stuck":
        return (f"actuator.{f.arg}_position",)
    if f.kind == "torque_reduction_ignored":
        return ("engine.torque_reduction",)
    if f.kind == "bus_flood":
        return ("bus.overload",)
    return ()


def fault_entries(faults: list[Fault], dtc_events: list, trace: dict, cfg: dict) -> list[dict]:
    """One report entry per fault; ``reaction_latency_s`` counts from ``t_observable`` (or
    from the injection when the fault never showed within the run)."""
    t = np.asarray(trace["t_s"], float)
    phase = np.asarray(trace["tcu_phase"], float)
    mode = np.asarray(trace["drive_mode"], float)
    bounds = reaction_bounds(cfg)
    out = []
    for f in faults:
        t0 = f.t_injected if f.t_injected is not None else f.start_s
        keys = expected_keys(f)
        det = None
        for ev in dtc_events:
            d = next((x for x in DTC_TABLE if x.code == ev.code), None)
            if (
                ev.kind == "test_failed"
                and ev.t_s >= t0 - 1e-9
                and d
                and (not keys or d.fault_key in keys)
            ):
                det = (ev.t_s, d)
                break
        after = t >= t0 - 1e-9
        reaction, t_react = None, None
        # A reaction is a state entered at or after the injection: a SAFE_OPEN or a degraded
        # mode that an earlier fault had already brought about is not this fault's reaction.
        safe_state = phase == int(Phase.SAFE_OPEN)
        safe = after & safe_state & ~np.concatenate(([False], safe_state[:-1]))
        degraded = (int(DriveMode.LIMP_ODD), int(DriveMode.LIMP_EVEN), int(DriveMode.SAFE))
        limp_state = np.isin(mode, degraded)
        limp = after & limp_state & (mode != np.concatenate(([np.nan], mode[:-1])))
        if safe.any():
            t_react, reaction = float(t[np.argmax(safe)]), "both clutches open (SAFE_OPEN)"
        if limp.any():
            tl = float(t[np.argmax(limp)])
            m = DriveMode(int(mode[np.argmax(limp)])).name
            if t_react is None or tl < t_react:
                t_react, reaction = tl, f"limp home: {m}"
        if reaction is None and f.kind == "mu_step":
            corr = np.asarray(trace["mu_corr1"], float)
            i0 = int(np.argmax(after)) if after.any() else 0
            moved = after & (np.abs(corr - corr[i0]) > 0.05)
            if moved.any():
                t_react, reaction = float(t[np.argmax(moved)]), "friction adaptation"
        if reaction is None and after.any() and (safe_state | limp_state)[np.argmax(after)]:
            i0 = int(np.argmax(after))
            state = "SAFE_OPEN" if safe_state[i0] else DriveMode(int(mode[i0])).name
            t_react, reaction = t0, f"already {state} (an earlier fault's reaction)"
        if reaction is None and det is not None:
            t_react, reaction = det[0], "DTC only (no degraded mode needed)"
        t_obs = observable_from(f, trace, t0, cfg)
        t_from = t_obs if t_obs is not None else t0
        if t_react is not None and t_react < t_from:
            t_from = t0  # reacted before it showed (e.g. an earlier fault's state): as injected
        out.append(
            {
                "kind": f.kind if not f.arg else f"{f.kind}:{f.arg}",
                "spec": f.spec,
                "t_injected": t0,
                "t_observable": t_obs,
                "t_detected": det[0] if det else None,
                "dtc": det[1].display if det else None,
                "dtc_name": det[1].name if det else None,
                "reaction": reaction,
                "reaction_latency_s": (t_react - t_from) if t_react is not None else None,
                "reaction_bound_s": bounds.get(f.kind),
            }
        )
    return out
