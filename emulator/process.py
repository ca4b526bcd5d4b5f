"""The emulator process: the plant paced in wall-clock time (or lockstep) behind Zenoh.

Real time: the plant steps on an absolute dt grid; each step it publishes a measurement frame
(every ``publish_every`` steps), applies the newest valid control (zero-order hold), and steps.
Overrun policy: a late step is counted; the loop runs the next steps without sleeping to catch
up, as long as at most ``max_catchup`` steps are due; with more due, the grid moves on to its
first instant after now (its phase kept), the steps skipped in wall time are counted, and an
event is published (plant time then lags wall time by the skipped steps).
A plant that steps at the controller's own period (the SISO plant, a discrete plant at Ts)
holds under host stalls by waiting: each sample step waits for the control answering its own
measurement, up to ``answer_window`` (the watchdog's timeout by default), and never catches
up: a step that waited past the next deadline re-anchors the grid (``max_catchup`` 0), so the
next sample again leaves the controller a whole period. A step on a stale control instead delays
the loop by a sample, which the pole-shift design does not know of: under a CPU hog on each
core, with a 5 ms window, 3 of 3 10-s runs diverged (|y| 1e24-1e26).
Watchdog: with no valid control for ``watchdog_periods`` controller periods (armed by the
first control) the add-on input returns to 0 (PI alone), an event is published, and control
resumes with the next valid frame. A control the emulated loss (``--loss``) drops is no valid
control: as many lost in a row trip it (at 1 % loss and 3 periods, once in 1e6 samples).

Lockstep: at every controller sample the emulator publishes the measurement and waits for the
control that answers it; the trajectory equals the batch run's bit for bit, with the added
delays and losses too. It has no watchdog (the loop waits for each answer): a lost control
leaves the plant on its previous one, a lost measurement publishes the last one that arrived
again, under the sample's own sequence number (the controller answers it, the handshake goes
on), as batch's closed loop holds both.

Ports (``emulator.ports``): the loop publishes each measurement on the Zenoh stream of record
and to every transport's sink (the C37.118 PMU, raw UDP: ``EmulatorOptions.transports``), and
takes its controls from one source: the one a transport brings back (UDP), else the Zenoh
control frames. The session, the tokens and the events stay on Zenoh whatever the transports.
"""

import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field

import numpy as np
import zenoh

from bridge.clock import PacingClock
from bridge.delay import DelayOptions
from bridge.entities import EMULATOR, legends
from bridge.run_folder import trajectory_columns, write_trajectory
from bridge.runtime import (
    PacedProcess,
    PeerMissingError,
    PeerWatch,
    ProcessOptions,
    StalePeriods,
    Watchdog,
    wait_for,
)
from bridge.settings import PLANT_WITH_ADDON
from bridge.stats import OutputError, Timings
from bridge.wire import (
    EVENT_NAMES,
    EVENT_OVERRUN_REANCHOR,
    EVENT_SCENARIO,
    EVENT_START,
    EVENT_STOP,
    EVENT_WATCHDOG_CLEAR,
    EVENT_WATCHDOG_TRIP,
    KIND_CTRL,
    LAYOUT_CASE,
    LAYOUT_SISO,
    LAYOUT_TWO_AREA,
    SAMPLE_TIME_S,
    Frame,
    FrameDecoder,
    steps_per_sample,
)
from emulator import dynamics as dyn
from emulator.case import KUNDUR_UPFC, load_case
from emulator.case_plant import CasePlant, load_case_scenario
from emulator.ports import (
    AnsweringSource,
    ControlSource,
    MeasurementSink,
    PortContext,
    Transport,
)
from emulator.ports.pmu import PmuOptions
from emulator.ports.udp import EmulatorUdpOptions
from emulator.ports.zenoh_link import Outbox, ZenohControls
from emulator.scenarios import load_scenario, with_ambient
from emulator.siso_rig import SisoRig
from emulator.two_area import TwoAreaPlant, plant_setting

