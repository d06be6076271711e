"""A cyclic executive on the wall clock: one callback every ``period_s``, no drift.

Deadlines are absolute (``t0 + k·period`` on ``time.monotonic``), so a late wake-up never
shifts the cycles after it. When a cycle finishes after the *next* deadline, the deadlines
already passed are skipped (not run late, one after another) and counted as overruns. Cycle
0 is the start-up cycle: its compute time is reported on its own (``first_cycle_ms``) and the
deadlines it runs past are skipped but not counted (first calls and cold pages, not the
steady state the overrun count is about).

Per cycle it records the wake-up lateness (actual wake time − deadline) and the compute
time (callback duration) in preallocated arrays (a ring of ``capacity`` samples; no
allocation in the loop), and keeps totals for the whole run. The clock is read twice a cycle
(after waking, after the callback; the second read is also the "now" of the next sleep) —
in User-Mode Linux every clock read is a system call (DESIGN.md §5).

Garbage collection: at start-up ``gc.collect()`` then ``gc.freeze()`` moves everything alive
into a permanent generation, and the collector is disabled for the run; young generations
are collected only in slack time (when more than half the period is left before the next
deadline), at most every ``gc_interval_s`` (generation 0; generation 1 every tenth time).
Optional ``SCHED_FIFO`` priority (``rt_priority``) when the process is permitted to have it
(root or an rtprio limit); otherwise a one-line warning and normal scheduling.
"""

from __future__ import annotations

import gc
import math
import os
import sys
import threading
import time
from array import array
from collections.abc import Callable

# gc.disable()/enable() are process-wide; two executives in two threads (TCU and plant)
# must not re-enable the collector under each other's feet.
_gc_lock = threading.Lock()
_gc_users = 0


def _gc_acquire() -> None:
    global _gc_users
    with _gc_lock:
        if _gc_users == 0:
            gc.collect()
            gc.freeze()
            gc.disable()
        _gc_users += 1


def _gc_release() -> None:
    global _gc_users
    with _gc_lock:
        _gc_users -= 1
        if _gc_users == 0:
            gc.unfreeze()
            gc.enable()


def percentile(sorted_values, p: float) -> float:
    """Nearest-rank percentile (p in 0..100) of an already sorted sequence; nan if empty."""
    n = len(sorted_values)
    if n == 0:
        return math.nan
    k = max(0, min(n - 1, math.ceil(p / 100.0 * n) - 1))
    return sorted_values[k]


MAX_LATE_EVENTS = 1000


