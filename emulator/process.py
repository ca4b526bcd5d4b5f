"""The emulator process: the plant paced in wall-clock time (or lockstep) behind Zenoh.

Real time: the plant steps on an absolute dt grid; each step it publishes a measurement frame
(every ``publish_every`` steps), applies the newest valid control (zero-order hold; a plant
that steps at the controller's own period first waits up to ``answer_window`` for the control
answering this very measurement), and steps. Overrun policy: a late step is counted; the loop
runs the next steps without sleeping to catch up, as long as it is at most ``max_catchup``
steps behind; further behind, the grid is re-anchored to now, the steps skipped in wall time
are counted, and an event is published (plant time then lags wall time by the skipped steps).
Watchdog: with no valid control for ``watchdog_periods`` controller periods (armed by the
first control) the add-on input returns to 0 (PI alone), an event is published, and control
resumes with the next valid frame.

Lockstep: at every controller sample the emulator publishes the measurement and waits for the
control that answers it; the trajectory equals the batch run's bit for bit.
"""

import queue
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from bridge.clock import PacingClock, prepare_loop, realtime_setup
from bridge.delay import DelayLine
from bridge.runtime import (
    NewestFrame,
    PeerMissingError,
    PeerWatch,
    ProgressWriter,
    StopFlag,
    guarded,
    wait_for,
)
from bridge.session import SessionOptions, realtime_publisher
from bridge.stats import MissCounter, OutputError, Series, format_table, write_json
from bridge.telemetry import Telemetry
from bridge.wire import (
    EVENT_NAMES,
    EVENT_OVERRUN_REANCHOR,
    EVENT_SCENARIO,
    EVENT_START,
    EVENT_STOP,
    EVENT_WATCHDOG_CLEAR,
    EVENT_WATCHDOG_TRIP,
    FLAG_SAMPLE,
    KIND_CTRL,
    LAYOUT_SISO,
    LAYOUT_TWO_AREA,
    Frame,
    FrameDecoder,
    Keys,
    encode_event,
    encode_meas,
)
from emulator import dynamics as dyn
from emulator.scenarios import load_scenario, with_ambient
from emulator.siso_rig import SisoRig
from emulator.two_area import TwoAreaPlant, plant_setting

STOP_REPEATS = 3
"""How many times the stop event goes out (a lost one made the controller wait for a restart:
seen once in nine runs at 1 % loss over UDP)."""
CONTROLLER_TS = 0.02
"""The add-on's sample time: the watchdog and lockstep count in these periods."""
_PUBLISHED_KEEP = 4096
ANSWER_WINDOW_SISO_S = 0.005
"""Default wait for the answer, for a plant that steps at the controller's rate."""
WRITE_SLACK_S = 0.0006
"""A slice of the recording or stats writes (at most 0.5 ms) starts only with this much of
the step left."""


@dataclass
class EmulatorOptions:
    scenario: str
    out: Path
    prefix: str
    run_id: str
    session: SessionOptions
    duration: float = 20.0
    dt: float = 1e-3
    mode: str = "realtime"
    publish_every: int = 1
    watchdog_periods: int = 3
    max_catchup: int = 5
    record_every: int = 10
    wait_peer_s: float = 20.0
    seed: int = 1
    priority: int | None = None
    cpu: int | None = None
    lock_memory: bool = False
    setting: str = "pi+st"
    ambient: bool = False
    """Switch ambient excitation on (the scenario's own settings, or the defaults)."""
    ambient_seed: int | None = None
    answer_window: float | None = None
    warnings: list = field(default_factory=list)
    viewer: str | None = None
    """Also stream the recording to a live Rerun viewer at this gRPC URL."""
    delay_s: float = 0.0
    """Added transport delay of each control (plant seconds; bridge.delay)."""
    jitter_s: float = 0.0
    delay_seed: int = 1
    meas_delay_s: float = 0.0
    """Added transport delay of each published measurement (plant seconds)."""
    meas_jitter_s: float = 0.0


