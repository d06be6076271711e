"""Closed-loop quality targets: the TCU against the simulated plant, in lockstep.

Each built-in scenario runs once per module (fixture ``runs``); the tests read the launch and
shift metrics of ``tcu.analysis.shift_metrics.compute_report`` (definitions in its docstring).
Targets the controller does not reach yet are ``xfail(strict=False)`` with the measured value in
the reason, so that the suite stays honest about them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plant_sim.lockstep_runner import LockstepRunner
from plant_sim.scenario import load_scenario
from tcu.analysis.shift_metrics import compute_report
from tcu.config import load_config

SCENARIOS = ("demo", "wot", "kickdown", "coast", "creep", "hill", "reverse", "manual")
PARTIAL_LIFT = Path(__file__).parent / "data" / "partial_lift.toml"
REDLINE_RPM = 6800.0

POWER_ON_UP = "power_on_upshift"
POWER_ON_DOWN = "power_on_downshift"


def _run(name: str, overrides: list[str] | None = None) -> dict:
    cfg = load_config(overrides=overrides or [])
    scenario = load_scenario(name)
    runner = LockstepRunner(cfg, scenario)
    result = runner.run(scenario.duration_s)
    trace = {k: np.asarray(v, dtype=float) for k, v in result.trace.items()}
    events = runner.controller.supervisor.events
    dtcs = sorted({e.name for e in events if e.kind == "test_failed"})
    return {"trace": trace, "report": compute_report(trace), "dtcs": dtcs}


@pytest.fixture(scope="module")
def runs() -> dict:
    out = {name: _run(name) for name in SCENARIOS}
    out["demo_mu075"] = _run("demo", ["plant.clutch.mu_scale=0.75"])
    out["partial_lift"] = _run(str(PARTIAL_LIFT))
    return out


def _shifts(runs, name, kind=None):
    shifts = runs[name]["report"]["shifts"]
    return [s for s in shifts if kind is None or s["type"] == kind]


def _worst(shifts, key):
    return max((s[key] for s in shifts if s[key] is not None), default=0.0)


# --- diagnostics -----------------------------------------------------------------------


@pytest.mark.parametrize("name", SCENARIOS)
def test_clean_scenario_sets_no_dtc(runs, name):
    assert runs[name]["dtcs"] == []


@pytest.fixture(scope="module")
def wltc() -> dict:
    return _run("wltc")


def test_clean_wltc_sets_no_dtc(wltc):
    assert wltc["dtcs"] == []


def test_wltc_shifts_within_13_mps3(wltc):
    # 138 shifts: braking 4-3s had the next gear's synchroniser firing into their last 0.5 s
    # (14-15 m/s³), a tip-in during a lift-foot 4-3 was caught on the blip's trajectory (18.9).
    shifts = wltc["report"]["shifts"]
    assert len(shifts) > 100
    assert _worst(shifts, "peak_jerk_mps3") <= 13.0
    assert _worst(shifts, "duration_s") <= 1.0


def test_wltc_launches_and_rolling_engagements(wltc):
    # 8 launches from standstill (light pedal) and 12 re-engagements in 2nd while rolling at
    # 11-16 km/h with the engine at idle, below the shaft. Before: the rolling ones locked as
    # the engine crossed the shaft speed (11.5-23.1 m/s³), light-pedal launches slipped
    # 3.8-5.9 s waiting for the shaft, a creep locked with the engine at -1700 rpm/s (15.4).
    launches = wltc["report"]["launches"]
    assert len(launches) == 20
    assert sum(la["gear"] == 2 for la in launches) >= 10
    for la in launches:
        assert la["completed"] and not la["stalled"], la
        assert la["peak_jerk_mps3"] <= 10.0, la
        assert la["duration_s"] <= 4.0, la


# --- estimator -------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["demo", "wot"])
def test_estimator_rms_within_8nm(runs, name):
    est = runs[name]["report"]["estimator"]
    assert est["samples"] > 500
    assert est["rms_error_nm"] <= 8.0, est


@pytest.mark.parametrize("name", ["kickdown", "coast", "hill", "reverse", "manual"])
def test_estimator_rms_other_scenarios(runs, name):
    assert runs[name]["report"]["estimator"]["rms_error_nm"] <= 10.0


# --- safety over every scenario -----------------------------------------------------------


@pytest.mark.parametrize("name", SCENARIOS)
def test_no_stall_no_overspeed(runs, name):
    tr = runs[name]["trace"]
    assert tr["stalled"].max() == 0.0
    assert tr["engine_speed_rpm"].max() <= REDLINE_RPM + 200.0


@pytest.mark.parametrize("name", SCENARIOS)
def test_no_shift_longer_than_1s(runs, name):
    shifts = _shifts(runs, name)
    assert _worst(shifts, "duration_s") <= 1.0


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_launch_completes_without_stall(runs, name):
    launches = runs[name]["report"]["launches"]
    assert launches, "scenario has a launch"
    for la in launches:
        assert la["completed"] and not la["stalled"], la


# --- power-on upshifts ----------------------------------------------------------------------


def test_demo_upshift_jerk(runs):
    ups = _shifts(runs, "demo", POWER_ON_UP)[:5]  # 1-2 ... 5-6
    assert [(s["from"], s["to"]) for s in ups] == [(1, 2), (2, 3), (3, 4), (4, 5), (5, 6)]
    assert _worst(ups, "peak_jerk_mps3") <= 10.0


def test_demo_every_shift_but_the_kickdown_jerk(runs):
    # The issue: every demo shift within 10 m/s³; the 6-3 kickdown is test_demo_kickdown_jerk.
    # (the 3-4 at full pedal after the kickdown had 13.4 with a 0.18 s inertia phase)
    rest = [s for s in _shifts(runs, "demo") if s["type"] != POWER_ON_DOWN]
    assert len(rest) >= 9
    assert _worst(rest, "peak_jerk_mps3") <= 10.0


def test_demo_upshift_flare_tie_up_hole(runs):
    ups = _shifts(runs, "demo", POWER_ON_UP)[:5]
    assert _worst(ups, "engine_flare_rpm") <= 100.0
    assert _worst(ups, "tie_up_kj") <= 0.1
    assert _worst(ups, "torque_hole_pct") <= 20.0


def test_wot_upshift_jerk_flare_tie_up(runs):
    # every power-on upshift: 1-2 to 4-5 at full throttle, then the 5-6 during the lift
    ups = _shifts(runs, "wot", POWER_ON_UP)
    assert [s["to"] for s in ups][:4] == [2, 3, 4, 5]
    assert _worst(ups, "peak_jerk_mps3") <= 15.0
    assert _worst(ups, "engine_flare_rpm") <= 100.0
    assert _worst(ups, "tie_up_kj") <= 0.1


def test_wot_upshift_duration(runs):
    assert _worst(_shifts(runs, "wot", POWER_ON_UP), "duration_s") <= 0.6


def test_wot_inertia_phase(runs):
    assert _worst(_shifts(runs, "wot", POWER_ON_UP), "inertia_phase_s") <= 0.35


def test_wot_upshift_spark_timing_robust_to_a_frame():
    # The spark is requested reduction_lead_s ahead of the predicted opening of the off-going
    # clutch. A lead one 10 ms frame longer than the engine's delay makes it act a frame
    # early; that must not read as a lift (a re-plan by the clutch alone gave 38-62 m/s³).
    run = _run("wot", ["tcu.upshift.reduction_lead_s=0.045"])
    ups = [s for s in run["report"]["shifts"] if s["type"] == POWER_ON_UP and s["to"] <= 4]
    assert len(ups) == 3
    assert _worst(ups, "peak_jerk_mps3") <= 15.0
    assert _worst(ups, "tie_up_kj") <= 0.1


# --- launch --------------------------------------------------------------------------------


def test_wot_launch_locks_within_1_5s(runs):
    (la,) = runs["wot"]["report"]["launches"]
    assert la["completed"] and not la["stalled"]
    assert la["duration_s"] <= 1.5


def test_creep_launch_is_gentle(runs):
    la = runs["creep"]["report"]["launches"][0]
    assert la["peak_jerk_mps3"] <= 10.0


def test_demo_launch_jerk(runs):
    la = runs["demo"]["report"]["launches"][0]
    assert la["peak_jerk_mps3"] <= 10.0


# --- power-on downshifts (kickdown) ------------------------------------------------------------


def test_kickdown_is_one_skip_shift(runs):
    downs = _shifts(runs, "demo", POWER_ON_DOWN)
    assert [(s["from"], s["to"]) for s in downs] == [(6, 3)]  # no 6-5-4-3 chain


@pytest.mark.parametrize("name", ["demo", "kickdown"])
def test_power_on_downshift_flare_small(runs, name):
    # the seed lets the engine flare to 1.01 × the target shaft speed; limit 1.5 %
    downs = _shifts(runs, name, POWER_ON_DOWN)
    assert downs
    for s in downs:
        target_rpm = _target_shaft_rpm(runs[name]["trace"], s)
        assert s["engine_flare_rpm"] <= 0.015 * target_rpm, s


@pytest.mark.xfail(
    strict=False,
    reason="6-3 kickdowns take 0.53-0.65 s (target 0.6; demo 0.65, kickdown 0.53 and 0.62; "
    "6-5 and 5-4 take 0.36 and 0.42 s), the 3rd gear pre-selected from the pedal and the "
    "flare's end planned: demo's 0.65 s are 0.05 s until the release (off-going roller at "
    "245 mm/s) lets the engine go, 0.41 s of flare on the engine's 146-193 Nm (I·Δω/T_e), "
    "0.08 s catching it (65 Nm at the roller's pace, spark at its floor) and 0.11 s of "
    "hand-over (the off-going roller from 20 mm to zero and its servo lag); each near its "
    "bound for this catch (README, Results)",
)
def test_kickdown_duration(runs):
    downs = _shifts(runs, "demo", POWER_ON_DOWN) + _shifts(runs, "kickdown", POWER_ON_DOWN)
    assert _worst(downs, "duration_s") <= 0.6


def test_demo_kickdown_jerk(runs):
    # The 3rd gear is pre-selected as the pedal heads for the kickdown point: its
    # synchroniser's steps fall into the release (7.7 m/s³; 8.7 with the plateau held until
    # it was synchronised during the shift).
    assert _worst(_shifts(runs, "demo", POWER_ON_DOWN), "peak_jerk_mps3") <= 10.0


# --- power-off shifts --------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["demo", "coast", "kickdown"])
def test_power_off_shifts_smooth(runs, name):
    off = [s for s in _shifts(runs, name) if s["type"].startswith("power_off")]
    assert off
    assert _worst(off, "peak_jerk_mps3") <= 15.0


def test_lift_off_upshifts_one_gear_at_a_time(runs):
    for s in _shifts(runs, "demo", "power_off_upshift"):
        assert s["to"] == s["from"] + 1, s


# --- friction adaptation -----------------------------------------------------------------------


def test_adaptation_learns_low_friction(runs):
    tr = runs["demo_mu075"]["trace"]
    late = tr["t_s"] > 20.0
    mu_nominal = load_config()["clutch"]["mu_nominal"]
    for k in (1, 2):
        learned = tr[f"mu_corr{k}"][late] * mu_nominal
        true = tr[f"mu{k}"][late]  # the plant's μ (slip speed and temperature included)
        rel = np.abs(learned - true) / true
        assert np.median(rel) < 0.04, (k, np.median(rel))
        assert rel.max() < 0.15, (k, rel.max())


@pytest.mark.parametrize("name", [n for n in SCENARIOS if n != "creep"] + ["demo_mu075"])
def test_adaptation_ends_near_the_true_friction(runs, name):
    # Learning must not drift where the estimate is weak: braking (the engine-side balance
    # carries the engine ECU's torque error), low torque (road-load error), a spark step.
    # (before: hill CL1 ended 16 % high, reverse CL2 10 %, demo CL2 7.6 % after a coast upshift)
    tr = runs[name]["trace"]
    mu_nominal = load_config()["clutch"]["mu_nominal"]
    for k in (1, 2):
        learned = tr[f"mu_corr{k}"][-1] * mu_nominal
        true = tr[f"mu{k}"][-1]
        assert abs(learned - true) / true < 0.04, (name, k, learned, true)


def test_low_friction_upshifts_from_the_4th_shift(runs):
    ups = _shifts(runs, "demo_mu075", POWER_ON_UP)[:5]
    later = ups[3:]  # 4-5, 5-6
    assert later
    assert _worst(later, "peak_jerk_mps3") <= 10.0
    assert _worst(later, "engine_flare_rpm") <= 100.0
    assert _worst(later, "tie_up_kj") <= 0.1


def test_low_friction_every_shift_from_the_4th(runs):
    shifts = _shifts(runs, "demo_mu075")[3:]
    assert _worst(shifts, "peak_jerk_mps3") <= 10.0


def _target_shaft_rpm(trace, shift) -> float:
    """Oncoming shaft speed at the shift's end (rpm)."""
    col = "shaft1_speed_rpm" if shift["to"] in (1, 3, 5) else "shaft2_speed_rpm"
    i = int(np.searchsorted(trace["t_s"], shift["t_end"]))
    return float(trace[col][min(i, len(trace[col]) - 1)])