STOP_REPEATS = 3
"""How many times the stop event goes out (a lost one made the controller wait for a restart:
seen once in nine runs at 1 % loss over UDP)."""
TWIN_QUERY_S = 10.0
"""Bound on the query for another emulator's liveliness token."""
WRITE_SLACK_S = 0.0006
"""A slice of the recording or stats writes (at most 0.5 ms) starts only with this much of
the step left."""
_WRITE_SLACK_NS = round(WRITE_SLACK_S * 1e9)
TIMING = ("wake_jitter", "compute", "loop_latency", "control_age")
"""The timing series, by their names in the stats file."""


@dataclass(kw_only=True)
class EmulatorOptions(ProcessOptions):
    scenario: str
    case: str | None = None
    """A shipped case or a case file (``emulator.case_plant``; None or ``kundur-upfc``: the
    Kundur plant with its UPFC)."""
    upfc: str | None = None
    """On a case: the branch the UPFC sits on (None: the case file's, if any)."""
    signal: str | None = None
    """On a case: the controller's input (``emulator.signals``; None: its default)."""
    duration: float = 20.0
    dt: float = 1e-3
    publish_every: int = 1
    watchdog_periods: int = 3
    max_catchup: int | None = None
    """Steps the real-time loop may run late to catch up (None: 5, or 0 for a plant that
    waits for its answers)."""
    record_every: int = 10
    seed: int = 1
    controller: str = PLANT_WITH_ADDON
    """The plant's UPFC control setting (the add-on's input comes over the wire)."""
    ambient: bool = False
    """Switch ambient excitation on (the scenario's own settings, or the defaults)."""
    ambient_seed: int | None = None
    answer_window: float | None = None
    """How long a sample step waits for its answer (None: the watchdog's timeout for a plant
    that steps at the controller's period, 0 for a faster one)."""
    delays: DelayOptions = field(default_factory=DelayOptions)
    c37118: PmuOptions = field(default_factory=PmuOptions)
    raw_udp: EmulatorUdpOptions = field(default_factory=EmulatorUdpOptions)

    def transports(self) -> tuple[Transport, ...]:
        """The optional transports, in the order their sinks publish and open."""
        return (self.c37118, self.raw_udp)


def build_plant(options: EmulatorOptions):
    """(plant, layout, steps) for the scenario: ``siso``, a two-area scenario, or a scenario
    on a case."""
    if options.case is not None and options.case != KUNDUR_UPFC:
        case = load_case(options.case)
        upfc = options.upfc or case.upfc_branch
        setting = plant_setting(options.controller)
        if not upfc and setting != PLANT_WITH_ADDON:
            raise ValueError(f"--controller {options.controller}: case {options.case} has no "
                             "UPFC to set (--upfc BRANCH puts one on a branch); the control "
                             "over the wire is held and recorded, no device acts on it")
        if options.ambient or options.ambient_seed is not None:
            raise ValueError(f"--ambient: case {options.case} has no ambient load model (the "
                             "Kundur plant's)")
        return (CasePlant(case, options.dt, load_case_scenario(options.scenario, case),
                          upfc=upfc, signal=options.signal, controls_on=setting != "none"),
                LAYOUT_CASE, round(options.duration / options.dt))
    if options.upfc or options.signal:
        raise ValueError("--upfc and --signal take --case CASE: the Kundur plant's UPFC is on "
                         "L7_8a and its add-on's input is P78")
    if options.scenario == "siso":
        n = round(options.duration / SAMPLE_TIME_S)
        return SisoRig(n, seed=options.seed), LAYOUT_SISO, n
    scenario = load_scenario(options.scenario)
    if options.ambient or options.ambient_seed is not None:
        scenario = with_ambient(scenario, options.ambient_seed)
    plant = TwoAreaPlant(scenario.condition, plant_setting(options.controller), options.dt,
                         events=scenario.events, ambient=scenario.ambient)
    return plant, LAYOUT_TWO_AREA, round(options.duration / options.dt)