def build_plant(options: EmulatorOptions):
    """(plant, layout, steps) for the scenario: ``siso`` or a two-area scenario."""
    if options.scenario == "siso":
        n = round(options.duration / CONTROLLER_TS)
        return SisoRig(n, seed=options.seed), LAYOUT_SISO, n
    scenario = load_scenario(options.scenario)
    if options.ambient or options.ambient_seed is not None:
        scenario = with_ambient(scenario, options.ambient_seed)
    plant = TwoAreaPlant(scenario.condition, plant_setting(options.setting), options.dt,
                         events=scenario.events, ambient=scenario.ambient)
    return plant, LAYOUT_TWO_AREA, round(options.duration / options.dt)


class Emulator:
    def __init__(self, options: EmulatorOptions) -> None:
        self.o = options
        self.plant, self.layout, self.n_steps = build_plant(options)
        self.every = max(1, round(CONTROLLER_TS / self.plant.dt))
        self.delay = DelayLine.of_seconds(options.delay_s, options.jitter_s, self.plant.dt,
                                          options.delay_seed)
        self.meas_delay = DelayLine.of_seconds(options.meas_delay_s, options.meas_jitter_s,
                                               self.plant.dt, options.delay_seed + 1)
        self._first_values: tuple | None = None
        self.keys = Keys(options.prefix)
        self.stop = StopFlag()
        capacity = self.n_steps + 16
        self.jitter = Series(capacity)
        self.compute = Series(capacity)
        self.latency = Series(capacity)
        self.control_age = Series(capacity)
        self.deadline = MissCounter()
        self.published: dict[int, int] = {}
        self.meas_seq = 0
        self.event_seq = 0
        self.skipped_steps = 0
        self.reanchors = 0
        self.stale_periods = 0
        self.watchdog_trips = 0
        self.controller_appearances = 0
        self.started_ns = 0
        self.controls_applied = 0
        self.steps_done = 0
        self.trajectory = np.full((self.n_steps, len(self.plant.measurement()) + 2), np.nan)

    # --- wire -------------------------------------------------------------------------
    def _check_control(self, frame: Frame) -> str | None:
        return None if frame.answers in self.published else "unknown_answer"

    def _publish_meas(self, sample: bool, k: int) -> int:
        measured = self.plant.measurement()
        values = (*self.plant.controller_inputs(measured), *measured)
        if self._first_values is None:
            self._first_values = values
        self.meas_delay.push(k, values)
        values = self.meas_delay.held(k, self._first_values)
        seq = self.meas_seq
        now = time.monotonic_ns()
        # known before it is sent: the answer can arrive (on Zenoh's thread) before put()
        # returns here, and was then rejected as answering nothing (lockstep stalled on it)
        self.published[seq] = now
        self.published.pop(seq - _PUBLISHED_KEEP, None)
        self.meas_pub.put(encode_meas(seq, self.plant.time, now, values, self.layout,
                                      FLAG_SAMPLE if sample else 0))
        self.meas_seq += 1
        return seq

    def _event(self, code: int, value: float = 0.0) -> None:
        """Publish an event and note it in the recording (and so in the viewer's log)."""
        now = time.monotonic_ns()
        self.event_pub.put(encode_event(self.event_seq, self.plant.time, now, code, value))
        self.event_seq += 1
        self._note(f"{EVENT_NAMES[code]}" + (f" ({value:g})" if value else ""), now)

    def _publish_stop(self, repeats: int = STOP_REPEATS) -> None:
        """The stop event (again): on a lossy link the one frame that ends the controller's
        run is sent a few times (the controller takes the first; the rest are duplicates)."""
        for _ in range(repeats):
            self.event_pub.put(encode_event(self.event_seq, self.plant.time,
                                            time.monotonic_ns(), EVENT_STOP, 0.0))
            self.event_seq += 1

    def _note(self, text: str, now_ns: int) -> None:
        wall_s = (now_ns - self.started_ns) / 1e9 if self.started_ns else 0.0
        self.telemetry.note("events/emulator", self.plant.time, wall_s, text)

    # --- run --------------------------------------------------------------------------
    def run(self) -> int:
        o = self.o
        o.out.mkdir(parents=True, exist_ok=True)
        self.telemetry = Telemetry(o.out / "emulator.rrd", o.run_id, viewer=o.viewer, names={
            "plant/output": self._output_names(), "plant/m_se": ["m_se", "u applied"],
            "plant/voltages": ["V7", "V_dc"],
            "timing/emulator": ["wake jitter", "step compute", "loop latency"]})
        self.writer = ProgressWriter(self.telemetry, self._write_stats)
        self.decoder = FrameDecoder(KIND_CTRL)
        # mlockall first (it takes seconds), SCHED_FIFO and pinning just before the loop:
        # Zenoh's threads, started in between, keep the normal policy and every CPU
        o.warnings += realtime_setup(None, None, o.lock_memory)
        return guarded("emulator", o.session, self._session, self.finish)

    def _session(self, session: zenoh.Session) -> None:
        o = self.o
        lockstep = self.o.mode == "lockstep"
        self.meas_pub = realtime_publisher(session, self.keys.meas, lossless=lockstep)
        self.event_pub = realtime_publisher(session, self.keys.event, lossless=lockstep)
        others = PeerWatch(session, self.keys.alive("emulator"))
        if others.present.wait(0.3):
            raise ValueError(f"another emulator is already running on prefix {o.prefix}")
        token = session.liveliness().declare_token(self.keys.alive("emulator"))
        controls = NewestFrame(session, self.keys.ctrl, self.decoder,
                               keep_all=o.mode == "lockstep", check=self._check_control)
        # a new controller process starts its sequence at 0 again
        controller = PeerWatch(session, self.keys.alive("controller"),
                               on_appear=self.decoder.restart)
        print(f"emulator: {o.scenario}, {o.mode}, dt {self.plant.dt * 1e3:g} ms, "
              f"{o.duration:g} s; waiting for the controller on {o.prefix}", flush=True)
        wait_for(controller.present, o.wait_peer_s, "controller", self.stop)
        self._warm_up()
        o.warnings += realtime_setup(o.priority, o.cpu, False)
        for w in o.warnings:
            print(f"emulator: warning: {w}", flush=True)
        prepare_loop()
        self._event(EVENT_START)
        self.started_ns = time.monotonic_ns()
        try:
            if o.mode == "lockstep":
                self._run_lockstep(controls, controller)
            else:
                self._run_realtime(controls, controller)
        except OutputError:
            # the controller must see a stop, not a crash to wait out
            self._publish_stop()
            raise
        self._event(EVENT_STOP)
        self._publish_stop(repeats=STOP_REPEATS - 1)
        token.undeclare()
        controls.undeclare()

    def _output_names(self) -> list[str]:
        return ["y", "y_ref"] if self.layout == LAYOUT_SISO else ["P78 (MW)", "UPFC line P (MW)"]

    def _warm_up(self) -> None:
        self.plant.step()
        self.plant.controller_inputs()
        self.plant.reset()

    def _record(self, k: int, wall_s: float) -> None:
        row = self.trajectory[k]
        meas = self.plant.measurement()
        row[0] = self.plant.time
        row[1] = self.plant.u
        row[2:] = meas
        if k % self.o.record_every:
            return
        t = self.plant.time
        if self.layout == LAYOUT_SISO:
            self.telemetry.add("plant/output", t, wall_s, (meas[0], meas[1]))
            self.telemetry.add("plant/m_se", t, wall_s, (self.plant.u, self.plant.u))
        else:
            self.telemetry.add("plant/output", t, wall_s, (100 * meas[dyn.A_P78],
                                                           100 * meas[dyn.A_PLINE]))
            self.telemetry.add("plant/m_se", t, wall_s, (meas[dyn.A_MSE], meas[dyn.A_U]))
            self.telemetry.add("plant/voltages", t, wall_s, (meas[dyn.A_V7],
                                                             meas[dyn.N_ALG]))

    def _run_lockstep(self, controls: NewestFrame, controller: PeerWatch) -> None:
        events_seen = 0
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            if k % self.every == 0:
                seq = self._publish_meas(True, k)
                frame = self._answer_of(seq, controls, controller)
                self.delay.push(k, frame.u)
                self.controls_applied += 1
            if (u := self.delay.due(k)) is not None:
                self.plant.u = u
            self._record(k, (time.monotonic_ns() - self.started_ns) / 1e9)
            events_seen = self._scenario_events(events_seen)
            self.plant.step()
            self.steps_done += 1
            if self._each_second(k):
                self.writer.request()
                self.writer.write_all()

    def _answer_of(self, seq: int, controls: NewestFrame, controller: PeerWatch) -> Frame:
        """Lockstep: block until the control answering ``seq``; the controller vanishing,
        a stop signal or ``wait_peer_s`` of silence end the wait."""
        waited = 0.0
        while True:
            try:
                frame = controls.queue.get(timeout=0.1)
            except queue.Empty:
                waited += 0.1
                if self.stop.is_set():
                    raise KeyboardInterrupt from None
                if controller.gone.is_set() or waited >= self.o.wait_peer_s:
                    raise PeerMissingError(
                        f"no control answering measurement {seq} (lockstep): the controller "
                        f"{'vanished' if controller.gone.is_set() else 'is silent'}") from None
                continue
            if frame.answers == seq:
                return frame

    def _run_realtime(self, controls: NewestFrame, controller: PeerWatch) -> None:
        clock = PacingClock(self.plant.dt)
        clock.start()
        o = self.o
        applied_seq = -1
        last_control_ns = time.monotonic_ns()
        tripped = False
        watchdog_ns = o.watchdog_periods * CONTROLLER_TS * 1e9
        next_stale_check = self.every
        window_ns = round(self._answer_window() * 1e9)
        fresh_in_period = False
        events_seen = 0
        latency_us = 0.0  # of the control applied last (the telemetry holds it between them)
        write_slack_ns = round(WRITE_SLACK_S * 1e9)
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            late_ns = clock.wait()
            now = time.monotonic_ns()
            self.jitter.add(late_ns / 1e3)
            sample = k % self.every == 0
            published = (self._publish_meas(sample, k) if sample or k % o.publish_every == 0
                         else -1)
            waited_ns = 0
            if window_ns and sample:
                waiting = time.monotonic_ns()
                controls.wait_until(lambda seq=published: controls.newest is not None
                                    and controls.newest.answers >= seq,
                                    # from now when catching up after a stall: a late
                                    # step still waits for its answer instead of running
                                    # on the held control
                                    max(clock.deadline_ns(), now) + window_ns)
                waited_ns = time.monotonic_ns() - waiting
            frame = controls.newest
            applying = time.monotonic_ns()
            if frame is not None and frame.seq != applied_seq:
                applied_seq = frame.seq
                last_control_ns = applying
                fresh_in_period = True
                latency_us = (applying - self.published.get(frame.answers, applying)) / 1e3
                self.latency.add(latency_us)
                self.control_age.add((applying - frame.send_ns) / 1e3)
                if tripped:
                    tripped = False
                    self._event(EVENT_WATCHDOG_CLEAR)
                self.delay.push(k, frame.u)
                self.controls_applied += 1
            elif applied_seq >= 0 and not tripped and applying - last_control_ns > watchdog_ns:
                tripped = True
                self.watchdog_trips += 1
                self.plant.u = 0.0
                self.delay.clear()
                self._event(EVENT_WATCHDOG_TRIP)
            if not tripped and (u := self.delay.due(k)) is not None:
                self.plant.u = u
            if k >= next_stale_check:
                if controller.appearances != self.controller_appearances:
                    self.controller_appearances = controller.appearances
                    if self.controller_appearances > 1:
                        self._note(f"controller #{self.controller_appearances} joined", applying)
                self.stale_periods += not fresh_in_period
                fresh_in_period = False
                next_stale_check += self.every
            self._record(k, (now - self.started_ns) / 1e9)
            events_seen = self._scenario_events(events_seen)
            self.plant.step()
            self.steps_done += 1
            done = time.monotonic_ns()
            compute_us = (done - now - waited_ns) / 1e3  # the step's own work
            self.compute.add(compute_us)
            if k % o.record_every == 0:
                self.telemetry.add("timing/emulator", self.plant.time,
                                   (now - self.started_ns) / 1e9,
                                   (late_ns / 1e3, compute_us, latency_us))
            next_deadline = clock.deadline_ns(clock.k + 1)
            overrun = done > next_deadline
            self.deadline.add(overrun)
            if overrun:
                behind = (done - next_deadline) // round(self.plant.dt * 1e9)
                if behind > o.max_catchup:
                    clock.reanchor(int(behind))
                    self.skipped_steps += int(behind)
                    self.reanchors += 1
                    self._event(EVENT_OVERRUN_REANCHOR, float(behind))
            if self._each_second(k):
                self.writer.request()
            # the writes go in slices, in the second half of a controller period (clear of
            # the sample and its answer) and only where the step leaves room for one
            if (self.writer.pending and k % self.every >= self.every // 2
                    and clock.deadline_ns(clock.k + 1) - time.monotonic_ns() > write_slack_ns):
                self.writer.write_one()

    def _answer_window(self) -> float:
        """How long a sample step may wait for the control that answers its measurement.

        A plant stepping at the controller's own period (the SISO plant) would otherwise apply
        every control a whole sample late. A faster plant does not wait: it applies a control
        at the first step boundary after its arrival, a computational delay below one dt.
        Measured at dt = 1 ms (20 s of I-A): waiting up to 0.5 ms, loop latency p50 0.50 ms
        but p99 2.0 ms (a late answer was applied a step later after all) and the waits ran
        sample steps past their deadline; not waiting, p50 1.06 ms, p99 1.21 ms, no overrun
        at a sample step."""
        if self.o.answer_window is not None:
            return self.o.answer_window
        return ANSWER_WINDOW_SISO_S if self.every == 1 else 0.0

    def _scenario_events(self, seen: int) -> int:
        events = getattr(self.plant, "events", ())
        while seen < len(events) and events[seen].start_s <= self.plant.time + 1e-12:
            self._event(EVENT_SCENARIO, events[seen].start_s)
            seen += 1
        return seen

    def _each_second(self, k: int) -> bool:
        return k % max(1, round(1.0 / self.plant.dt)) == 0  # once per plant second

    def _write_stats(self) -> None:
        # counters only: percentiles of the whole run cost milliseconds, fine once at the end
        write_json(self.o.out / "emulator-stats.json", self.summary(timing=False))

    def summary(self, timing: bool = True) -> dict:
        """The stats file's content; ``timing=False`` (the in-run updates) skips percentiles."""
        o = self.o
        return {
            "role": "emulator", "run_id": o.run_id, "scenario": o.scenario, "mode": o.mode,
            "dt_s": self.plant.dt, "steps_planned": self.n_steps, "steps": self.steps_done,
            "plant_time_s": self.plant.time, "controls_applied": self.controls_applied,
            "measurements_published": self.meas_seq,
            "deadline": self.deadline.summary(),
            "overrun_policy": {"max_catchup_steps": o.max_catchup, "reanchors": self.reanchors,
                               "steps_skipped": self.skipped_steps},
            "watchdog": {"periods": o.watchdog_periods, "trips": self.watchdog_trips},
            "control_delay": {"delay_s": o.delay_s, "jitter_s": o.jitter_s},
            "measurement_delay": {"delay_s": o.meas_delay_s, "jitter_s": o.meas_jitter_s},
            "controller_appearances": self.controller_appearances,
            "timing": {"wake_jitter": self.jitter.summary(), "compute": self.compute.summary(),
                       "loop_latency": self.latency.summary(),
                       "control_age": self.control_age.summary()} if timing else {},
            "frames": {**self.decoder.counters(), "stale": self.stale_periods},
            "stopped_by": self.stop.signal_name or "end",
            "realtime_warnings": o.warnings,
        }

    def finish(self) -> None:
        """Stats, trajectory and recording: always, whatever stopped the run."""
        o = self.o
        summary = self.summary()
        try:
            write_json(o.out / "emulator-stats.json", summary)
            try:
                np.save(o.out / "emulator-trajectory.npy", self.trajectory[: self.steps_done])
            except OSError as exc:
                raise OutputError(f"cannot write the trajectory: {exc.strerror}") from exc
        finally:
            self.telemetry.close()
        print(format_table({"emulator": summary}), flush=True)