class CycleStats:
    """Timing of a cyclic run: ring buffers of lateness and compute time, plus totals."""

    def __init__(self, period_s: float, capacity: int = 1 << 16):
        self.period_s = period_s
        self.capacity = capacity
        self.lateness = array("d", bytes(8 * capacity))  # seconds
        self.compute = array("d", bytes(8 * capacity))  # seconds
        self.n = 0  # samples written (the ring holds the last min(n, capacity))
        self.cycles = 0
        self.overruns = 0  # deadlines skipped because a cycle ended after them
        self.max_lateness = 0.0
        self.max_compute = 0.0
        self.gc_runs = 0
        self.gc_max_s = 0.0
        # I/O counters, filled in by the node's bus reader/writer (FrameIO).
        self.recv_calls = 0
        self.send_calls = 0
        self.frames_rx = 0
        self.frames_tx = 0
        self.tx_errors = 0
        self.clock_reads = 0
        self.sleeps = 0
        self.wall_s = 0.0
        self.rt_policy = "SCHED_OTHER"
        # Late cycles (woken later than the executive's late threshold, or overrun):
        # monotonic deadline, lateness, compute time (s) and the deadlines skipped; the first
        # MAX_LATE_EVENTS only. Other processes' events on the same clock can be matched.
        self.late_events: list[tuple[float, float, float, int]] = []
        self.t0 = math.nan  # monotonic time of cycle 0's deadline, set by the executive
        # Cycle 0, the start-up cycle (module docstring): its compute time, and the
        # deadlines it ran past (skipped, not counted as overruns).
        self.first_cycle_s = 0.0
        self.startup_skipped = 0

    def record(self, lateness: float, compute: float) -> None:
        i = self.n % self.capacity
        self.lateness[i] = lateness
        self.compute[i] = compute
        self.n += 1
        self.cycles += 1
        if lateness > self.max_lateness:
            self.max_lateness = lateness
        if compute > self.max_compute:
            self.max_compute = compute

    def note_late(self, deadline: float, lateness: float, compute: float, skipped: int) -> None:
        if len(self.late_events) < MAX_LATE_EVENTS:
            self.late_events.append((deadline, lateness, compute, skipped))

    def _recent(self, buf: array, last: int | None) -> list[float]:
        n = min(self.n, self.capacity)
        if last is not None:
            n = min(n, last)
        end = self.n % self.capacity
        if n <= end:
            return list(buf[end - n : end])
        return list(buf[self.capacity - (n - end) :]) + list(buf[:end])

    def percentiles_ms(self, which: str, ps=(50, 99), last: int | None = None) -> dict:
        vals = sorted(self._recent(self.lateness if which == "lateness" else self.compute, last))
        return {p: percentile(vals, p) * 1000.0 for p in ps}

    def timing_signals(self, last: int = 1000) -> dict[str, float]:
        """The TCU_TIMING values (over the last ``last`` cycles): what output_signals wants."""
        lat = self.percentiles_ms("lateness", (99,), last)[99]
        comp = self.percentiles_ms("compute", (99,), last)[99]
        return {
            "overruns": min(self.overruns, 4095),
            "lateness_p99_ms": 0.0 if math.isnan(lat) else min(lat, 40.95),
            "compute_p99_ms": 0.0 if math.isnan(comp) else min(comp, 40.95),
        }

    def summary(self) -> dict:
        lat = self.percentiles_ms("lateness", (50, 99))
        comp = self.percentiles_ms("compute", (50, 99))
        c = max(self.cycles, 1)
        return {
            "period_ms": self.period_s * 1000.0,
            "cycles": self.cycles,
            "overruns": self.overruns,
            "lateness_p50_ms": lat[50],
            "lateness_p99_ms": lat[99],
            "lateness_max_ms": self.max_lateness * 1000.0,
            "compute_p50_ms": comp[50],
            "compute_p99_ms": comp[99],
            "compute_max_ms": self.max_compute * 1000.0,
            "recv_calls_per_cycle": self.recv_calls / c,
            "send_calls_per_cycle": self.send_calls / c,
            "clock_reads_per_cycle": self.clock_reads / c,
            "sleeps_per_cycle": self.sleeps / c,
            "frames_rx": self.frames_rx,
            "frames_tx": self.frames_tx,
            "tx_errors": self.tx_errors,
            "gc_runs": self.gc_runs,
            "gc_max_ms": self.gc_max_s * 1000.0,
            "wall_s": self.wall_s,
            "sched": self.rt_policy,
            "samples": min(self.n, self.capacity),
            "first_cycle_ms": self.first_cycle_s * 1000.0,
            "startup_skipped": self.startup_skipped,
            "t0_monotonic": self.t0,
            "late_events": [list(e) for e in self.late_events],
        }

    def format(self, name: str = "") -> str:
        s = self.summary()
        head = f"{name}: " if name else ""
        return (
            f"{head}{s['cycles']} cycles of {s['period_ms']:g} ms, {s['overruns']} overruns "
            f"(start-up cycle {s['first_cycle_ms']:.1f} ms, not counted); "
            f"lateness p50 {s['lateness_p50_ms']:.3f} p99 {s['lateness_p99_ms']:.3f} "
            f"max {s['lateness_max_ms']:.3f} ms; compute p50 {s['compute_p50_ms']:.3f} "
            f"p99 {s['compute_p99_ms']:.3f} max {s['compute_max_ms']:.3f} ms; "
            f"bus calls/cycle recv {s['recv_calls_per_cycle']:.2f} "
            f"send {s['send_calls_per_cycle']:.2f}; "
            f"frames rx {s['frames_rx']} tx {s['frames_tx']} (tx errors {s['tx_errors']}); "
            f"gc {s['gc_runs']} runs max {s['gc_max_ms']:.3f} ms; {s['sched']}"
        )


def set_rt_priority(priority: int | None, warn=None) -> tuple[str, tuple | None]:
    """Ask for SCHED_FIFO at ``priority`` for the calling thread.

    Returns (policy name in effect, previous (policy, priority) to restore or None).
    """
    if not priority:
        return "SCHED_OTHER", None
    warn = warn or (lambda text: print(text, file=sys.stderr))
    if not hasattr(os, "sched_setscheduler"):
        warn("realtime: SCHED_FIFO not available on this platform; normal scheduling")
        return "SCHED_OTHER", None
    try:
        prev = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        prio = max(lo, min(hi, int(priority)))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        return f"SCHED_FIFO {prio}", prev
    except OSError as exc:
        warn(
            f"realtime: cannot set SCHED_FIFO priority {priority} ({exc.strerror or exc}; "
            "needs root, CAP_SYS_NICE or an rtprio limit): normal scheduling"
        )
        return "SCHED_OTHER", None