class Overruns:
    """The overrun policy's count: a step that ends with more than ``max_catchup`` steps due
    re-anchors the grid to its first instant after the step's end, skipping the steps
    missed in wall time."""

    def __init__(self, max_catchup: int, dt: float) -> None:
        self.max_catchup = max_catchup
        self._step_ns = round(dt * 1e9)
        self.reanchors = 0
        self.skipped = 0

    def skip(self, done_ns: int, deadline_ns: int) -> int:
        """Steps to skip for a step done at ``done_ns``, after the next step's
        ``deadline_ns`` (0: catch up)."""
        due = (done_ns - deadline_ns) // self._step_ns + 1
        if due <= self.max_catchup:
            return 0
        self.reanchors += 1
        self.skipped += due
        return due


@dataclass(slots=True)
class _Pace:
    """What the real-time loop carries from step to step."""

    clock: PacingClock
    window_ns: int
    """How long a sample step waits for its answer (``_answer_window``)."""
    latency_us: float = 0.0
    """Of the control applied last (the telemetry holds it between controls)."""


@dataclass(slots=True)
class _Step:
    """One real-time step's instants (monotonic ns), handed from phase to phase."""

    k: int
    late_ns: int
    woke_ns: int
    sample: bool
    """A controller sample instant."""
    published: int = -1
    """The measurement published (its sequence), or -1."""
    waited_ns: int = 0
    applying_ns: int = 0


