"""The TCU core: ``Controller.step(inputs, t) -> outputs`` — no I/O, no clock, no globals.

Top-level phases (tcu.signals.Phase): open at rest, creep, launch, locked in a gear, the
shift phases (preparation, torque phase, inertia phase, lock-up), open while rolling, and the
safe state. The controller thinks in clutch torque; ``ClutchCommander`` turns torque into
roller positions through the inverse clutch model and the learned friction (seed §8.5).
"""

from __future__ import annotations

from tcu.calibration import calibration
from tcu.clutch_adaptation import ClutchAdaptation
from tcu.clutch_command import ClutchCommander
from tcu.clutch_model import ClutchMap, geometries_from_config
from tcu.clutch_thermal_model import ClutchThermalModel
from tcu.clutch_torque_estimator import ClutchTorqueEstimator
from tcu.control_limits import (
    BRAKE_OVERRIDE_NM,
    OPEN_PHASES,
    REV_LIMIT_END_RPM,
    REV_LIMIT_START_RPM,
    REV_LIMIT_TORQUE_NM,
    SHIFT_PHASES,
    TIE_UP_GUARD_NM,
    WALKING_SPEED_KPH,
    clutch_of,
)
from tcu.degraded_driving import DegradedDriving
from tcu.launch_control import LaunchControl
from tcu.pid import Pid
from tcu.safety.fault_reactions import NOMINAL, Degradation
from tcu.safety.supervisor import SafetySupervisor
from tcu.shift_control import Shift, ShiftControl
from tcu.shift_profiles import interp
from tcu.shift_schedule import ShiftSchedule
from tcu.signals import DriveMode, Phase, ShiftType, TcuInputs, TcuOutputs
from tcu.vehicle_model import RAD_S_PER_RPM, VehicleModel, shaft_of

RATE_WINDOW_S = 0.010  # input rates over this (s): the DBC cycle time of ENGINE_STATUS
FREE_TIME_S = 0.05  # no torque request for this long (s): the reported torque is the driver's