def _restore_priority(prev: tuple | None) -> None:
    if prev is None:
        return
    try:
        os.sched_setscheduler(0, prev[0], os.sched_param(prev[1]))
    except OSError:
        pass


class CyclicExecutive:
    """Calls ``cycle(t)`` every ``period_s`` of wall-clock time, ``t = k·period`` (s).

    ``t`` is the nominal (deadline) time of the cycle since the start: consecutive values
    differ by exactly the period, or by a multiple of it after skipped (overrun) cycles.
    ``stop()`` may be called from any thread or a signal handler; the loop ends after the
    current cycle.
    """

    def __init__(
        self,
        period_s: float,
        cycle: Callable[[float], None],
        *,
        rt_priority: int | None = None,
        stats_capacity: int = 1 << 16,
        late_threshold_s: float | None = None,
        gc_interval_s: float = 1.0,
        manage_gc: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        warn: Callable[[str], None] | None = None,
    ):
        if period_s <= 0:
            raise ValueError("period must be > 0")
        self.period_s = period_s
        self.cycle = cycle
        self.rt_priority = rt_priority
        self.stats = CycleStats(period_s, stats_capacity)
        # a wake-up this late is kept as a late event (default: half a period)
        self.late_threshold_s = 0.5 * period_s if late_threshold_s is None else late_threshold_s
        self.gc_every = max(1, round(gc_interval_s / period_s))
        self.manage_gc = manage_gc
        self.clock = clock
        self.sleep = sleep
        self.warn = warn
        self._stop = False
        self.t0: float | None = None  # monotonic time of cycle 0's deadline
        self.k = 0

    def stop(self) -> None:
        self._stop = True

    @property
    def stopping(self) -> bool:
        return self._stop

    def elapsed(self) -> float:
        return 0.0 if self.t0 is None else self.clock() - self.t0

    def run(self, duration_s: float | None = None, start_at: float | None = None) -> CycleStats:
        """Run until ``stop()`` or until the nominal time reaches ``duration_s``."""
        period = self.period_s
        st = self.stats
        clock, sleep, cycle, record = self.clock, self.sleep, self.cycle, st.record
        policy, prev_prio = set_rt_priority(self.rt_priority, self.warn)
        st.rt_policy = policy
        if self.manage_gc:
            _gc_acquire()
        gc_every = self.gc_every
        since_gc = 0
        late_threshold = self.late_threshold_s
        n_end = math.inf if duration_s is None else max(1, math.ceil(duration_s / period - 1e-9))
        try:
            now = clock()
            t0 = self.t0 = st.t0 = now if start_at is None else start_at
            k = 0
            clock_reads = 1
            sleeps = 0
            while not self._stop and k < n_end:
                deadline = t0 + k * period
                if now < deadline:
                    sleep(deadline - now)
                    sleeps += 1
                    now = clock()
                    clock_reads += 1
                self.k = k
                cycle(k * period)
                end = clock()
                clock_reads += 1
                if k:
                    record(now - deadline, end - now)
                else:  # the start-up cycle: first calls, cold caches and page faults
                    st.first_cycle_s = end - now
                    st.cycles += 1
                k += 1
                next_deadline = t0 + k * period
                if end > next_deadline:
                    # Deadlines already behind us are skipped, not run late in a burst.
                    k_next = int((end - t0) / period) + 1
                    if k == 1:
                        st.startup_skipped = k_next - k
                    else:
                        st.overruns += k_next - k
                        st.note_late(deadline, now - deadline, end - now, k_next - k)
                    k = k_next
                else:
                    if now - deadline > late_threshold:
                        st.note_late(deadline, now - deadline, end - now, 0)
                    since_gc += 1
                    if (
                        self.manage_gc
                        and since_gc >= gc_every
                        and next_deadline - end > 0.5 * period
                    ):
                        since_gc = 0
                        # Young objects every time, the middle generation every 10th time;
                        # the start-up heap is frozen and never scanned.
                        gc.collect(1 if st.gc_runs % 10 == 9 else 0)
                        g_end = clock()
                        clock_reads += 1
                        st.gc_runs += 1
                        st.gc_max_s = max(st.gc_max_s, g_end - end)
                        end = g_end
                now = end
            st.wall_s = now - t0
            st.clock_reads += clock_reads
            st.sleeps += sleeps
        finally:
            if self.manage_gc:
                _gc_release()
            _restore_priority(prev_prio)
        return st
