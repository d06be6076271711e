"""What ``report.json`` says about each injected fault: when it was detected, by which DTC,
what the TCU did about it and how long that took."""

from __future__ import annotations

import numpy as np

from plant_sim.fault_injection import Fault
from tcu.diagnostics.dtc import DTC_TABLE
from tcu.safety.monitors import MESSAGE_GROUPS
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
# Bound on the reaction after the fault starts (s): frames lost → clutches open within 100 ms.
REACTION_BOUND_S = {
    "frame_loss": 0.1,
    "plant_silent": 0.1,
    "crc": 0.15,
    "counter_freeze": 0.15,
    "frame_delay": 0.1,
    "sensor_stuck": 0.6,
    "sensor_implausible": 0.6,
    "roller_stuck": 1.0,
    "torque_reduction_ignored": 1.0,
    "bus_flood": 2.0,
    "mu_step": 10.0,
}
_NAME = {d.fault_key: d for d in DTC_TABLE}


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


def fault_entries(faults: list[Fault], dtc_events: list, trace: dict) -> list[dict]:
    t = np.asarray(trace["t_s"], float)
    phase = np.asarray(trace["tcu_phase"], float)
    mode = np.asarray(trace["drive_mode"], float)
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
        out.append(
            {
                "kind": f.kind if not f.arg else f"{f.kind}:{f.arg}",
                "spec": f.spec,
                "t_injected": t0,
                "t_detected": det[0] if det else None,
                "dtc": det[1].display if det else None,
                "dtc_name": det[1].name if det else None,
                "reaction": reaction,
                "reaction_latency_s": (t_react - t0) if t_react is not None else None,
                "reaction_bound_s": REACTION_BOUND_S.get(f.kind),
            }
        )
    return out