class Controller(LaunchControl, ShiftControl, DegradedDriving):
    """The cyclic TCU task's core. Launch (tcu/launch_control.py), shifts
    (tcu/shift_control.py) and degraded driving (tcu/degraded_driving.py) are its parts."""

    def __init__(self, cfg: dict):
        self.cfg = cfg
        self.cal = cal = calibration(cfg)
        self.model = VehicleModel.from_config(cfg)
        self.cycle_s = cal.cycle_ms / 1000.0
        # Input rates are taken over RATE_WINDOW_S (the 10 ms period of ENGINE_STATUS):
        # at a faster cycle, a difference over one cycle would alternate 0 and twice the
        # rate between frames. Filters and counts in cycles keep their time constants.
        self.rate_lag = max(1, round(RATE_WINDOW_S / self.cycle_s))
        self.rate_hist: list[tuple[float, float, float, float]] = []
        self.free_cycles_min = max(1, round(FREE_TIME_S / self.cycle_s))
        geo = geometries_from_config(cfg["clutch"])
        self.maps = (ClutchMap(geo[0]), ClutchMap(geo[1]))
        est = cal.estimator
        self.adapt = ClutchAdaptation(
            cfg["clutch"]["mu_nominal"],
            est.adapt_gain,
            est.adapt_min_torque_nm,
            est.adapt_min_slip_rpm,
            est.mu_correction_min,
            est.mu_correction_max,
        )
        self.clutches = ClutchCommander(self.maps, self.adapt, cal.roller_rate_mm_per_s)
        self.estimator = ClutchTorqueEstimator(
            self.model,
            self.cycle_s,
            est.accel_window_s,
            est.use_accelerometer,
            est.mesh_efficiency,
            cfg["driveline"]["shaft_drag_nm"],
            cfg["driveline"]["shaft_viscous_nms_per_rad"],
        )
        th = cal.thermal
        self.thermal = ClutchThermalModel(
            tuple(th.heat_capacity_j_per_k), tuple(th.cooling_w_per_k), th.housing_temp_c
        )
        self.schedule = ShiftSchedule(cal.schedule, self.model.shaft_rpm_at, cal.redline_rpm)
        self.engine_inertia = self.model.engine_inertia + self.model.drum_inertia
        self.engine_max_nm = max(cfg["engine"]["full_load_nm"])  # nominal engine data
        self.full_load = (
            tuple(cfg["engine"]["full_load_rpm"]),
            tuple(cfg["engine"]["full_load_nm"]),
        )
        self.phase = Phase.NEUTRAL_OPEN
        self.gear = 0  # the gear the TCU drives in (0: none)
        self.launch_gear = 1
        self.launch_lock_t: float | None = None
        self.shift: Shift | None = None
        self.t_phase = 0.0
        self.t_last_shift = -10.0
        self.t_prev: float | None = None
        self.torque_target = [0.0, 0.0]
        self.gear_target = [0, 0]  # odd, even shaft
        self.torque_req = (0, 0.0, False)
        self.pid = Pid(
            cal.upshift.pid_kp,
            cal.upshift.pid_ki,
            cal.upshift.pid_kd,
            cal.upshift.pid_integral_limit_nm,
        )
        self.launch_pid = Pid(
            cal.launch.slip_kp_nm_per_rpm, cal.launch.slip_ki_nm_per_rpms, 0.0, 150.0
        )
        self.tip_counts: tuple[int, int] | None = None
        self.manual_request = 0
        self.safe_reason = ""
        self.valid_since: float | None = None
        self.last_estimate = (0.0, 0.0)
        self.prev_engine_rpm = 0.0
        self.engine_rpm_rate = 0.0
        self.engine_sample_age_s = 0.0
        self.prev_engine_torque = 0.0
        self.engine_torque_rate = 0.0
        self.n_des_rpm = 0.0
        self.launch_n0 = 800.0
        self.prev_pedal = 0.0
        self.pedal_rate = 0.0
        self.free_cycles = 0
        self.te_free = 0.0
        self.launch_close_t: float | None = None
        self.launch_slip0 = 0.0
        self.launch_acc = 0.0
        self.hold_idle_shaft = False  # after the last shift: see _idle_shaft_held
        self.presel_wait_since: float | None = None
        self.pending_gear: int | None = None
        self.kickdown_gear: int | None = None  # predicted kickdown gear (pre-selected)
        self.kickdown_gear_t = 0.0  # when it was last predicted
        self.launch_close_len = 0.5
        self.launch_close_q: tuple | None = None  # an active closing's quintic coefficients
        # rolling engagement with the engine below the shaft: (t0, slip0 rpm, length s)
        self.launch_roll: tuple[float, float, float] | None = None
        # Monitoring, DTCs and the degraded mode they call for (tcu/safety/).
        self.supervisor = SafetySupervisor(
            self.model, th.warn_c, th.critical_c, cal.actuator_rate_mm_per_s
        )
        self.deg: Degradation = NOMINAL
        self.prev_out: TcuOutputs | None = None

    # ------------------------------------------------------------------ helpers
    def _hold_torque(self, engine_torque: float) -> float:
        c = self.cal
        return max(
            c.clutch_hold_min_nm,
            c.clutch_hold_margin * abs(engine_torque) + c.clutch_hold_offset_nm,
        )

    @staticmethod
    def _shaft_rpm(inp: TcuInputs, gear: int) -> float:
        return inp.shaft1_speed_rpm if shaft_of(gear) == 1 else inp.shaft2_speed_rpm

    def _full_load_nm(self, rpm: float) -> float:
        """Nominal full-load engine torque (engine data the TCU is calibrated with)."""
        return interp(self.full_load[0], self.full_load[1], rpm)

    def _gear_rpm(self, inp: TcuInputs, gear: int) -> float:
        """Input-shaft speed ``gear`` has (or will have once engaged), from the output speed."""
        return abs(self.model.overall_ratio(gear) * inp.output_speed_rpm)

    @staticmethod
    def _engaged(inp: TcuInputs, gear: int) -> bool:
        return (inp.odd_gear_engaged if shaft_of(gear) == 1 else inp.even_gear_engaged) == gear

    def _set_phase(self, phase: Phase, t: float) -> None:
        if phase != self.phase:
            self.launch_lock_t = None
            self.phase = phase
            self.t_phase = t

    def _idle_shaft_held(self, t: float) -> bool:
        """The idle shaft keeps its gear for preselect_delay_s after a shift (and a launch):
        its synchroniser's reaction at the output would fall into the shift's end."""
        recent = t - self.t_last_shift < self.cal.schedule["preselect_delay_s"]
        return recent and self.hold_idle_shaft

    def _preselect(self, gear: int, other_gear: int | None = None) -> None:
        """Put ``gear`` on its shaft; optionally ``other_gear`` on the other one."""
        self.gear_target[clutch_of(gear)] = gear
        if other_gear is not None and clutch_of(other_gear) != clutch_of(gear):
            self.gear_target[clutch_of(other_gear)] = other_gear

    def _gear_for_speed(self, v_kph: float, pedal: float) -> int:
        g = 1
        while g < 6 and v_kph > self.schedule.downshift_kph(g + 1, pedal) + 2.0:
            g += 1
        return g

    # ------------------------------------------------------------------ main step
    def step(self, inp: TcuInputs, t: float) -> TcuOutputs:
        dt = self.cycle_s if self.t_prev is None else max(t - self.t_prev, 1e-4)
        self.t_prev = t
        hist = self.rate_hist
        if len(hist) >= self.rate_lag:
            t_ref, self.prev_engine_rpm, self.prev_engine_torque, self.prev_pedal = hist[0]
            dt_rate = max(t - t_ref, 1e-4)
            del hist[0]
        else:
            dt_rate = dt * len(hist) if hist else dt
            if hist:
                _, self.prev_engine_rpm, self.prev_engine_torque, self.prev_pedal = hist[0]
        # Age of the engine speed sample: at a cycle faster than its frame, every other
        # cycle sees the last frame again (exactly the same value).
        same = bool(hist) and inp.engine_speed_rpm == hist[-1][1]
        self.engine_sample_age_s = (
            min(self.engine_sample_age_s + dt, RATE_WINDOW_S) if same else 0.0
        )
        hist.append((t, inp.engine_speed_rpm, inp.engine_torque_nm, inp.pedal_pct))
        self.engine_rpm_rate = (inp.engine_speed_rpm - self.prev_engine_rpm) / dt_rate
        # Engine torque rate (Nm/s), lightly filtered (time constant ~ one 10 ms window): a
        # lift shows in it before the shift has to react to the torque itself.
        te_rate = (inp.engine_torque_nm - self.prev_engine_torque) / dt_rate
        self.engine_torque_rate += (0.5 / self.rate_lag) * (te_rate - self.engine_torque_rate)
        self.pedal_rate = (inp.pedal_pct - self.prev_pedal) / dt_rate
        self.prev_pedal = inp.pedal_pct
        self._track_taps(inp)
        # The driver's (unreduced) engine torque: the reported torque while no intervention
        # has been requested for a few cycles, else the last such value.
        self.free_cycles = self.free_cycles + 1 if self.torque_req[0] == 0 else 0
        if self.free_cycles >= self.free_cycles_min:
            self.te_free = inp.engine_torque_nm
        self.torque_req = (0, 0.0, False)
        self.deg = self.supervisor.update(
            inp,
            self.prev_out,
            t,
            (self.thermal.temp_c[0], self.thermal.temp_c[1]),
            int(self.phase),
            self.gear,
        )
        critical_ok = (
            inp.engine_valid and inp.speeds_valid and inp.wheel_valid and inp.actuators_valid
        )
        if not critical_ok:
            self._enter_safe(t, "plant frames missing or invalid")
        elif self.deg.mode == DriveMode.SAFE:
            self._enter_safe(t, self.deg.reason)
        elif self.phase == Phase.SAFE_OPEN:
            if self.valid_since is None:
                self.valid_since = t
            if t - self.valid_since >= 0.2:
                self.valid_since = None
                self.shift = None
                self._set_phase(Phase.COAST_OPEN, t)
        if self.phase != Phase.SAFE_OPEN:
            self._limp_guard(inp, t)
            self._drive(inp, t, dt)
            self._thermal_guard(inp, t)
        out = self._outputs(inp, t, dt, critical_ok)
        self.prev_out = out
        return out

    # ------------------------------------------------------------------ fault reactions
    def _track_taps(self, inp: TcuInputs) -> None:
        counts = (inp.tip_up_count, inp.tip_down_count)
        if self.tip_counts is not None and inp.driver_valid:
            up = (counts[0] - self.tip_counts[0]) & 0xF
            down = (counts[1] - self.tip_counts[1]) & 0xF
            if up and up < 8:
                self.manual_request = +1
            elif down and down < 8:
                self.manual_request = -1
        if inp.driver_valid:
            self.tip_counts = counts

    def _enter_safe(self, t: float, reason: str) -> None:
        self.safe_reason = reason
        self.valid_since = None
        self.shift = None
        self.torque_target = [0.0, 0.0]
        self._set_phase(Phase.SAFE_OPEN, t)

    # ------------------------------------------------------------------ driving logic
    def _drive(self, inp: TcuInputs, t: float, dt: float) -> None:
        sel = inp.selector if inp.driver_valid else "N"
        v = inp.vehicle_speed_kph
        if sel in ("P", "N"):
            self.shift = None
            self.torque_target = [0.0, 0.0]
            self.gear = 0
            if abs(v) < 2.0:
                self._preselect(1, 2)
            self._set_phase(Phase.NEUTRAL_OPEN if abs(v) < 2.0 else Phase.COAST_OPEN, t)
            self.manual_request = 0
            return
        reverse = sel == "R"
        wanted_launch = -1 if reverse else 1
        # Direction change only at walking speed.
        if (reverse and v > WALKING_SPEED_KPH) or (not reverse and v < -WALKING_SPEED_KPH):
            self.torque_target = [0.0, 0.0]
            self.shift = None
            if reverse and self.gear_target[1] == -1:
                self.gear_target[1] = 0  # never (keep) reverse selected above walking speed
            self._set_phase(Phase.COAST_OPEN, t)
            return
        if (
            reverse != (self.gear == -1)
            and self.gear != 0
            and self.phase not in (Phase.NEUTRAL_OPEN, Phase.COAST_OPEN)
        ):
            self.torque_target = [0.0, 0.0]
            self.shift = None
            self.gear = 0
            self._set_phase(Phase.NEUTRAL_OPEN, t)
        phase = self.phase
        if phase in (Phase.NEUTRAL_OPEN, Phase.COAST_OPEN):
            self._open_states(inp, t, dt, wanted_launch)
        elif phase in (Phase.CREEP, Phase.LAUNCH):
            self._launch(inp, t, dt)
        elif phase == Phase.LOCKED:
            self._locked(inp, t, dt, sel)
        elif phase in SHIFT_PHASES:
            self._shift(inp, t, dt)

    def _locked(self, inp: TcuInputs, t: float, dt: float, sel: str) -> None:
        g = self.gear
        i = clutch_of(g)
        v = inp.vehicle_speed_kph
        hold = self._hold_torque(inp.engine_torque_nm)
        if self.kickdown_gear is not None:
            hold = self._kickdown_clamp(inp, hold)
        cur = self.torque_target[i]
        # Approach the hold torque smoothly from above (after lock-up steps) or at once below.
        self.torque_target[i] = hold if hold >= cur else max(hold, cur - 400.0 * dt)
        self.torque_target[1 - i] = 0.0
        cal = self.cal.schedule
        if g in (1, 2, -1) and inp.pedal_pct < 2.0 and abs(v) < cal["coast_open_kph"]:
            self._set_phase(Phase.COAST_OPEN, t)
            return
        if inp.engine_speed_rpm < self.cal.launch.stall_guard_rpm:
            self._set_phase(Phase.COAST_OPEN, t)
            return
        if (
            inp.pedal_pct < 2.0
            and g != -1
            and self._shaft_rpm(inp, g) < cal["coast_open_rpm"]
            and (
                g <= 2
                or self.schedule.automatic(g, v, 0.0, False) >= g
                or self.model.shaft_rpm_at(g - 1, v) < cal["coast_open_rpm"] + 150.0
            )
        ):
            # Rolling down to idle with the foot off: open rather than lug or stall.
            self._set_phase(Phase.COAST_OPEN, t)
            return
        if g == -1:
            self._preselect(-1, 1)
            return
        # Gear selection.
        manual = sel == "M"
        if manual:
            desired = self.schedule.manual(g, v, self.manual_request)
            if self.manual_request == 0 and self.pending_gear is not None:
                desired = self.pending_gear  # a tap whose gear is still being selected
            self.manual_request = 0
        else:
            self.manual_request = 0
            desired = self.schedule.automatic(g, v, inp.pedal_pct, inp.kickdown)
            # (foot off and braking: a lower gear is judged on the speed it would be engaged at)
            v_end = v + min(self.estimator.vehicle_accel_mps2, 0.0) * 3.6 * cal["coast_shift_s"]
            if (
                inp.pedal_pct < 2.0
                and desired < g
                and (
                    v < cal["coast_downshift_min_kph"]
                    or self.model.shaft_rpm_at(desired, v_end) < cal["coast_open_rpm"]
                )
            ):
                desired = g  # not into a gear that would be let go as it engages
        if self.deg.mode in (DriveMode.LIMP_ODD, DriveMode.LIMP_EVEN) and desired != g:
            desired = self._allowed(desired, up=desired > g)
            if (
                desired != g
                and clutch_of(desired) == clutch_of(g)
                and t - self.t_last_shift >= cal["min_gear_time_s"]
            ):
                # Limp home on one half: a shift is open → re-select → close (AMT-like).
                self.t_last_shift = t
                self.torque_target = [0.0, 0.0]
                self.gear = 0
                self._set_phase(Phase.COAST_OPEN, t)
                return
            if desired == g or clutch_of(desired) == clutch_of(g):
                desired = g
        kick = self.schedule.kickdown_asked(inp.kickdown, inp.pedal_pct)
        recent = t - self.t_last_shift < cal["min_gear_time_s"]
        # The pedal going down fast towards the kickdown point: its gear on the idle shaft.
        kd = None if manual else self._kickdown_preselect(inp, t, g)
        if desired < g and not kick and not manual and self.pedal_rate > 150.0:
            if kd is not None:
                self._preselect(g, kd)
            return  # pedal still going down fast: wait and see whether it becomes a kickdown
        if desired != g and (manual or kick or not recent):
            self._begin_shift(inp, t, g, desired)
            return
        self.presel_wait_since = None
        self.pending_gear = None
        # Pre-select the predicted next gear on the idle shaft, once the driveline has
        # settled after a shift: the synchroniser's reaction torque on the output is felt.
        if self._idle_shaft_held(t):
            return
        pedal = inp.pedal_pct
        if g == 1:
            nxt = 2
        elif g == 6:
            nxt = 5
        else:
            mid = 0.5 * (
                self.schedule.upshift_kph(g, pedal) + self.schedule.downshift_kph(g, pedal)
            )
            # (not a lower gear the schedule would only take on a kickdown: after one, the
            # idle shaft would spin near the redline in it and the next upshift wait for its gear)
            low_rpm = self.model.shaft_rpm_at(g - 1, v)
            nxt = g + 1 if v >= mid or low_rpm > cal["downshift_target_rpm"] else g - 1
        if kd is not None:
            nxt = kd
        if self.deg.gear_allowed(nxt):
            self._preselect(g, nxt)

    def _outputs(self, inp: TcuInputs, t: float, dt: float, inputs_ok: bool) -> TcuOutputs:
        out = TcuOutputs()
        safe = self.phase == Phase.SAFE_OPEN
        if safe:
            self.torque_target = [0.0, 0.0]
        if self.phase not in (Phase.TORQUE_PHASE, Phase.INERTIA_PHASE, Phase.LOCKUP):
            # Tie-up guard: outside a shift's overlap only the driving clutch may close; a
            # clutch whose other half is still clamped (measured) on another gear stays open.
            mu = (self.adapt.mu_hat(0), self.adapt.mu_hat(1))
            meas = (inp.cl1_roller_mm, inp.cl2_roller_mm)
            engaged = (inp.odd_gear_engaged, inp.even_gear_engaged)
            for i in range(2):
                other = 1 - i
                other_cap = mu[other] * self.maps[other].k_of_roller(meas[other])
                if (
                    other_cap > TIE_UP_GUARD_NM
                    and engaged[other]
                    and engaged[i]
                    and self.torque_target[other] > TIE_UP_GUARD_NM
                ):
                    self.torque_target[i] = 0.0
        for i in range(2):
            self.clutches.command(i, self.torque_target[i], dt)
            if self.deg.clutch_forced_open[i]:
                self.clutches.roller_cmd[i] = 0.0  # fault reaction: that clutch open at once
                self.torque_target[i] = 0.0
        if safe:
            self.clutches.roller_cmd = [0.0, 0.0]  # open at once: normally-open clutches
        out.cl1_roller_cmd_mm, out.cl2_roller_cmd_mm = self.clutches.roller_cmd
        out.clutches_open_request = safe
        if (
            self.gear_target[1] == -1
            and inp.vehicle_speed_kph > WALKING_SPEED_KPH
            and inp.even_gear_engaged != -1
        ):
            self.gear_target[1] = 0  # last line of defence: no reverse selection while rolling
        out.odd_gear_target, out.even_gear_target = self.gear_target
        out.torque_req_mode, out.torque_req_nm, out.torque_req_fast = self.torque_req
        out.phase = self.phase
        s = self.shift
        out.shift_type = s.kind if s else ShiftType.NONE
        out.shift_from_gear = s.from_gear if s else self.gear
        out.current_gear = self.gear
        out.target_gear = s.to_gear if s else self.gear
        out.selector_actual = inp.selector
        if safe:
            out.drive_mode = DriveMode.SAFE
        elif self.deg.mode in (DriveMode.LIMP_ODD, DriveMode.LIMP_EVEN):
            out.drive_mode = self.deg.mode
        elif inp.selector == "M":
            out.drive_mode = DriveMode.MANUAL
        elif inp.selector in ("P", "N"):
            out.drive_mode = DriveMode.PARK_NEUTRAL
        else:
            out.drive_mode = DriveMode.AUTO
        out.inputs_valid = inputs_ok
        out.fault_active = safe or self.deg is not NOMINAL
        out.dtc_count = self.supervisor.dtc_count()
        n_e = inp.engine_speed_rpm
        if self.phase in OPEN_PHASES and n_e > REV_LIMIT_START_RPM and self.torque_req[0] == 0:
            # No clutch carries the engine: a neutral rev limiter (air path) keeps it far from
            # the redline when the driver keeps the pedal down with the clutches open.
            frac = (REV_LIMIT_END_RPM - n_e) / (REV_LIMIT_END_RPM - REV_LIMIT_START_RPM)
            self.torque_req = (1, max(frac, 0.0) * REV_LIMIT_TORQUE_NM, False)
            out.torque_req_mode, out.torque_req_nm, out.torque_req_fast = self.torque_req
        if self.deg.brake_override and self.torque_req[0] == 0:
            self.torque_req = (1, BRAKE_OVERRIDE_NM, False)  # both pedals: brake wins
            out.torque_req_mode, out.torque_req_nm, out.torque_req_fast = self.torque_req
        out.cl1_torque_target_nm, out.cl2_torque_target_nm = self.torque_target
        # Estimator (Eq. 8.39–8.42) on measured roller positions, then adaptation.
        k = (
            self.maps[0].k_of_roller(inp.cl1_roller_mm),
            self.maps[1].k_of_roller(inp.cl2_roller_mm),
        )
        slip = (
            inp.engine_speed_rpm - inp.shaft1_speed_rpm,
            inp.engine_speed_rpm - inp.shaft2_speed_rpm,
        )
        gears = (inp.odd_gear_engaged, inp.even_gear_engaged)
        braking = inp.brake_switch or inp.brake_pct > 0.2
        if inputs_ok:
            est = self.estimator.update(
                t,
                inp.vehicle_speed_kph,
                inp.long_accel_mps2,
                inp.output_speed_rpm,
                (inp.shaft1_speed_rpm, inp.shaft2_speed_rpm),
                gears,
                k,
                (self.adapt.mu_hat(0), self.adapt.mu_hat(1)),
                slip,
                inp.engine_torque_nm,
                inp.engine_speed_rpm,
                braking,
            )
            # (learning only from the vehicle side, seed §8.5.3: braking, the estimate is the
            # engine-side balance, which carries the engine ECU's torque error into μ)
            trusted = est.case in ("single", "both_slipping") and not braking
            self.adapt.update(0, est.cl1_nm, k[0], slip[0], trusted and gears[0] != 0)
            self.adapt.update(1, est.cl2_nm, k[1], slip[1], trusted and gears[1] != 0)
            self.last_estimate = (est.cl1_nm, est.cl2_nm)
        out.cl1_torque_est_nm, out.cl2_torque_est_nm = self.last_estimate
        self.thermal.update(
            dt, self.last_estimate, (slip[0] * RAD_S_PER_RPM, slip[1] * RAD_S_PER_RPM)
        )
        out.cl1_temp_est_c, out.cl2_temp_est_c = self.thermal.temp_c
        out.clutch_temp_warning = (
            max(self.thermal.temp_c) > self.cal.thermal.warn_c or self.deg.thermal_warning
        )
        out.mu_correction = (self.adapt.correction[0], self.adapt.correction[1])
        return out
