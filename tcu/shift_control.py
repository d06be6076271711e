"""Shift control: decision to lock-up for every shift type (seed §8.4).

Power-on upshift: torque phase (oncoming ramps up by feed-forward, off-going down), then
inertia phase (designed ratio trajectory, PID on the ratio error — Eq. 8.26 — with spark
retard), then lock-up. Power-on downshift: inertia phase first (off-going lets the engine
flare along a designed trajectory to about 1.01× the target shaft speed), then the torque
phase. Power-off shifts hand the drag torque over, or release first, then pull the engine
to the new shaft speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tcu.control_limits import (
    COMMAND_FRAME_S,
    clutch_of,
)
from tcu.flare_catch import catch_gain, landing_limit
from tcu.pid import Pid
from tcu.shift_profiles import (
    closing_quintic,
    interp,
    quintic,
    ramp,
    smooth_step,
    smooth_step_rate,
)
from tcu.signals import Phase, ShiftType, TcuInputs
from tcu.vehicle_model import RAD_S_PER_RPM, shaft_of

PEDAL_FALLING_PCT_S = -20.0  # pedal rate (%/s) below which the driver is lifting


def flare_profile(x: float, f0: float, f1: float) -> tuple[float, float]:
    """Position 0 → 1 and its slope for a flat-topped rate with cosine ramps of widths f0 (start)
    and f1 (end): a gentle start releases the off-going clutch softly."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    total = 1.0 - 0.5 * (f0 + f1)

    def head(u: float, f: float) -> float:
        return 0.5 * u - f / (2.0 * math.pi) * math.sin(math.pi * u / f) if f > 0.0 else u

    if x < f0:
        return head(x, f0) / total, 0.5 * (1.0 - math.cos(math.pi * x / f0)) / total
    if x <= 1.0 - f1:
        return (0.5 * f0 + x - f0) / total, 1.0 / total
    u = 1.0 - x
    pos = 0.5 * f0 + (1.0 - f1 - f0) + 0.5 * f1 - head(u, f1)
    return pos / total, 0.5 * (1.0 - math.cos(math.pi * u / f1)) / total


@dataclass(slots=True)
class Shift:
    from_gear: int
    to_gear: int
    final_gear: int
    kind: ShiftType
    t_start: float
    t_phase: float = 0.0
    driver_torque_nm: float = 0.0
    off_torque_start_nm: float = 0.0
    on_torque_start_nm: float = 0.0
    tp_length: float = 0.1  # torque phase length (s)
    length: float = 0.3  # inertia phase length (s)
    alpha: float = 0.0  # share of the inertia torque taken by spark retard (0: none)
    spark_nm: float = 0.0  # power-on upshift: flat-topped spark-retard depth (Nm)
    bump_nm: float = 0.0  # power-on upshift: peak of the oncoming clutch's half-sine bump (Nm)
    edge: float = 0.0  # power-on upshift: spark edges as a fraction of the spark window
    spark_start_s: float = 0.0  # power-on upshift: the spark retard acts from this time on
    # (into the inertia phase; negative when it already acts as the phase begins)
    spark_done: float = 0.0  # share of the spark window's position before the phase began
    t_inertia_plan: float | None = None  # power-on upshift: planned start of the inertia phase
    tp_rate_nm_s: float = 0.0  # power-on upshift: oncoming torque rate in the torque phase
    tp_lift_gain: float = 0.0  # output torque rate per engine torque rate, over tp_rate's
    red_end: float = 0.0  # torque reduction left at the end of a downshift's torque phase
    tau_eff: float = 0.0  # trajectory clock of a power-on downshift's flare (time-warped)
    red_frac: float = 0.0  # share of a downshift's torque reduction already applied
    sync_hold_nm: float | None = None  # off-going torque held while the oncoming gear syncs
    n_to_prev_rpm: float = 0.0  # oncoming shaft speed a cycle ago (its synchroniser at work)
    n_off0: float = 0.0  # engine minus off-going shaft speed where the trajectory starts
    acc0: float = 0.0  # engine acceleration before the shift (rad/s²)
    acc_new: float = 0.0  # expected engine acceleration in the new gear (rad/s²)
    pedal_start_pct: float = 0.0  # pedal at the decision (%): a lift is measured against it
    closing: tuple[float, ...] | None = None  # re-planned slip closing (closing_quintic)
    spark_release_nm: float | None = None  # spark limit being ramped out after a re-plan
    closing_ref_nm: float = 0.0  # engine torque at a re-plan: the closing's spark limit is below it
    closing_spark_gain: float = 0.0  # share of the closing's inertia torque taken by the spark
    closing_ref_rate_nm_s: float = 0.0  # the engine torque's fall at the re-plan (a lift)
    release_nm_s: float = 0.0  # rate of that ramp (Nm/s)
    selected: bool = True  # oncoming gear commanded (a power-on downshift may hold it back)
    preselected: bool = False  # oncoming gear already commanded on its shaft at the decision
    catch_nm: float | None = None  # power-on downshift: off-going torque catching the flare
    catch_full_nm: float = 0.0  # ... up to this (the engine torque cut back by the spark)
    tp_slip0_rpm: float | None = None  # power-on downshift: slip at the start of the hand-over
    kickdown: bool = False  # asked for by the kickdown (switch or pedal at its point)
    tip_in: bool = False  # power-off downshift: a tip-in flared the engine past the oncoming shaft

    @property
    def up(self) -> bool:
        return abs(self.to_gear) > abs(self.from_gear)