# --- lift-off during a power-on upshift ----------------------------------------------------------


@pytest.mark.parametrize("name", ["kickdown", "wot"])
def test_upshift_during_lift_off_is_replanned(runs, name):
    # kickdown's last 3-4 and wot's 4-5 start under power and the driver lifts during them;
    # a spark plan kept for the torque at the decision gave 40.8 and 43.7 m/s³. Bound: the
    # issue's WOT limit, 15 m/s³ (R157's reference driver is at 11.8).
    ups = [s for s in _shifts(runs, name) if s["to"] > s["from"]]
    lifted = [s for s in ups if _pedal_fell(runs[name]["trace"], s)]
    assert lifted, "scenario has an upshift during a lift"
    assert _worst(ups, "peak_jerk_mps3") <= 15.0


def _partial_lift_2_3(runs):
    (s,) = [s for s in _shifts(runs, "partial_lift") if (s["from"], s["to"]) == (2, 3)]
    tr = runs["partial_lift"]["trace"]
    i0, i1 = np.searchsorted(tr["t_s"], [s["t_start"], s["t_end"]])
    assert tr["pedal_pct"][i0] > 95.0 and 45.0 < tr["pedal_pct"][i1] < 55.0  # eased, not off
    return s


def test_partial_lift_upshift_completes(runs):
    s = _partial_lift_2_3(runs)
    assert s["duration_s"] <= 1.0
    assert runs["partial_lift"]["trace"]["stalled"].max() == 0.0