class Emulator(PacedProcess[EmulatorOptions]):
    role = EMULATOR

    def __init__(self, options: EmulatorOptions) -> None:
        self.plant, self.layout, self.n_steps = build_plant(options)
        super().__init__(options, Timings(self.n_steps + 16, TIMING))
        dt = self.plant.dt
        self.every = steps_per_sample(dt)
        self.delay, measurement_line = options.delays.lines(dt)
        self.outbox = Outbox(self.layout, measurement_line)
        self.decoder = FrameDecoder(KIND_CTRL)
        self.watchdog = Watchdog(options.watchdog_periods, SAMPLE_TIME_S)
        self.stale = StalePeriods(self.every)
        waits = self._answer_window() > 0
        self.overruns = Overruns(options.max_catchup if options.max_catchup is not None
                                 else 0 if waits else 5, dt)
        self.answered = 0
        """Sample steps whose answer came within the answer window."""
        self.unanswered = 0
        """Sample steps that waited the whole window and stepped without their answer (on the
        held control, or 0 once the watchdog tripped)."""
        self.controls_applied = 0
        """Controls handed to the control path (those it lost among them:
        ``self.delay.dropped``)."""
        self.controller_appearances = 0
        self.events_announced = 0
        """The plant's scenario events published so far."""
        self.steps_done = 0
        self.trajectory = np.full((self.n_steps, len(self.plant.measurement()) + 2), np.nan)
        self.ports, self.sinks, self.source = self._ports()
        self.answering = self.source if isinstance(self.source, AnsweringSource) else None
        """The source, when a sample step may wait for its answer (and lockstep run)."""

    def _ports(self) -> tuple[dict[str, MeasurementSink | None], list[MeasurementSink],
                              ControlSource]:
        """Each transport's sink by its stats key (None: off), the sinks on, and the control
        source: the first a sink brings back, else the Zenoh control frames."""
        o = self.options
        context = PortContext(self.plant, self.layout, self.every, o.mode, o.scenario,
                              o.run_id, o.duration, self.outbox, self.wall_s)
        ports = {transport.name: transport.make(context) for transport in o.transports()}
        sinks = [port for port in ports.values() if port is not None]
        brought = (source for sink in sinks if (source := sink.controls()) is not None)
        return ports, sinks, next(brought, None) or ZenohControls(self.decoder, self.outbox)

    def _legends(self) -> dict[str, list[str]]:
        names = legends(self.role, siso=self.layout == LAYOUT_SISO)
        if self.layout == LAYOUT_CASE:
            names["case/omega"] = list(self.plant.grid.units)
            names["case/signal"] = [self.plant.signal.text, "y (deviation)"]
            names["case/upfc"] = ["p_line", "m_se", "v_dc"]
        return names

    # --- wire -------------------------------------------------------------------------
    def _publish_meas(self, sample: bool, k: int) -> int:
        measured = self.plant.measurement()
        values = (*self.plant.controller_inputs(measured), *measured)
        seq = self.outbox.measurement(k, self.plant.time, values, sample)
        for sink in self.sinks:
            sink.publish(k, seq, sample, values, measured)
        return seq

    def _event(self, code: int, value: float = 0.0) -> None:
        """Publish an event and note it in the recording (the viewer's events view)."""
        now = self.outbox.event(self.plant.time, code, value)
        self._note(f"{EVENT_NAMES[code]}" + (f" ({value:g})" if value else ""), now)

    def _note(self, text: str, now_ns: int) -> None:
        self.telemetry.note("events/emulator", self.plant.time, self.wall_s(now_ns), text)

    # --- run --------------------------------------------------------------------------
    def _session(self, session: zenoh.Session) -> None:
        with ExitStack() as opened:
            for sink in self.sinks:
                sink.open()
                opened.callback(sink.close)
            self._serve(session)

    def _serve(self, session: zenoh.Session) -> None:
        o = self.options
        lockstep = o.mode == "lockstep"
        self.outbox.connect(session, self.keys, lossless=lockstep)
        self._refuse_a_twin(session)
        token = session.liveliness().declare_token(self.keys.alive("emulator"))
        self.source.listen(session, self.keys, lockstep)
        # a new controller process starts its sequence at 0 again
        controller = PeerWatch(session, self.keys.alive("controller"),
                               on_appear=self.decoder.restart)
        on = "" if o.case is None else f" on {o.case}"
        print(f"emulator: {o.scenario}{on}, {o.mode}, dt {self.plant.dt * 1e3:g} ms, "
              f"{o.duration:g} s; waiting for the controller on {o.prefix}", flush=True)
        if self.source.awaits_controller:
            wait_for(controller.present, o.wait_peer, "controller", self.stop)
        self._warm_up()
        self._go_realtime()
        self._run(self._run_lockstep if lockstep else self._run_realtime, controller)
        token.undeclare()
        self.source.unlisten()

    def _run(self, loop: Callable[[PeerWatch], None], controller: PeerWatch) -> None:
        """The paced ``loop`` between the start and the stop events."""
        self._event(EVENT_START)
        self.started_ns = time.monotonic_ns()
        for sink in self.sinks:
            sink.started()
        try:
            loop(controller)
        except OutputError:
            # the controller must see a stop, not a crash to wait out
            self.outbox.stops(self.plant.time, STOP_REPEATS)
            raise
        self._event(EVENT_STOP)
        self.outbox.stops(self.plant.time, STOP_REPEATS - 1)

    def _refuse_a_twin(self, session: zenoh.Session) -> None:
        """Another emulator's token on this prefix refuses the run. A liveliness query
        ends when every reachable node has answered (the timeout only bounds a silent one):
        waiting 0.3 s for a subscriber's history let a twin through on a busy host."""
        replies = session.liveliness().get(self.keys.alive("emulator"), timeout=TWIN_QUERY_S)
        if any(reply.ok is not None for reply in replies):
            raise ValueError(f"another emulator is already running on prefix "
                             f"{self.options.prefix}")

    def _warm_up(self) -> None:
        self.plant.step()
        self.plant.controller_inputs()
        self.plant.reset()

    # --- both loops: the control's hold, the plant's step -----------------------------------
    def _hold(self, k: int, u: float) -> bool:
        """A control applied at step ``k``: through its added delay to the plant; False: the
        control path lost it (the plant holds its previous one)."""
        self.controls_applied += 1
        return self.delay.push(k, u)

    def _apply_due(self, k: int) -> None:
        if not self.watchdog.tripped and (u := self.delay.due(k)) is not None:
            self.plant.u = u

    def _step(self, k: int, wall_s: float) -> None:
        self._record(k, wall_s)
        self._scenario_events()
        self.plant.step()
        self.steps_done += 1

    def _record(self, k: int, wall_s: float) -> None:
        row = self.trajectory[k]
        meas = self.plant.measurement()
        row[0] = self.plant.time
        row[1] = self.plant.u
        row[2:] = meas
        if k % self.options.record_every:
            return
        t = self.plant.time
        if self.layout == LAYOUT_SISO:
            self.telemetry.add("plant/output", t, wall_s, (meas[0], meas[1]))
            self.telemetry.add("plant/m_se", t, wall_s, (self.plant.u, self.plant.u))
        elif self.layout == LAYOUT_CASE:
            n = len(self.plant.grid.units)
            self.telemetry.add("case/omega", t, wall_s, tuple(meas[1:n + 1]))
            self.telemetry.add("case/coi", t, wall_s, (meas[0], self.plant.u))
            if meas.size > n + 1:
                self.telemetry.add("case/signal", t, wall_s,
                                   (meas[n + 1], meas[n + 1] - self.plant.operating_value))
            if self.plant.grid.has_upfc:
                self.telemetry.add("case/upfc", t, wall_s, tuple(meas[n + 2:n + 5]))
        else:
            self.telemetry.add("plant/output", t, wall_s, (100 * meas[dyn.A_P78],
                                                           100 * meas[dyn.A_PLINE]))
            self.telemetry.add("plant/m_se", t, wall_s, (meas[dyn.A_MSE], meas[dyn.A_U]))
            self.telemetry.add("plant/voltages", t, wall_s, (meas[dyn.A_V7],
                                                             meas[dyn.N_ALG]))
            self.telemetry.add("plant/speeds", t, wall_s, tuple(meas[dyn.N_ALG + 1:]))

    def _scenario_events(self) -> None:
        events = getattr(self.plant, "events", ())
        while (self.events_announced < len(events)
               and events[self.events_announced].start_s <= self.plant.time + 1e-12):
            self._event(EVENT_SCENARIO, events[self.events_announced].start_s)
            self.events_announced += 1

    def _each_second(self, k: int) -> bool:
        return k % max(1, round(1.0 / self.plant.dt)) == 0  # once per plant second

    # --- lockstep -----------------------------------------------------------------------
    def _run_lockstep(self, controller: PeerWatch) -> None:
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            if k % self.every == 0:
                seq = self._publish_meas(True, k)
                self._hold(k, self._answer_of(seq, controller).u)
            self._apply_due(k)
            self._step(k, self.wall_s(time.monotonic_ns()))
            if self._each_second(k):
                self.writer.request()
                self.writer.write_all()

    def _answer_of(self, seq: int, controller: PeerWatch) -> Frame:
        """Lockstep: block until the control answering ``seq``; the controller vanishing,
        a stop signal or ``wait_peer`` of silence end the wait."""
        assert self.answering is not None, "a source without answers refuses lockstep"
        waited = 0.0
        while True:
            frame = self.answering.next(0.1)
            if frame is None:
                waited += 0.1
                if self.stop.is_set():
                    raise KeyboardInterrupt
                if controller.gone.is_set() or waited >= self.options.wait_peer:
                    raise PeerMissingError(
                        f"no control answering measurement {seq} (lockstep): the controller "
                        f"{'vanished' if controller.gone.is_set() else 'is silent'}")
                continue
            if frame.answers == seq:
                return frame

    # --- real time: wait -> publish -> answer -> apply -> step -> account ------------------
    def _run_realtime(self, controller: PeerWatch) -> None:
        pace = _Pace(PacingClock(self.plant.dt), round(self._answer_window() * 1e9))
        pace.clock.start()
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            step = self._wait(pace, k)
            self._publish(step)
            self._answer(pace, step, controller)
            self._apply(pace, step, self.source.take(), controller)
            self._step(k, self.wall_s(step.woke_ns))
            self._account(pace, step)

    def _wait(self, pace: _Pace, k: int) -> _Step:
        late_ns = pace.clock.wait()
        woke_ns = time.monotonic_ns()
        self.timing["wake_jitter"].add(late_ns / 1e3)
        return _Step(k, late_ns, woke_ns, sample=k % self.every == 0)

    def _publish(self, step: _Step) -> None:
        if step.sample or step.k % self.options.publish_every == 0:
            step.published = self._publish_meas(step.sample, step.k)

    def _answer(self, pace: _Pace, step: _Step, controller: PeerWatch) -> None:
        """A sample step waits up to the answer window for the control that answers it
        (unless the controller's token is gone: then the plant runs on its own grid; a source
        without answers, a UDP peer, is never waited for)."""
        if not (pace.window_ns and step.sample) or controller.gone.is_set() \
                or self.answering is None:
            return
        waiting = time.monotonic_ns()
        answered = self.answering.wait_answer(step.published,
                                              # from the wake-up when it is late: a late step
                                              # still waits for its answer, not on the held
                                              # control
                                              max(pace.clock.deadline_ns(), step.woke_ns)
                                              + pace.window_ns)
        step.waited_ns = time.monotonic_ns() - waiting
        if answered:
            self.answered += 1
        else:
            self.unanswered += 1

    def _apply(self, pace: _Pace, step: _Step, frame: Frame | None,
               controller: PeerWatch) -> None:
        """A fresh control (not taken before), else the watchdog's verdict; what is due of
        the delayed controls; at the end of a controller period, its count."""
        step.applying_ns = time.monotonic_ns()
        if frame is not None:
            self._take(pace, step, frame)
        elif self.watchdog.expired(step.applying_ns):
            self._trip()
        self._apply_due(step.k)
        if self.stale.ended(step.k):
            self._follow(controller, step.applying_ns)

    def _take(self, pace: _Pace, step: _Step, frame: Frame) -> None:
        """A fresh control into the control path; one it lost counts as never come (neither
        the watchdog nor the stale periods see it), as on a lossy network."""
        if not self._hold(step.k, frame.u):
            return
        now = step.applying_ns
        self.stale.fresh()
        pace.latency_us = (now - self.outbox.sent_ns.get(frame.answers, now)) / 1e3
        self.timing["loop_latency"].add(pace.latency_us)
        self.timing["control_age"].add((now - frame.send_ns) / 1e3)
        if self.watchdog.feed(now):
            self._event(EVENT_WATCHDOG_CLEAR)

    def _trip(self) -> None:
        """No valid control for the watchdog's periods: the add-on input returns to 0 (PI
        alone) until the next one."""
        self.plant.u = 0.0
        self.delay.clear()
        self._event(EVENT_WATCHDOG_TRIP)

    def _follow(self, controller: PeerWatch, now_ns: int) -> None:
        """Note a controller process that joined (a replacement: its token is a new one)."""
        if controller.appearances != self.controller_appearances:
            self.controller_appearances = controller.appearances
            if self.controller_appearances > 1:
                self._note(f"controller #{self.controller_appearances} joined", now_ns)

    def _account(self, pace: _Pace, step: _Step) -> None:
        """The step's timing, the overrun policy, the once-a-second writes."""
        for sink in self.sinks:
            sink.step_end()
        done = time.monotonic_ns()
        compute_us = (done - step.woke_ns - step.waited_ns) / 1e3  # the step's own work
        self.timing["compute"].add(compute_us)
        if step.k % self.options.record_every == 0:
            self.telemetry.add("timing/emulator", self.plant.time, self.wall_s(step.woke_ns),
                               (step.late_ns / 1e3, compute_us, pace.latency_us))
        self._overrun(pace.clock, done)
        self._write_in_slack(pace.clock, step.k)

    def _overrun(self, clock: PacingClock, done_ns: int) -> None:
        next_deadline = clock.deadline_ns(clock.k + 1)
        overrun = done_ns > next_deadline
        self.deadline.add(overrun)
        if overrun and (skip := self.overruns.skip(done_ns, next_deadline)):
            clock.reanchor(skip)
            self._event(EVENT_OVERRUN_REANCHOR, float(skip))

    def _write_in_slack(self, clock: PacingClock, k: int) -> None:
        """The writes go in slices, in the second half of a controller period (clear of the
        sample and its answer) and only where the step leaves room for one."""
        if self._each_second(k):
            self.writer.request()
        if (self.writer.pending and k % self.every >= self.every // 2
                and clock.deadline_ns(clock.k + 1) - time.monotonic_ns() > _WRITE_SLACK_NS):
            self.writer.write_one()

    def _answer_window(self) -> float:
        """How long a sample step may wait for the control that answers its measurement.

        A plant stepping at the controller's own period (the SISO plant) would otherwise apply
        every late control a whole sample late: it waits up to one period (a 5 ms window let
        a busy host make it diverge, module docstring). A faster plant does not wait: it
        applies a control at the first step boundary after its arrival, a computational delay
        below one dt. Measured at dt = 1 ms (20 s of I-A): waiting up to 0.5 ms, loop latency
        p50 0.50 ms but p99 2.0 ms (a late answer was applied a step later after all) and the
        waits ran sample steps past their deadline; not waiting, p50 1.06 ms, p99 1.21 ms, no
        overrun at a sample step."""
        if self.options.answer_window is not None:
            return self.options.answer_window
        return self.watchdog.timeout_s if self.every == 1 else 0.0

    # --- end --------------------------------------------------------------------------
    def summary(self, timing: bool = True) -> dict:
        o = self.options
        return {
            "role": "emulator", "run_id": o.run_id, "scenario": o.scenario,
            "case": o.case or KUNDUR_UPFC, "mode": o.mode,
            "dt_s": self.plant.dt, "steps_planned": self.n_steps, "steps": self.steps_done,
            "plant_time_s": self.plant.time, "controls_applied": self.controls_applied,
            "measurements_published": self.outbox.meas_seq,
            "deadline": self.deadline.summary(),
            "overrun_policy": {"max_catchup_steps": self.overruns.max_catchup,
                               "reanchors": self.overruns.reanchors,
                               "steps_skipped": self.overruns.skipped},
            "watchdog": {"periods": self.watchdog.periods, "trips": self.watchdog.trips},
            "answers": {"window_s": self._answer_window(), "answered": self.answered,
                        "unanswered": self.unanswered},
            "last_output": self._last_output(),
            **o.delays.report(self.delay, self.outbox.meas_delay),
            "controller_appearances": self.controller_appearances,
            "timing": self.timing.summary() if timing else {},
            "frames": {**self.decoder.counters(), "stale": self.stale.count,
                       **self.source.fates()},
            "stopped_by": self.stop.signal_name or "end",
            "realtime_warnings": self.warnings,
            **{name: None if port is None else port.counters()
               for name, port in self.ports.items()},
        }

    def _last_output(self) -> dict:
        """The plant's output now (the live status line and the verdict's divergence check)."""
        meas = self.plant.measurement()
        if self.layout == LAYOUT_SISO:
            return {"name": "y", "value": float(meas[0])}
        if self.layout == LAYOUT_CASE:
            n = len(self.plant.grid.units)
            if meas.size > n + 1:
                signal = self.plant.signal
                return {"name": f"{signal.text} ({signal.unit})", "value": float(meas[n + 1])}
            return {"name": "COI speed deviation (pu)", "value": float(meas[0])}
        return {"name": "P78 (MW)", "value": float(100 * meas[dyn.A_P78])}

    def _write_results(self) -> None:
        write_trajectory(self.options.out, self.trajectory[: self.steps_done],
                         trajectory_columns(self.plant.measurement_names))