class ShiftControl:
    """Mixin of ``Controller``: the shift phases."""

    def _begin_shift(self, inp: TcuInputs, t: float, g: int, desired: int) -> None:
        step_to = desired
        if clutch_of(desired) == clutch_of(g):
            if desired < g and self.schedule.kickdown_asked(inp.kickdown, inp.pedal_pct):
                # Skip kickdown onto the same shaft (6→4): one gear further down, on the
                # other shaft, in one shift rather than a chain through the gear between.
                step_to = self.schedule.kickdown_step(g, desired, inp.vehicle_speed_kph)
                desired = min(desired, step_to)
            else:
                step_to = g + (1 if desired > g else -1)  # same shaft: through the gear between
        if (
            step_to < g
            and self.model.shaft_rpm_at(step_to, inp.vehicle_speed_kph)
            > self.cal.redline_rpm - 200.0
        ):
            return  # never a downshift that would overspeed the engine
        power_on = inp.engine_torque_nm > 15.0 and inp.pedal_pct > 3.0
        if not power_on and step_to > g + 1:
            step_to = desired = g + 1  # lift-foot: one gear at a time, the next follows later
        up = step_to > g
        if up:
            kind = ShiftType.POWER_ON_UPSHIFT if power_on else ShiftType.POWER_OFF_UPSHIFT
        else:
            kind = ShiftType.POWER_ON_DOWNSHIFT if power_on else ShiftType.POWER_OFF_DOWNSHIFT
        if up and not self._engaged(inp, step_to) and not power_on:
            # Coast upshift: nothing is urgent, select the gear first (still in LOCKED).
            if self.presel_wait_since is None:
                self.presel_wait_since = t
            if t - self.presel_wait_since < self.cal.schedule["preselect_wait_max_s"]:
                self._preselect(step_to, g)
                self.pending_gear = desired
                return
        if not up and not self._engaged(inp, step_to):
            # Downshift: select the oncoming gear first (still in LOCKED), until its shaft
            # turns faster than the engine; then the shift proper starts.
            if self.presel_wait_since is None:
                self.presel_wait_since = t
            if (
                self._shaft_rpm(inp, step_to) < inp.engine_speed_rpm + 50.0
                and t - self.presel_wait_since < self.cal.schedule["preselect_wait_max_s"]
            ):
                self._preselect(step_to, g)
                self.pending_gear = desired
                return
        self.presel_wait_since = None
        self.pending_gear = None
        preselected = self.gear_target[clutch_of(step_to)] == step_to
        self.kickdown_gear = None  # (a prediction is for the gear driven in now)
        self.shift = Shift(g, step_to, desired, kind, t, pedal_start_pct=inp.pedal_pct)
        self.shift.kickdown = self.schedule.kickdown_asked(inp.kickdown, inp.pedal_pct)
        self.shift.preselected = preselected
        self.shift.selected = kind != ShiftType.POWER_ON_DOWNSHIFT or self._engaged(inp, step_to)
        self._select_oncoming(inp, self.shift, t)
        self._set_phase(Phase.SHIFT_PREP, t)

    def _flare_catch(
        self, inp: TcuInputs, s: Shift, off: int, t: float, goal: float, n_e: float, torque: float
    ) -> float:
        """End of a power-on downshift's flare, planned instead of followed (once the oncoming
        gear is engaged and past the designed release): the engine runs up on all its torque
        and is braked as late as it can be to land on the goal. Two brakes: the spark retard
        (a limit on the engine torque, acting catch_spark_lead_s after it is asked for, not
        felt at the output while the clutches slip) and the off-going clutch, its torque
        rising at catch_rate_nm_s (its command leading it by catch_lead_s) up to that limit,
        where the engine's acceleration is zero (tcu/flare_catch.py). The catch starts when, started
        a cycle later, it would take the engine past the goal even with the spark at its
        deepest (the torque phase's reduced torque); under way the limit is set each cycle
        to the one that lands the engine on the goal (the spark is the fine control: an
        early start costs no flare), the clutch rising towards it."""
        cd = self.cal.downshift
        inertia = self.engine_inertia
        te = inp.engine_torque_nm
        t_drv = max(s.driver_torque_nm, te, 0.0)
        te_red = max(s.driver_torque_nm, 0.0) * (1.0 - cd.torque_reduction)
        left = (goal - n_e) * RAD_S_PER_RPM * inertia  # Nms still to go
        mu = self.adapt.mu_hat(off)
        # (no faster than the roller can give it: the secant of the map up to that torque)
        x_red = max(self.maps[off].roller_for_torque(mu, te_red), 1e-3)
        rate = min(cd.catch_rate_nm_s, self.clutches.rate * te_red / x_red)
        x_meas = inp.cl1_roller_mm if off == 0 else inp.cl2_roller_mm
        acting = mu * self.maps[off].k_of_roller(x_meas)
        dt = self.cycle_s
        # (the commands go out in frames of their own period, whatever the cycle: a request
        # waits half the difference on average, and "a frame later" is the next chance)
        frame = max(COMMAND_FRAME_S, dt)
        lag = cd.catch_lead_s + 0.5 * (frame - dt)
        d_s = cd.catch_spark_lead_s + 0.5 * (frame - dt)
        if s.catch_nm is None:
            a0 = max(acting, 0.0)
            gain = catch_gain(te, te_red, d_s + frame, a0, rate, lag + frame)
            if self.engine_rpm_rate <= 0.0 or left > gain:
                # past the designed release the engine flares on all its torque
                return torque if s.tau_eff < cd.flare_round_start * s.length else 0.0
            s.catch_nm = max(self.clutches.commanded_torque(off), 0.0)
            s.red_frac = 1.0
        a0 = max(acting, s.catch_nm - rate * lag, 0.0)  # the clutch torque acting now
        limit = landing_limit(te, te_red, max(t_drv, te_red), d_s, a0, rate, left)
        self.torque_req = (1, limit, True)
        s.catch_full_nm = limit
        cmd = s.catch_nm
        s.catch_nm = min(cmd + rate * dt, limit) if cmd < limit else max(cmd - rate * dt, limit)
        return s.catch_nm

    def _kickdown_preselect(self, inp: TcuInputs, t: float, g: int) -> int | None:
        """Gear to pre-select on the idle shaft for a kickdown the pedal is heading for (None:
        the usual next gear). Predicted from pedal and pedal rate (ShiftSchedule); kept for
        kickdown_predict_hold_s after the last prediction (the pedal may slow down just before
        the kickdown point), then the idle shaft goes back to its usual gear."""
        cal = self.cal.schedule
        kd = self.schedule.predicted_kickdown(
            g, inp.vehicle_speed_kph, inp.pedal_pct, self.pedal_rate
        )
        if kd is not None and self.deg.gear_allowed(kd):
            self.kickdown_gear, self.kickdown_gear_t = kd, t
        elif self.kickdown_gear is not None and (
            t - self.kickdown_gear_t > cal["kickdown_predict_hold_s"]
            or self.kickdown_gear >= g
            or clutch_of(self.kickdown_gear) == clutch_of(g)
        ):
            self.kickdown_gear = None
        return self.kickdown_gear

    def _kickdown_clamp(self, inp: TcuInputs, hold: float) -> float:
        """Clamp of the driving clutch while a kickdown is expected: a small margin over the
        engine torque a little ahead (it rises with the pedal), so that the release at the
        decision starts from near the torque carried instead of a roller's travel above."""
        cal = self.cal.schedule
        te = inp.engine_torque_nm + max(self.engine_torque_rate, 0.0) * cal["kickdown_clamp_lead_s"]
        return min(hold, max(te + cal["kickdown_clamp_margin_nm"], self.cal.clutch_hold_min_nm))

    def _select_oncoming(self, inp: TcuInputs, s: Shift, t: float) -> None:
        """Command the oncoming gear. A power-on downshift holds it back (the shaft keeps the
        gear it has) while the off-going roller is further from its plateau than it travels
        in ``select_lead_s``: the synchroniser, acting a shift-drum time after the command,
        then finds the output already flat instead of the release still running.
        (the plateau's roller from the adapted torque-to-roller map: at low μ it is further
        out and so is the roller before the release)"""
        if not s.selected:
            cd = self.cal.downshift
            off = clutch_of(s.from_gear)
            plateau = cd.sync_plateau_frac * max(s.driver_torque_nm, inp.engine_torque_nm, 0.0)
            x_plat = self.maps[off].roller_for_torque(self.adapt.mu_hat(off), plateau)
            left = (self.clutches.roller_cmd[off] - x_plat) / self.clutches.rate
            if left <= cd.select_lead_s or t - s.t_start >= cd.select_hold_max_s:
                s.selected = True
        if s.selected:
            self._preselect(s.to_gear, s.from_gear)
        else:
            self._preselect(s.from_gear)

    # ------------------------------------------------------------------ shifts

    def _expected_engine_torque(self, s: Shift, tau_inertia: float) -> float:
        """Engine torque the reduction plan asks for at a time into the inertia phase."""
        if s.alpha <= 0.0:
            return s.driver_torque_nm
        return s.driver_torque_nm - s.spark_nm * self._spark_shape(s, tau_inertia)

    @staticmethod
    def _spark_shape(s: Shift, tau: float) -> float:
        """0 → 1 → 0 from the spark's first effect (the request's delay into the inertia
        phase) to the phase's end, flat-topped with cosine edges of width s.edge."""
        x = (tau - s.spark_start_s) / (s.length - s.spark_start_s)
        return (1.0 - s.edge) * flare_profile(x, s.edge, s.edge)[1]

    def _upshift_profile(self, s: Shift, x: float) -> tuple[float, float]:
        """Power-on upshift ratio trajectory (position 0 → 1, slope): the engine's decelerating
        torque is the spark retard (flat top) plus a half-sine bump of the oncoming clutch, so
        the spark takes what it can and the clutch torque — the output — changes smoothly."""
        if x <= 0.0 or x >= 1.0:
            return (0.0 if x <= 0.0 else 1.0), 0.0
        a, b, f, length = s.spark_nm, s.bump_nm, s.edge, s.length
        window = length - s.spark_start_s
        a1 = a * (1.0 - f)
        # The spark's part before the phase began is already in the slip it starts from.
        done = s.spark_done
        norm = a1 * window * (1.0 - done) + 2.0 * b * length / math.pi  # = I·Δω by the design
        pos, slope = flare_profile((x * length - s.spark_start_s) / window, f, f)
        c = math.pi * x
        return (
            (a1 * window * (pos - done) + b * length * (1.0 - math.cos(c)) / math.pi) / norm,
            length * (a1 * slope + b * math.sin(c)) / norm,
        )

    def _shift(self, inp: TcuInputs, t: float, dt: float) -> None:
        s = self.shift
        assert s is not None
        off, on = clutch_of(s.from_gear), clutch_of(s.to_gear)
        n_e = inp.engine_speed_rpm
        n_to = self._shaft_rpm(inp, s.to_gear)
        te = inp.engine_torque_nm
        tau = t - self.t_phase
        cu, cd = self.cal.upshift, self.cal.downshift
        phase = self.phase
        if n_e < self.cal.launch.stall_guard_rpm + 50.0 and inp.pedal_pct < 2.0:
            # Coasting down too slowly for the shift: open and roll (no stall).
            self.shift = None
            self.torque_target = [0.0, 0.0]
            self._set_phase(Phase.COAST_OPEN, t)
            return
        if phase == Phase.SHIFT_PREP:
            # Bring the off-going clutch down to just above what it carries (the estimator's
            # torque) so that the torque phase is not limited by the roller speed.
            # (floored by the engine torque: a synchroniser working on the idle shaft upsets
            # the estimate for a moment).
            carried = max(abs(self.last_estimate[off]), 0.8 * abs(te))
            pre = cu.prep_margin_frac * carried + cu.prep_margin_nm + carried
            self.torque_target[off] = max(pre, self.torque_target[off] - 1200.0 * dt)
            self.torque_target[on] = 0.0
            self._select_oncoming(inp, s, t)
            x_target = self.maps[off].roller_for_torque(self.adapt.mu_hat(off), pre)
            # A power-on upshift starts its torque phase at once: the off-going clutch comes
            # down at full roller rate while the oncoming one ramps up (the torque phase's
            # own ramp keeps it above the torque it must still carry).
            ready = (
                s.kind == ShiftType.POWER_ON_UPSHIFT
                or (s.kind == ShiftType.POWER_ON_DOWNSHIFT and s.preselected)
                or self.clutches.roller_cmd[off] <= x_target + 0.3
                or tau > 0.3
            )
            # A power-on downshift's inertia phase needs only the off-going clutch: the
            # engine flares while the oncoming gear is still being selected.
            # (once its shaft already turns faster than the engine, so that the flare is
            # measured against it, not against a shaft still being synchronised from below).
            can_go = self._engaged(inp, s.to_gear) or (
                s.kind == ShiftType.POWER_ON_DOWNSHIFT and n_to > n_e + 50.0
            )
            if can_go and ready:
                s.driver_torque_nm = te
                # Torque the off-going clutch carries now (estimator, Eq. 8.39).
                carried = self.last_estimate[off]
                if s.kind in (ShiftType.POWER_ON_UPSHIFT, ShiftType.POWER_ON_DOWNSHIFT):
                    carried = min(max(carried, 0.6 * te), 1.1 * te + 5.0)
                s.off_torque_start_nm = carried
                # The engine's acceleration falls with the ratio: ω̇_e ∝ r² at equal torque.
                s.acc0 = self.estimator.engine_acc_rad_s2
                m = self.model
                q = m.overall_ratio(s.to_gear) / m.overall_ratio(s.from_gear)
                if s.kind in (ShiftType.POWER_ON_UPSHIFT, ShiftType.POWER_ON_DOWNSHIFT):
                    q *= q  # engine-torque driven: the vehicle acceleration scales with r too
                s.acc_new = s.acc0 * q
                s.on_torque_start_nm = carried + self.engine_inertia * (s.acc0 - s.acc_new)
                if s.kind == ShiftType.POWER_ON_UPSHIFT:
                    # The oncoming takes over what the off-going carries and slows the
                    # engine's acceleration to the new gear's already (then the inertia
                    # phase starts from there).
                    s.on_torque_start_nm = min(s.on_torque_start_nm, max(te, carried))
                self.pid.reset()
                if s.kind == ShiftType.POWER_ON_DOWNSHIFT:
                    self._start_inertia(inp, s, t)
                else:
                    s.tp_length = self._torque_phase_length(s, carried)
                    self._set_phase(Phase.TORQUE_PHASE, t)
            elif tau > 1.5:
                self.shift = None  # gear would not engage: stay where we are
                self._set_phase(Phase.LOCKED, t)
            return
        if phase == Phase.TORQUE_PHASE:
            self._torque_phase(inp, s, off, on, tau, t, dt)
            return
        if phase == Phase.INERTIA_PHASE:
            self._inertia_phase(inp, s, off, on, tau, t, dt)
            return
        if phase == Phase.LOCKUP:
            # The oncoming clutch is (nearly) locked: raise its capacity to the holding
            # torque at a limited rate; once locked this moves no torque.
            hold = self._hold_torque(te) + (cu.lockup_step_nm if s.up else cd.lockup_step_nm)
            cur = self.torque_target[on]
            self.torque_target[on] = min(max(cur, hold), cur + cu.lockup_rate_nm_per_s * dt)
            self.torque_target[off] = 0.0
            self._release_spark(s, te, dt, hold_while_lifting=False)
            if s.kind == ShiftType.POWER_ON_DOWNSHIFT and s.red_end > 0.0:
                # Torque reduction of the downshift's torque phase fades out.
                x = ramp(tau / cd.reduction_fade_s)
                # (a straight ramp: the restored torque is felt in the new gear at once, its
                # jerk the ramp's slope rather than a cosine's peak π/2 times that)
                red = s.driver_torque_nm - s.red_end * (1.0 - x)
                self.torque_req = (1, red, True) if x < 1.0 else (0, 0.0, False)
            slip = abs(n_e - n_to)
            if tau >= cu.lockup_s and (slip < 15.0 or tau > 0.3):
                if s.kind == ShiftType.POWER_ON_DOWNSHIFT and tau < cd.reduction_fade_s:
                    return
                if s.spark_release_nm is not None and tau < 0.3:
                    return  # a spark limit still binding is ramped out, not dropped
                self.gear = s.to_gear
                self.t_last_shift = t
                self.last_shift_up = s.up
                self.shift = None
                self._set_phase(Phase.LOCKED, t)
                if s.final_gear != s.to_gear:
                    self._begin_shift(inp, t, s.to_gear, s.final_gear)

    def _shift_jerk(self, table: list[float]) -> float:
        """Design jerk of a power-on upshift phase over pedal: gentle at part pedal, brisker
        at full pedal, where the driver asks for a quick shift."""
        return interp(self.cal.upshift.jerk_pedal_pct, table, self.prev_pedal)

    def _torque_phase_length(self, s: Shift, carried: float) -> float:
        """Torque phase long enough that the output torque step stays within the jerk
        target (cosine S-curve: peak jerk = π/2 · Δa / T)."""
        cu = self.cal.upshift
        m = self.model
        r_from = abs(m.overall_ratio(s.from_gear))
        r_to = abs(m.overall_ratio(s.to_gear))
        d_a = abs(carried) * abs(r_from - r_to) / (m.mass_kg * m.tyre_radius_m)
        length = 0.5 * math.pi * d_a / self._shift_jerk(cu.torque_phase_jerk_mps3)
        if s.kind == ShiftType.POWER_ON_UPSHIFT:
            # The oncoming torque rises at the rate that gives the target jerk of the output
            # step (Δa = ΔT·Δr/(m·r)); the length is only the time-out of that ramp.
            j = self._shift_jerk(cu.torque_phase_jerk_mps3)
            s.tp_rate_nm_s = j * m.mass_kg * m.tyre_radius_m / max(abs(r_from - r_to), 1e-3)
            s.tp_lift_gain = r_from / max(abs(r_from - r_to), 1e-3)
            off = clutch_of(s.from_gear)
            by_off = self.clutches.roller_cmd[off] / self.clutches.rate
            return max(abs(s.on_torque_start_nm) / s.tp_rate_nm_s, by_off) + 0.15
        return min(max(length, cu.offgoing_release_s), cu.torque_phase_max_s)

    def _torque_phase(self, inp, s: Shift, off: int, on: int, tau: float, t: float, dt: float):
        cu, cd = self.cal.upshift, self.cal.downshift
        te = inp.engine_torque_nm
        n_e = inp.engine_speed_rpm
        n_to = self._shaft_rpm(inp, s.to_gear)
        if s.kind == ShiftType.POWER_ON_DOWNSHIFT:
            s.driver_torque_nm = max(s.driver_torque_nm, self.te_free)
            # After the inertia phase: the off-going clutch opens as fast as its roller goes
            # and the oncoming one takes what it gives up (their rollers move at the same
            # pace over maps of about the same slope here: the output's jerk is that pace
            # times the two gears' difference), both together carrying what the engine gives
            # (its torque cut back by the spark) plus what closes the slip left from the
            # flare to zero as the off-going opens (PI on that slip's trajectory): the
            # oncoming clutch locks as the off-going one is open.
            t_drv = max(s.driver_torque_nm, 0.0)
            target = t_drv * (1.0 - cd.torque_reduction)
            if s.tp_slip0_rpm is None:
                s.tp_slip0_rpm = max(n_e - n_to, 0.0)
                by_roller = self.clutches.roller_cmd[off] / self.clutches.rate
                s.tp_length = max(by_roller, cd.handover_min_s)
                self.pid.reset()
            length = s.tp_length
            u = tau / length
            # (a cosine closing: no closing torque left to vanish as the clutch locks)
            slip_des = s.tp_slip0_rpm * (1.0 - smooth_step(u))
            closing = s.tp_slip0_rpm * RAD_S_PER_RPM * smooth_step_rate(u) / length
            ff = max(min(te, t_drv), 0.0) + self.engine_inertia * closing
            n_e_now = n_e + self.engine_rpm_rate * self.engine_sample_age_s
            hi = self.clutches.max_torque(on)
            total = self.pid.update(n_e_now - n_to - slip_des, self.cycle_s, ff, 0.0, hi)
            # what the off-going roller will have come down to by the next command
            mu_off = self.adapt.mu_hat(off)
            x_off = max(self.clutches.roller_cmd[off] - self.clutches.rate * dt, 0.0)
            off_cap = mu_off * self.maps[off].k_of_roller(x_off)
            off_now = self.clutches.commanded_torque(off)
            # The output's jerk: the oncoming torque's rise through its gear less the
            # off-going's fall through its own, within handover_jerk_mps3.
            m = self.model
            k_on, k_off = m.accel_per_nm(s.to_gear), m.accel_per_nm(s.from_gear)
            rise = (cd.handover_jerk_mps3 * dt + k_off * max(off_now - off_cap, 0.0)) / k_on
            self.torque_target[off] = 0.0
            self.torque_target[on] = min(max(total - off_cap, 0.0), self.torque_target[on] + rise)
            k0 = s.red_frac
            k = k0 + (1.0 - k0) * smooth_step(tau / max(s.tp_length * 0.5, 0.02))
            red = t_drv - (t_drv - target) * k
            self.torque_req = (1, red, True)
            s.red_end = t_drv - red
            opened = self.clutches.roller_cmd[off] <= 0.0
            if tau >= s.tp_length and opened and abs(n_e - n_to) < cd.lock_slip_rpm or tau > 0.35:
                self._set_phase(Phase.LOCKUP, t)
            return
        if s.kind == ShiftType.POWER_ON_UPSHIFT:
            # Seed Fig. 8.13: oncoming ramps up by feed-forward to the torque it will carry in
            # the new gear, the off-going ramps down with a margin that vanishes at the end
            # (no flare, no tie-up).
            # The oncoming torque rises at the jerk-limited rate from what its roller command
            # already gives (a roller held back by its speed limit does not catch up with a
            # jolt where the clutch map is steep), softly at both ends.
            # Follow the engine if the driver lifts during the torque phase.
            # (not the spark retard the TCU asked for itself: that may act a frame early)
            te_drv = te if s.t_inertia_plan is None else max(te, s.driver_torque_nm)
            t_end = max(min(s.on_torque_start_nm, te_drv + 10.0), 0.0)
            on_now = self.clutches.commanded_torque(on)
            rate = s.tp_rate_nm_s * smooth_step(tau / cu.torque_phase_start_s + 0.2)
            # A lift takes output torque away by itself (r_from · dT_e/dt): the hand-over
            # slows by as much, so that the two together stay near the design jerk.
            # (only while the pedal falls: not the full-load curve falling with speed)
            falling = self.pedal_rate < PEDAL_FALLING_PCT_S
            fall = max(-self.engine_torque_rate, 0.0) * s.tp_lift_gain if falling else 0.0
            rate = max(rate - fall, 0.4 * rate)
            left = t_end - on_now
            rate = min(rate, max(left / cu.torque_phase_end_s, 0.2 * s.tp_rate_nm_s))
            on_next = min(on_now + rate * dt, t_end)
            self.torque_target[on] = on_next
            x = on_next / t_end if t_end > 1.0 else 1.0
            margin = (1.0 - x) * (cu.prep_margin_frac * t_end + cu.prep_margin_nm)
            self.torque_target[off] = max((1.0 - x) * t_end + margin, 0.0)
            # When the off-going clutch will be open (its roller at full rate, then the servo
            # lag) is known: the spark retard is requested that much ahead, so that it acts
            # as the inertia phase begins (seed Fig. 8.15: reduction timed to the phase).
            # Open means: the off-going capacity below open_torque_nm (the engine breaks away
            # there), not the roller at zero, a few mm and ~15 ms later.
            rate_off = self.clutches.rate
            x_open = self.maps[off].roller_for_torque(self.adapt.mu_hat(off), cu.open_torque_nm)
            t_open = max(self.clutches.roller_cmd[off] - x_open, 0.0) / rate_off + cu.open_lag_s
            if s.t_inertia_plan is None and falling:
                # No reduction asked yet: the engine reports the driver's torque, and a
                # lift before the inertia phase sizes the spark for what is left of it.
                s.driver_torque_nm = min(s.driver_torque_nm, te)
            if (
                x >= 0.9
                and s.t_inertia_plan is None
                and t_open <= cu.reduction_lead_s + self.cycle_s
                and not self._lifting(inp, s)
            ):
                # Planned the frame before the request must go out, the spark timed to act at
                # the predicted opening itself, not up to a frame after it: the requests sample
                # that one continuous plan, so the cycle phase moves no edge by a frame.
                n_e = inp.engine_speed_rpm
                slip = abs(n_e - self._gear_rpm(inp, s.to_gear)) * RAD_S_PER_RPM
                s.t_inertia_plan = t + t_open
                self._plan_upshift_inertia(s, self.engine_inertia * slip, 0.0)
            if s.t_inertia_plan is not None and s.alpha > 0.0:
                tau_i = t - s.t_inertia_plan + cu.reduction_lead_s
                self.torque_req = (1, self._expected_engine_torque(s, tau_i), True)
            if x >= 0.995:
                self.torque_target[off] = 0.0
                # The off-going roller must be open (measured, a cycle old) before the engine
                # is pulled below the off-going shaft: else the two clutches tie up.
                x_meas = inp.cl1_roller_mm if off == 0 else inp.cl2_roller_mm
                left = self.maps[off].torque_nm(self.adapt.mu_hat(off), x_meas)
                opened = left < cu.open_torque_nm and self.clutches.roller_cmd[off] <= 0.0
                # (or the predicted opening reached, the spark planned for it acting then, if
                # the measured roller, a frame behind, is that close: not a stuck one)
                due = (
                    s.t_inertia_plan is not None
                    and t >= s.t_inertia_plan
                    and left < 2.0 * cu.open_torque_nm
                )
                if opened or due or tau >= s.tp_length:
                    self._start_inertia(inp, s, t)
            elif tau >= s.tp_length:
                self._start_inertia(inp, s, t)
            return
        x = smooth_step(tau / s.tp_length)
        t_in = abs(min(s.off_torque_start_nm, 0.0))
        if s.kind == ShiftType.POWER_OFF_DOWNSHIFT:
            # The faster oncoming shaft can take the engine's drag torque over directly.
            self.torque_target[on] = x * t_in
            # The blip of the inertia phase to come starts here, its lead ahead of it.
            rise = self._gear_rpm(inp, s.to_gear) - inp.engine_speed_rpm
            inertia = self.engine_inertia * abs(rise) * RAD_S_PER_RPM
            self._blip(s, tau - s.tp_length, self._blip_phase_length(inertia), rise)
        else:
            self.torque_target[on] = 0.0  # a coast upshift releases first
        self.torque_target[off] = (1.0 - x) * (t_in * 1.1 + 5.0)
        if tau >= s.tp_length:
            self.torque_target[off] = 0.0
            self._start_inertia(inp, s, t)

    def _start_inertia(self, inp, s: Shift, t: float) -> None:
        cu, cd = self.cal.upshift, self.cal.downshift
        n_from = self._shaft_rpm(inp, s.from_gear)
        n_to = self._gear_rpm(inp, s.to_gear)
        goal = n_to * (cd.flare_target if s.kind == ShiftType.POWER_ON_DOWNSHIFT else 1.0)
        s.n_off0 = inp.engine_speed_rpm - n_from  # ≈ 0 unless re-planned mid-phase
        if s.kind == ShiftType.POWER_ON_UPSHIFT:
            s.n_off0 = inp.engine_speed_rpm - self._shaft_rpm(inp, s.to_gear)  # slip to close
        slip0 = abs(inp.engine_speed_rpm - goal) * RAD_S_PER_RPM
        inertia = self.engine_inertia * slip0  # Nms to move into or out of the engine
        t_drv = max(s.driver_torque_nm, 0.0)
        s.alpha = 0.0
        if s.kind == ShiftType.POWER_ON_UPSHIFT and self._lifting(inp, s):
            # The driver is lifting: no spark plan for a torque that is going away; the
            # clutch closes the slip (a spark requested ahead is ramped out).
            self._set_phase(Phase.INERTIA_PHASE, t)
            self.pid = Pid(cu.pid_kp, cu.pid_ki, cu.pid_kd, cu.pid_integral_limit_nm)
            self._replan_closing(inp, s, t, s.n_off0, 0.0, 0.0)
            return
        if s.kind == ShiftType.POWER_ON_UPSHIFT:
            if s.t_inertia_plan is None:  # not planned ahead: the spark acts after its delay
                self._plan_upshift_inertia(s, inertia, cu.reduction_lead_s)
            else:  # planned, the spark requested ahead: keep it, the bump takes the rest
                # (in time as requested: the spark may already act, the slip changing from
                # a frame or two before the phase; re-timing it here would read as a lift)
                s.spark_start_s = s.t_inertia_plan + s.spark_start_s - t
                self._plan_upshift_inertia(s, inertia, s.spark_start_s, s.length, s.spark_nm)
            self.pid = Pid(cu.pid_kp, cu.pid_ki, cu.pid_kd, cu.pid_integral_limit_nm)
        elif s.kind == ShiftType.POWER_ON_DOWNSHIFT:
            # The engine's own torque flares it: the off-going clutch keeps what is left.
            expect = t_drv
            if self.schedule.kickdown_asked(inp.kickdown, inp.pedal_pct):
                # The engine is still spooling up: expect most of its nominal full-load
                # torque at the middle of the flare.
                mid = 0.5 * (inp.engine_speed_rpm + goal)
                expect = max(t_drv, 0.95 * self._full_load_nm(mid))
            avail = max(expect * cd.flare_torque_frac, 20.0)
            length = inertia / (1.0 - 0.5 * (cd.flare_round_start + cd.flare_round)) / avail
            s.length = min(max(length, cd.inertia_phase_min_s), cd.inertia_phase_s)
            self.pid = Pid(
                cd.offgoing_kp_nm_per_rpm, cd.offgoing_ki_nm_per_rpms, 0.0, cu.pid_integral_limit_nm
            )
        elif s.kind == ShiftType.POWER_OFF_DOWNSHIFT:
            s.length = self._blip_phase_length(inertia)
            self.pid = Pid(cu.pid_kp, cu.pid_ki, 0.0, cu.pid_integral_limit_nm)
        else:
            s.length = cu.power_off_inertia_phase_s
            self.pid = Pid(cu.pid_kp, cu.pid_ki, 0.0, cu.pid_integral_limit_nm)
        self._set_phase(Phase.INERTIA_PHASE, t)

    def _blip_phase_length(self, inertia_nms: float) -> float:
        """Inertia phase of a power-off downshift: long enough for the throttle blip, at most
        0.5 s (the engine's angular momentum to gain over what the blip can give)."""
        cu, cd = self.cal.upshift, self.cal.downshift
        avail = cd.blip_share * 0.6 * self.engine_max_nm
        length = 0.5 * math.pi * inertia_nms / max(avail, 1.0)
        return min(max(length, cu.power_off_inertia_phase_s), 0.5)

    def _blip(self, s: Shift, tau: float, length: float, rise_rpm: float) -> None:
        """Throttle blip of a power-off downshift (slow path, asked for blip_lead_s ahead of
        the trajectory for the air path's lag): blip_share of the engine's inertia torque
        along the designed rise at ``tau`` into the inertia phase of ``length``."""
        cd = self.cal.downshift
        xa = (tau + cd.blip_lead_s) / length
        if xa <= 0.0:
            return
        blip = cd.blip_share * self.engine_inertia * rise_rpm * RAD_S_PER_RPM
        blip *= smooth_step_rate(xa) / length
        if blip > 5.0:
            self.torque_req = (2, min(blip, self.engine_max_nm), False)

    def _plan_upshift_inertia(
        self,
        s: Shift,
        inertia: float,
        spark_start_s: float,
        length: float | None = None,
        spark_nm: float | None = None,
    ) -> None:
        """Power-on upshift inertia phase. The engine is pulled down by spark retard R (flat
        top, edges of spark_edge_s, acting from spark_start_s d on) plus a half-sine bump
        B·sin(πτ/L) of the oncoming clutch torque, the only part the output feels:
        R·(L − d − t_edge) + 2/π·B·L = I·Δω, and the bump's peak slope B·π/L·k stays within
        the jerk target → a quadratic in L. Given L and R (already requested), only B."""
        cu = self.cal.upshift
        t_drv = max(s.driver_torque_nm, 0.0)
        r_max = (1.0 - cu.spark_floor_fraction) * t_drv if t_drv > 20.0 else 0.0
        if spark_nm is not None:
            r_max = spark_nm
        d = spark_start_s
        if length is None:
            k = self.model.accel_per_nm(s.to_gear)
            c2 = 2.0 * self._shift_jerk(cu.inertia_jerk_mps3) / (math.pi**2 * k)
            c0 = r_max * (cu.spark_edge_s + d) + inertia
            length = (-r_max + math.sqrt(r_max * r_max + 4.0 * c2 * c0)) / (2.0 * c2)
            length = min(max(length, cu.inertia_phase_min_s), cu.inertia_phase_s)
        s.length = length
        s.spark_start_s = d
        s.edge = min(cu.spark_edge_s / (length - d), 0.5)
        s.spark_done = flare_profile(-d / (length - d), s.edge, s.edge)[0] if d < 0.0 else 0.0
        by_spark = (length - d) * (1.0 - s.edge) * (1.0 - s.spark_done)  # ∫ over the phase (s)
        bump = (inertia - r_max * by_spark) * 0.5 * math.pi / length
        if bump < 0.0 and spark_nm is None:  # the spark alone is enough: less of it
            bump, r_max = 0.0, inertia / by_spark
        s.spark_nm, s.bump_nm = r_max, max(bump, 0.0)
        s.alpha = 1.0 if r_max > 0.0 else 0.0

    def _asked_engine_torque(self, s: Shift, tau: float) -> float:
        """What the engine was asked for when the torque it reports was made (a frame ago;
        the least from 20 ms before to a spark edge plus 20 ms after, so that the reported
        torque lagging a spark edge, or a spark acting a frame or two earlier than
        reduction_lead_s assumes, is not taken for a lift)."""
        t0 = tau - self.cycle_s - 0.02
        t1 = tau - self.cycle_s + 0.02 + self.cal.upshift.spark_edge_s
        # three points as before (per-cycle cost): the flat top is wider than their spacing
        return min(self._expected_engine_torque(s, t0 + (t1 - t0) * k * 0.5) for k in (0, 1, 2))

    def _lifting(self, inp: TcuInputs, s: Shift) -> bool:
        """The driver is taking torque away during a power-on upshift: the pedal is well
        below where it was at the decision, or off with the engine near zero torque."""
        if inp.pedal_pct < s.pedal_start_pct - self.cal.upshift.lift_pedal_pct:
            return True
        return inp.pedal_pct < 3.0 and inp.engine_torque_nm < 15.0

    def _replan_closing(
        self,
        inp,
        s: Shift,
        t: float,
        slip_rpm: float,
        rate_rpm_s: float,
        acc_rpm_s2: float,
        max_jerk_mps3: float = math.inf,
    ) -> bool:
        """Re-plan the rest of a power-on upshift's inertia phase after a lift (the designed
        trajectory of Eq. 8.26, made anew from the present state): the slip closes
        from where it is (value, rate, curvature) as closing_quintic, by the clutch alone
        (the spark plan was made for a torque the driver no longer asks for). Length: the
        shortest whose clutch-torque rate I·|s̈| gives at most the design jerk at the output
        and that does not pull the engine below the oncoming shaft. Nothing changes (False)
        when the gentlest such closing exceeds max_jerk_mps3."""
        cu = self.cal.upshift
        m = self.model
        k = m.accel_per_nm(s.to_gear)
        jerk = interp(cu.jerk_pedal_pct, cu.inertia_jerk_mps3, s.pedal_start_pct)
        s0 = max(slip_rpm, 1.0)
        scale = k * self.engine_inertia * s0 * RAD_S_PER_RPM  # jerk per unit q'' / L²
        # The spark takes the same shape as the inertia torque I·|ṡ|, scaled to what retard
        # can give (down to the engine's floor): one smaller bump at the output, no clipped
        # edge, so a shorter closing stays within the jerk. Only for a driver still asking
        # for torque (a foot coming off leaves nothing to retard: the engine falls by itself).
        te_ref = inp.engine_torque_nm
        # (Not for a lift seen at the pedal mid-phase, which re-plans only if the clutch alone
        # stays gentle: a spark cut into a bump under way made those shifts rougher.)
        spark = inp.pedal_pct >= cu.closing_spark_min_pedal_pct and te_ref > cu.closing_spark_min_nm
        spark = spark and max_jerk_mps3 == math.inf
        avail_nm = (1.0 - cu.spark_floor_fraction) * te_ref if spark else 0.0
        steps = 20
        pick = None  # (undershoot ok, jerk, length, coefficients, spark gain)
        length = cu.inertia_phase_min_s * 0.5
        while length <= cu.inertia_phase_s + 1e-9:
            c = closing_quintic(rate_rpm_s * length / s0, acc_rpm_s2 * length * length / s0)
            peak, low, fastest = 0.0, 1.0, 0.0
            for i in range(steps + 1):
                q, dq, d2q = quintic(c, i / steps)
                peak, low, fastest = max(peak, abs(d2q)), min(low, q), max(fastest, -dq)
            peak_nm = self.engine_inertia * s0 * RAD_S_PER_RPM * fastest / length
            gain = min(cu.closing_spark_share, avail_nm / max(peak_nm, 1.0))
            felt = scale * peak / (length * length) * (1.0 - gain)
            cand = (low > -0.02, felt, length, c, gain)
            if cand[0] and cand[1] <= jerk:
                pick = cand
                break
            if pick is None or (cand[0], -cand[1]) > (pick[0], -pick[1]):
                pick = cand
            length += 0.02
        if pick[1] > max_jerk_mps3 or (not pick[0] and max_jerk_mps3 < math.inf):
            return False
        s.length, s.closing = pick[2], pick[3]
        s.n_off0 = slip_rpm
        s.closing_ref_nm, s.closing_spark_gain = te_ref, pick[4]
        falling = self.pedal_rate < PEDAL_FALLING_PCT_S
        s.closing_ref_rate_nm_s = min(self.engine_torque_rate, 0.0) if falling else 0.0
        # From rest (a lift seen by the phase start), the closing waits for the spark's delay
        # so that both start together; under way, it carries on at once.
        start_s = cu.reduction_lead_s if rate_rpm_s == 0.0 and s.closing_spark_gain > 0.0 else 0.0
        s.alpha, s.spark_nm, s.bump_nm = 0.0, 0.0, 0.0
        self.t_phase = t + start_s
        prev = self.prev_out
        if s.spark_release_nm is None and prev is not None and prev.torque_req_mode == 1:
            s.spark_release_nm = prev.torque_req_nm
        s.release_nm_s = jerk / k
        return True

    def _release_spark(
        self, s: Shift, te: float, dt: float, hold_while_lifting: bool = True
    ) -> None:
        """A spark limit left over from an abandoned plan is held while the pedal still
        falls (the driver's torque is coming down to it; not once the clutch has locked),
        then rises at the design-jerk rate until the engine no longer reaches it (the
        driver's own torque is below)."""
        if s.spark_release_nm is None:
            return
        rising = not hold_while_lifting or self.pedal_rate >= PEDAL_FALLING_PCT_S
        limit = s.spark_release_nm + (s.release_nm_s * dt if rising else 0.0)
        if te < limit - 30.0:
            s.spark_release_nm = None
            return
        s.spark_release_nm = limit
        mode, asked, _ = self.torque_req  # a closing's own spark this cycle: the lower one
        self.torque_req = (1, min(limit, asked) if mode == 1 else limit, True)

    def _closing_spark(self, s: Shift, tau: float, length: float) -> None:
        """Spark retard under a re-planned closing (seed Fig. 8.15, the reduction that is
        still available after a lift): the engine is limited to the torque it had at the
        re-plan less a share of the inertia torque I·|ṡ| the closing frees (a request
        reduction_lead_s ahead), so the clutch, fed forward from the engine torque measured,
        takes only the rest. The limit is absolute: while it binds, the engine torque no
        longer depends on where the pedal goes; it returns above the engine's own torque as
        the closing ends (ṡ → 0), so nothing is left to ramp out at lock-up."""
        cu = self.cal.upshift
        tr = tau + cu.reduction_lead_s
        xr = tr / length
        # what the engine would give without the spark: still falling as at the re-plan
        # (the air path follows the pedal), so the output comes down with the driver's torque
        ref = s.closing_ref_nm + s.closing_ref_rate_nm_s * min(max(tr, 0.0), length)
        if xr >= 1.0:
            if s.spark_release_nm is None and s.closing_ref_rate_nm_s < 0.0:
                # the limit may still bind: it is ramped out, not dropped
                s.spark_release_nm = ref
            return
        dq = quintic(s.closing, xr)[1]
        # inertia torque the closing frees from the engine (Nm): I·n_off0·|q'|/L
        inertia_nm = self.engine_inertia * s.n_off0 * RAD_S_PER_RPM * max(-dq, 0.0) / length
        limit = ref - s.closing_spark_gain * inertia_nm
        limit = max(limit, cu.spark_floor_fraction * s.closing_ref_nm)
        if limit < s.closing_ref_nm - 5.0:
            self.torque_req = (1, limit, True)  # (a leftover limit below: _release_spark)

    def _inertia_phase(self, inp, s: Shift, off: int, on: int, tau: float, t: float, dt: float):
        """Speed phase of every shift: the engine follows a designed trajectory from the
        off-going shaft's speed to the oncoming one's (Eq. 8.26), smooth at both ends. The
        controlling clutch gets the torque the trajectory needs (feed-forward from the engine
        torque balance) plus PID on the speed error."""
        cu, cd = self.cal.upshift, self.cal.downshift
        n_e = inp.engine_speed_rpm
        n_from = self._shaft_rpm(inp, s.from_gear)
        n_to = self._shaft_rpm(inp, s.to_gear)
        acc_from, acc_to = s.acc0, s.acc_new
        kind = s.kind
        te = inp.engine_torque_nm
        down_on = kind == ShiftType.POWER_ON_DOWNSHIFT
        if down_on:
            n_to = self._gear_rpm(inp, s.to_gear)
            s.driver_torque_nm = max(s.driver_torque_nm, te)
        flare = cd.flare_target if down_on else 1.0
        goal = n_to * flare
        length = s.length
        if down_on:
            # The engine's own torque drives the flare and it builds up with the air path:
            # when the engine falls behind, the trajectory's clock slows down (time warp), so
            # the end of the flare stays smooth instead of overshooting.
            tau = s.tau_eff
            behind = self.n_des_rpm - n_e if s.tau_eff > 0.0 else 0.0
            s.tau_eff += self.cycle_s * min(max(1.0 - behind / cd.warp_rpm, 0.25), 1.0)
        x = tau / length
        if down_on:  # flat-topped acceleration: the engine's own torque is the limit
            f0, f1 = cd.flare_round_start, cd.flare_round

            def prof(u):
                return flare_profile(u, f0, f1)[0]

            def prof_rate(u):
                return flare_profile(u, f0, f1)[1]
        elif s.closing is not None:  # re-planned after a lift: the slip closes as q(u)
            c = s.closing

            def prof(u):
                return 1.0 - quintic(c, u)[0]

            def prof_rate(u):
                return -quintic(c, u)[1]
        elif kind == ShiftType.POWER_ON_UPSHIFT and s.spark_nm + s.bump_nm > 0.0:

            def prof(u):
                return self._upshift_profile(s, u)[0]

            def prof_rate(u):
                return self._upshift_profile(s, u)[1]
        else:
            prof, prof_rate = smooth_step, smooth_step_rate
        sx = prof(x)
        up_on = kind == ShiftType.POWER_ON_UPSHIFT
        # The engine gives less than it was asked for (the spark no longer takes torque off
        # it): the plan made for the torque at the decision is void. A lift seen at the
        # pedal (the engine still at the spark limit) re-plans only if the new closing stays
        # gentle: late in the phase, the plan under way is the smoother end.
        asked = self._asked_engine_torque(s, tau) if up_on and s.alpha > 0.0 else te
        void = te < asked - 10.0
        if up_on and s.closing is None and (void or self._lifting(inp, s)):
            # Re-plan from the designed slip, its rate and curvature (so the clutch torque
            # and its rate carry on), to be closed by the clutch alone.
            h = 0.02
            rate = -s.n_off0 * prof_rate(x) / length
            acc = -s.n_off0 * (prof_rate(x + h) - prof_rate(x)) / (h * length * length)
            limit = math.inf if void else cu.lift_replan_jerk_mps3
            if self._replan_closing(inp, s, t, s.n_off0 * (1.0 - sx), rate, acc, limit):
                self._inertia_phase(inp, s, off, on, t - self.t_phase, t, dt)
                return
        if up_on or s.closing is not None:
            # Relative to the oncoming shaft, which the torque phase has already set to the
            # new gear's acceleration: the engine closes the slip it had at the start.
            n_des = n_to + s.n_off0 * (1.0 - sx)
        else:
            n_des = n_from + s.n_off0 * (1.0 - sx) + (goal - n_from) * sx
        capped = False
        if down_on and not self._engaged(inp, s.to_gear):
            # The oncoming gear is still being synchronised: keep the engine below its shaft.
            n_meas = self._shaft_rpm(inp, s.to_gear)
            n_pred = n_e + max(self.engine_rpm_rate, 0.0) * 0.05  # clutch response time
            if n_des > n_meas - 40.0 or n_pred > n_meas - 40.0:
                n_des, capped = max(n_meas - 40.0, n_e - 20.0, n_from), True
                s.tau_eff = max(s.tau_eff - self.cycle_s, 0.0)  # hold the trajectory clock
        self.n_des_rpm = n_des  # for traces and tuning
        # Feed-forward a little ahead: the roller servo and the CAN path lag.
        ff_lead = cu.clutch_lead_s
        if up_on and s.closing is None:
            # The clutch bump starts at its steepest at the phase start: a full lead there
            # steps the oncoming command by B·sin(π·lead/L), which adds to the bump's jerk.
            ff_lead = cu.bump_lead_s
        xl = (tau + ff_lead) / length
        sl = prof(xl)
        if up_on or s.closing is not None:
            w_des_dot = acc_to - s.n_off0 * RAD_S_PER_RPM * prof_rate(xl) / length
        else:
            w_des_dot = (1.0 - sl) * acc_from + sl * acc_to * flare
            w_des_dot += (goal - n_from - s.n_off0) * RAD_S_PER_RPM * prof_rate(xl) / length
        if capped:
            w_des_dot = 0.0
        inertia_torque = self.engine_inertia * w_des_dot
        if s.closing is not None:
            if inp.pedal_pct < 3.0 and te < 15.0 and s.up:
                s.kind = ShiftType.POWER_OFF_UPSHIFT  # foot off: it ends as a coast upshift
            if (s.kind == ShiftType.POWER_ON_UPSHIFT or s.tip_in) and s.closing_spark_gain > 0.0:
                self._closing_spark(s, tau, length)
            self._release_spark(s, te, dt)
            t_eng, sigma, ctl = te, 1.0, on
        elif kind == ShiftType.POWER_ON_UPSHIFT:
            lead = cu.reduction_lead_s
            req = self._expected_engine_torque(s, tau + lead)
            if s.alpha > 0.0:
                self.torque_req = (1, req, True)
            t_eng = self._expected_engine_torque(s, tau + ff_lead)
            # The driver may be lifting: the engine tells, against what it was asked for
            # when the torque it reports was made (the least of that, so that the reported
            # torque lagging a spark edge is not taken for a lift).
            t_eng -= max(asked - te - 10.0, 0.0)
            sigma, ctl = 1.0, on
        elif kind == ShiftType.POWER_OFF_UPSHIFT:
            t_eng, sigma, ctl = te, 1.0, on
        elif kind == ShiftType.POWER_OFF_DOWNSHIFT:
            # Throttle blip (slow path, requested ahead by the air lag) supplies most of the
            # inertia torque of the engine's rise; the oncoming clutch the rest.
            self._blip(s, tau, length, goal - n_from - s.n_off0)
            t_eng, sigma, ctl = te, -1.0, on
            tip = inp.pedal_pct > s.pedal_start_pct + cu.lift_pedal_pct
            if n_e > n_to + 20.0 and tip and not s.tip_in:
                # A tip-in flared the engine past the oncoming shaft: from here on it is a
                # power-on upshift's closing (engine above the shaft, the driver asking for
                # torque): the slip closes from its value and rate by the oncoming clutch and
                # the spark (the catch that followed the blip's trajectory landed the engine
                # decelerating at 2000 rpm/s: 18.9 m/s³ on wltc).
                s.tip_in = True
                shaft_rate = self.estimator.shaft_acc_rad_s2[on] / RAD_S_PER_RPM
                if self._replan_closing(
                    inp, s, t, n_e - n_to, self.engine_rpm_rate - shaft_rate, 0.0
                ):
                    self._inertia_phase(inp, s, off, on, t - self.t_phase, t, dt)
                    return
            if n_e > n_to + 20.0:
                sigma = 1.0  # flared past the oncoming shaft (not by a tip-in): catch it
        else:  # power-on downshift: off-going clutch lets the engine flare
            t_eng, sigma, ctl = te, 1.0, off
            # Near the end of the flare the spark retard of the torque phase starts already,
            # so the off-going clutch does not have to catch the full engine torque.
            x0 = 1.0 - cd.reduction_early_frac
            xr = (tau + cu.reduction_lead_s) / length
            planned = self._engaged(inp, s.to_gear)  # the catch plans it (_flare_catch)
            if xr > x0 and (n_e >= 0.9 * goal or s.red_frac > 0.0) and not planned:
                t_drv = max(s.driver_torque_nm, 0.0)
                k = max(smooth_step((xr - x0) / max(1.0 - x0, 1e-3)), s.red_frac, 1e-3)
                s.red_frac = k
                self.torque_req = (1, t_drv * (1.0 - cd.torque_reduction * k), True)
        ff = sigma * (t_eng - inertia_torque)
        hi = self.clutches.max_torque(ctl)
        # (the engine speed brought to now when its frame is a cycle old: at 5 ms the error
        # would otherwise alternate by the trajectory's rate × one cycle)
        n_e_now = n_e + self.engine_rpm_rate * self.engine_sample_age_s
        torque = self.pid.update(sigma * (n_e_now - n_des), self.cycle_s, ff, 0.0, hi)
        if down_on:
            # The oncoming gear's synchroniser spins its shaft up against the output (25 Nm
            # cone torque: a step of ~0.4 m/s² at the vehicle, and the opposite step as it
            # ends). Until the gear is synchronised the off-going clutch keeps a plateau of
            # the driver's torque (the release does not run on into that step) and, once
            # the shaft is seen spinning up, holds what it carries then, so the output
            # stays flat in between; the flare goes on on the engine's surplus.
            self._select_oncoming(inp, s, t)
            n_sync = self._shaft_rpm(inp, s.to_gear)
            synced = n_sync > self._gear_rpm(inp, s.to_gear) - cd.sync_done_rpm
            if not synced and not self._engaged(inp, s.to_gear) and not s.preselected:
                torque = max(torque, cd.sync_plateau_frac * max(s.driver_torque_nm, 0.0))
                busy = inp.odd_sync_busy if shaft_of(s.to_gear) == 1 else inp.even_sync_busy
                spin = 0.0 < s.n_to_prev_rpm < n_sync - cd.sync_spin_rpm_s * dt
                if busy and (spin or s.sync_hold_nm is not None):
                    if s.sync_hold_nm is None:  # what it carries: its measured roller
                        x = inp.cl1_roller_mm if off == 0 else inp.cl2_roller_mm
                        s.sync_hold_nm = self.maps[off].torque_nm(self.adapt.mu_hat(off), x)
                    torque = max(torque, s.sync_hold_nm)
            s.n_to_prev_rpm = n_sync
            if self._engaged(inp, s.to_gear) and not capped:
                torque = self._flare_catch(inp, s, off, t, goal, n_e_now, torque)
            if not s.kickdown and s.catch_nm is None:
                # Not a kickdown: the off-going clutch lets go of the wheels no faster than
                # the upshift's torque-phase jerk at this pedal (its full roller rate gave
                # wltc's part-load 4-3s 10.8-11.3 m/s³).
                j = self._shift_jerk(cu.torque_phase_jerk_mps3)
                fall = j / self.model.accel_per_nm(s.from_gear)
                torque = max(torque, self.torque_target[off] - fall * dt)
        self.torque_target[ctl] = torque
        self.torque_target[on if ctl == off else off] = 0.0
        if down_on:
            settled = x >= 1.0 or self.engine_rpm_rate < 800.0  # not still shooting up
            # (a planned catch: once the off-going clutch carries the reduced engine torque or
            # the engine no longer rises)
            caught = s.catch_nm is not None and (
                s.catch_nm >= s.catch_full_nm - 2.0 or self.engine_rpm_rate < 300.0
            )
            ready = caught if s.catch_nm is not None else x > 0.6 and settled
            # (a caught engine just short of the oncoming shaft is over it as soon as the
            # off-going clutch lets go: its hand-over need not wait for the last few rpm)
            near = n_e >= n_to * (1.0 + 0.5 * (flare - 1.0)) - cd.handover_slip_rpm and ready
            near = near or x > 1.6
            if near and self._engaged(inp, s.to_gear):
                s.off_torque_start_nm = torque
                self._set_phase(Phase.TORQUE_PHASE, t)
            return
        slip = abs(n_e - n_to)
        lock = cu.lock_slip_rpm
        if (slip < lock and x >= 0.9) or x > 1.0 + 0.25 / length:
            self._set_phase(Phase.LOCKUP, t)

    # ------------------------------------------------------------------ outputs