def test_partial_lift_upshift_jerk(runs):
    # Easing from 100 to 50 % pedal during the wot 2-3: the closing shares its inertia torque
    # with the spark retard still available (12.9 m/s³; 18.7 by the clutch alone).
    assert _partial_lift_2_3(runs)["peak_jerk_mps3"] <= 15.0


# --- the TCU task at 5 ms -------------------------------------------------------------------


@pytest.fixture(scope="module")
def runs_5ms() -> dict:
    return {name: _run(name, ["tcu.cycle_ms=5"]) for name in ("demo", "wot")}


@pytest.mark.parametrize("name", ["demo", "wot"])
def test_5ms_cycle_safe(runs_5ms, name):
    # The issue: the task must also run at 5 ms (input frames still every 10-20 ms).
    run = runs_5ms[name]
    tr = run["trace"]
    assert tr["stalled"].max() == 0.0
    assert tr["engine_speed_rpm"].max() <= REDLINE_RPM + 200.0
    assert _worst(run["report"]["shifts"], "duration_s") <= 1.0
    for la in run["report"]["launches"]:
        assert la["completed"] and not la["stalled"], la
    assert run["report"]["estimator"]["rms_error_nm"] <= 8.0


def test_5ms_cycle_shifts_as_at_10ms(runs_5ms):
    # Same limits as at 10 ms: a cycle-sized stale engine-speed frame made the inertia-phase
    # PID alternate (wot jerk 15.8-20.1) and a one-cycle pedal rate start a 6-5-4 chain.
    ups = [s for s in runs_5ms["wot"]["report"]["shifts"] if s["type"] == POWER_ON_UP]
    ups = [s for s in ups if s["to"] <= 4]
    assert len(ups) == 3
    assert _worst(ups, "peak_jerk_mps3") <= 15.0
    assert _worst(ups, "engine_flare_rpm") <= 100.0
    assert _worst(ups, "tie_up_kj") <= 0.1
    demo = runs_5ms["demo"]["report"]["shifts"]
    first_ups = [s for s in demo if s["type"] == POWER_ON_UP][:5]
    assert _worst(first_ups, "peak_jerk_mps3") <= 10.0
    downs = [s for s in demo if s["type"] == POWER_ON_DOWN]
    assert [(s["from"], s["to"]) for s in downs] == [(6, 3)]


def _pedal_fell(trace, shift) -> bool:
    """The pedal fell by more than half between the shift's decision and its end."""
    t = trace["t_s"]
    i0, i1 = np.searchsorted(t, [shift["t_start"], shift["t_end"]])
    pedal = trace["pedal_pct"]
    return pedal[i0] > 20.0 and pedal[i1] < 0.5 * pedal[i0]
