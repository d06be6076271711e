"""Launch and creep: the launch clutch catches the engine torque and closes the slip along
a designed engine-speed trajectory; creep at idle with the brake released."""

from __future__ import annotations

import math

from tcu.control_limits import (
    LIMP_MAX_RPM,
    clutch_of,
)
from tcu.shift_profiles import closing_quintic, quintic, smooth_step, smooth_step_rate
from tcu.signals import Phase, TcuInputs
from tcu.vehicle_model import RAD_S_PER_RPM


class LaunchControl:
    """Mixin of ``Controller``: open states, creep, launch and its lock-up."""

    def _open_states(self, inp: TcuInputs, t: float, dt: float, wanted_launch: int) -> None:
        v = inp.vehicle_speed_kph
        self.torque_target = [0.0, 0.0]
        self.shift = None
        if wanted_launch == -1:
            g = -1
            self._preselect(-1, 1)
        elif abs(v) < 3.0:
            g = self._allowed(1)
            self._preselect(g, 2 if g == 1 else 1)
        else:
            g = self._gear_for_speed(v, inp.pedal_pct)
            lower_ok = self.model.shaft_rpm_at(g - 1, v) < LIMP_MAX_RPM if g > 1 else False
            g = self._allowed(g, up=not lower_ok)
            other = g + 1 if g < 6 else g - 1
            # (rolled open just after a shift: its synchroniser waits as in a gear, unless the
            # driver asks for drive again)
            if not self._idle_shaft_held(t) or inp.pedal_pct > 3.0:
                self._preselect(g, other)
        self.launch_gear = g
        self.gear = 0
        if abs(v) < 1.0:
            self._set_phase(Phase.NEUTRAL_OPEN, t)
        if not self._engaged(inp, g):
            return
        brake_released = inp.brake_pct < 2.0 and not inp.brake_switch
        if inp.pedal_pct > 3.0:
            self._begin_launch(inp, t)
        elif brake_released and abs(v) < 8.0 and g in (1, 2, -1) and not self.deg.thermal_warning:
            self._set_phase(Phase.CREEP, t)

    def _launch(self, inp: TcuInputs, t: float, dt: float) -> None:
        c = self.cal.launch
        g = self.launch_gear
        i = clutch_of(g)
        n_e = inp.engine_speed_rpm
        n_s = self._shaft_rpm(inp, g)
        slip = n_e - n_s
        self.gear = g
        self.torque_target[1 - i] = 0.0
        other = 2 if g == 1 else (1 if g == -1 else (g + 1 if g < 6 else g - 1))
        self._preselect(g, other)
        if self.phase == Phase.CREEP:
            if inp.pedal_pct > 3.0:
                self._begin_launch(inp, t)
            elif inp.brake_pct > 5.0 or inp.brake_switch:
                self.torque_target[i] = max(
                    self.torque_target[i] - c.creep_ramp_nm_per_s * dt * 2, 0
                )
                if self.torque_target[i] <= 0.0:
                    self._set_phase(Phase.NEUTRAL_OPEN, t)
                return
            else:
                target = c.creep_torque_nm
                if n_e < c.stall_guard_rpm:
                    target *= 0.5
                if slip > 0.0:
                    # Near lock the clutch carries little more than the engine gives, so the
                    # engine is not pulled below idle and meets the shaft without deceleration
                    # (locked at -1700 rpm/s, 39 Nm of its inertia went into the driveline).
                    close = self.engine_inertia * slip * RAD_S_PER_RPM / c.creep_close_s
                    target = min(target, max(inp.engine_torque_nm, 0.0) + close + 5.0)
                cur = self.torque_target[i]
                self.torque_target[i] = (
                    min(cur + c.creep_ramp_nm_per_s * dt, target)
                    if cur < target
                    else max(cur - c.creep_ramp_nm_per_s * dt, target)
                )
                return
        if self.launch_lock_t is not None:
            self._launch_lockup(inp, t)
            return
        if self.launch_roll is not None and self._rolling_engagement(inp, t, dt, i, slip):
            return
        # LAUNCH: engine speed follows a reference that closes the slip over time.
        if inp.pedal_pct < 2.0 and abs(inp.vehicle_speed_kph) < 6.0:
            self._set_phase(Phase.CREEP if g in (1, -1) else Phase.COAST_OPEN, t)
            return
        tau = t - self.t_phase
        p = min(inp.pedal_pct / 100.0, 1.0)
        n_target = c.target_rpm_min + (c.target_rpm_max - c.target_rpm_min) * p
        # The engine is led up from where it was to its launch speed (no torque dip) ...
        rise = c.engine_rise_s
        n_up = self.launch_n0 + (n_target - self.launch_n0) * smooth_step(tau / rise)
        up_rate = (n_target - self.launch_n0) * smooth_step_rate(tau / rise) / rise
        # ... and held there while the shaft catches up. The slip then closes along a parabola
        # tangent to the present slip rate, so that the engine's acceleration grows smoothly
        # to the shaft's at lock-up (the clutch torque falls by I·ω̇ linearly, not in a step).
        t_close = c.close_time_max_s - (c.close_time_max_s - c.close_time_min_s) * p
        # Shaft acceleration from the (smooth) vehicle acceleration, rpm/s.
        m = self.model
        acc_raw = abs(self.estimator.vehicle_accel_mps2 * m.overall_ratio(g)) / m.tyre_radius_m
        self.launch_acc = self.launch_acc + 0.3 * (acc_raw / RAD_S_PER_RPM - self.launch_acc)
        acc_s = max(self.launch_acc, 0.0)
        if self.launch_close_t is None and tau > rise and slip <= 0.5 * acc_s * t_close:
            self.launch_close_t = t
            self.launch_slip0 = max(slip, 1.0)
            self.launch_close_len = max(2.0 * self.launch_slip0 / max(acc_s, 1.0), 0.15)
        elif self.launch_close_t is None and tau > rise + c.hold_max_s and slip > c.lock_slip_rpm:
            # The vehicle gains speed too slowly for the shaft to catch the engine up soon
            # (light pedal): the clutch brings the engine down to it, the slip closing as a
            # quintic from its present rate (the held engine: the shaft's), so the clutch
            # torque rises and falls back smoothly by the engine's deceleration torque.
            self.launch_close_t = t
            self.launch_slip0 = slip
            self.launch_close_len = max(t_close, slip / c.active_close_rpm_per_s)
            v0 = -acc_s * self.launch_close_len / slip
            self.launch_close_q = closing_quintic(v0, 0.0)
        if self.launch_close_t is not None:
            length = self.launch_close_len
            u = min((t - self.launch_close_t) / length, 1.0)
            if self.launch_close_q is not None:
                q, dq, _ = quintic(self.launch_close_q, u)
                n_ref = n_s + self.launch_slip0 * q
                n_ref_rate = acc_s + self.launch_slip0 * dq / length
            else:
                n_ref = n_s + self.launch_slip0 * (1.0 - u) ** 2
                n_ref_rate = acc_s - 2.0 * self.launch_slip0 * (1.0 - u) / length
        else:
            n_ref, n_ref_rate = max(n_up, n_s), up_rate
        tau_close = 0.0 if self.launch_close_t is None else t - self.launch_close_t
        te_drv = self.te_free if self.free_cycles < self.free_cycles_min else inp.engine_torque_nm
        ff = te_drv - self.engine_inertia * n_ref_rate * RAD_S_PER_RPM
        hi = min(self.clutches.max_torque(i), 1.25 * max(te_drv, 0.0) + 40.0)
        torque = self.launch_pid.update(n_e - n_ref, dt, ff, 0.0, hi)
        if (
            self.launch_close_t is None
            and tau > 0.5 * rise
            and n_e > n_target + 50.0
            and self.torque_target[i] < te_drv - 10.0
        ):
            # The clutch (rate-limited for jerk) lags a fast pedal: spark retard holds the
            # engine near its launch speed meanwhile.
            self.launch_pid.integral = max(self.launch_pid.integral, 0.0)
            lim = self.torque_target[i] + c.engine_cap_kp_nm_per_rpm * (n_target - n_e) + 20.0
            self.torque_req = (1, max(lim, 0.0), True)
        if n_e < c.stall_guard_rpm:
            torque = min(torque, 0.5 * max(inp.engine_torque_nm, 0.0))
        # Rate limit: the vehicle's jerk follows the clutch torque directly in a launch.
        cur = self.torque_target[i]
        step = c.torque_rate_nm_per_s * (1.0 + c.torque_rate_pedal_gain * p) * dt
        limited = min(max(torque, cur - step), cur + step)
        if limited != torque:  # anti-windup: no integration while the rate limit holds
            pid = self.launch_pid
            err = n_e - n_ref
            if (limited < torque) == (err > 0):
                pid.integral -= pid.ki * err * dt
        self.torque_target[i] = limited
        if abs(slip) < c.lock_slip_rpm and (
            tau_close > 0.8 * getattr(self, "launch_close_len", 0.0)
            and self.launch_close_t
            or tau > 4.0
        ):
            self._start_lockup(t, g)

    def _begin_launch(self, inp: TcuInputs, t: float) -> None:
        self.launch_pid.reset()
        self.launch_n0 = inp.engine_speed_rpm
        self.launch_close_t = None
        self.launch_close_q = None
        self.launch_acc = 0.0
        self.launch_roll = None
        c = self.cal.launch
        slip = inp.engine_speed_rpm - self._shaft_rpm(inp, self.launch_gear)
        if slip < -c.roll_slip_rpm:
            # Rolling, the engine slower than its gear's shaft: it is brought up to it along
            # a designed slip trajectory (its torque and, where short, the clutch's pull).
            inertia = self.engine_inertia * -slip * RAD_S_PER_RPM
            length = 0.5 * math.pi * inertia / c.roll_torque_nm
            length = min(max(length, c.roll_min_s), c.roll_max_s)
            self.launch_roll = (t, slip, length)
        self._set_phase(Phase.LAUNCH, t)

    def _rolling_engagement(self, inp: TcuInputs, t: float, dt: float, i: int, slip: float):
        """Engagement while rolling with the engine below the gear's shaft (after rolling
        open at low speed): the slip closes as a cosine to a little above zero, the clutch
        pulling the engine up only by what its own torque lacks (the car feels that pull), so
        that the engine goes over the shaft speed with the clutch nearly open; the launch
        takes it on from there (False). Locked at the crossing, an engine accelerating on the
        driver's torque stopped against the clutch (a jolt of that torque); a clutch still
        pulling there reversed its torque."""
        c = self.cal.launch
        t0, slip0, length = self.launch_roll
        u = (t - t0) / length
        if slip > c.lock_slip_rpm or u > 2.0:
            self.launch_roll = None
            self.launch_n0 = inp.engine_speed_rpm
            self.t_phase = t  # (the launch proper: its engine rise starts here)
            return False
        m = self.model
        g = self.launch_gear
        acc_s = self.estimator.vehicle_accel_mps2 * m.overall_ratio(g) / m.tyre_radius_m
        span = c.roll_end_slip_rpm - slip0
        n_ref = self._shaft_rpm(inp, g) + slip0 + span * smooth_step(u)
        rate_ref = acc_s + span * smooth_step_rate(u) / length * RAD_S_PER_RPM
        behind = max(n_ref - inp.engine_speed_rpm, 0.0)
        pull = self.engine_inertia * rate_ref - inp.engine_torque_nm
        pull = min(max(pull + c.slip_kp_nm_per_rpm * behind, 0.0), c.roll_torque_nm + 40.0)
        cur = self.torque_target[i]
        step = c.torque_rate_nm_per_s * dt
        self.torque_target[i] = min(max(pull, cur - 4.0 * step), cur + step)
        return True

    def _start_lockup(self, t: float, gear: int) -> None:
        self.gear = gear
        self.launch_lock_t = t

    def _launch_lockup(self, inp: TcuInputs, t: float) -> None:
        """End of a launch: a step on the clutch secures the lock before normal holding."""
        i = clutch_of(self.gear)
        hold = self._hold_torque(inp.engine_torque_nm) + self.cal.upshift.lockup_step_nm
        self.torque_target[i] = max(self.torque_target[i], hold)
        if t - self.launch_lock_t >= self.cal.upshift.lockup_s:
            self.launch_lock_t = None
            self.t_last_shift = t
            self.hold_idle_shaft = True
            self._set_phase(Phase.LOCKED, t)
