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
resumes with the next valid frame.

Lockstep: at every controller sample the emulator publishes the measurement and waits for the
control that answers it; the trajectory equals the batch run's bit for bit.

Standard interfaces: with ``pmu`` the plant's phasors also go out as an IEEE C37.118 stream
(``emulator.pmu``, from its own thread), and a control may answer one of its data frames by
timestamp; with ``udp_layout`` the measurements and the add-on input travel as raw UDP
datagrams (``bridge.udp_link``) instead of Zenoh frames, in real time only.
"""

import math
import queue
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import zenoh

from bridge.clock import PacingClock
from bridge.delay import DelayLine
from bridge.endpoints import exposure, parse_endpoint
from bridge.entities import EMULATOR, legends
from bridge.runtime import (
    NewestFrame,
    PacedProcess,
    PeerMissingError,
    PeerWatch,
    ProcessOptions,
    StalePeriods,
    Watchdog,
    wait_for,
)
from bridge.session import realtime_publisher
from bridge.stats import OutputError, Timings
from bridge.udp_layout import load_layout
from bridge.udp_link import CONTROLLER_SIGNALS, PLANT_SIGNALS, UdpLink, udp_requested
from bridge.wire import (
    ANSWERS_BY_STAMP,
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
    SAMPLE_TIME_S,
    VALUE_LIMIT,
    Frame,
    FrameDecoder,
    Keys,
    encode_event,
    encode_meas,
)
from emulator import dynamics as dyn
from emulator.pmu import PmuServer, Sample, channels
from emulator.scenarios import load_scenario, with_ambient
from emulator.siso_rig import SisoRig
from emulator.two_area import TwoAreaPlant, plant_setting

STOP_REPEATS = 3
"""How many times the stop event goes out (a lost one made the controller wait for a restart:
seen once in nine runs at 1 % loss over UDP)."""
STOP_SPACING_S = 0.02
"""The pause before each repeat: long enough for a full send buffer to drain."""
_PUBLISHED_KEEP = 4096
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
    duration: float = 20.0
    dt: float = 1e-3
    publish_every: int = 1
    watchdog_periods: int = 3
    max_catchup: int | None = None
    """Steps the real-time loop may run late to catch up (None: 5, or 0 for a plant that
    waits for its answers)."""
    record_every: int = 10
    seed: int = 1
    controller: str = "pi+st"
    """The plant's UPFC control setting (the add-on's input comes over the wire)."""
    ambient: bool = False
    """Switch ambient excitation on (the scenario's own settings, or the defaults)."""
    ambient_seed: int | None = None
    answer_window: float | None = None
    """How long a sample step waits for its answer (None: the watchdog's timeout for a plant
    that steps at the controller's period, 0 for a faster one)."""
    delay: float = 0.0
    """Added transport delay of each control (plant seconds; bridge.delay)."""
    delay_jitter: float = 0.0
    delay_seed: int = 1
    meas_delay: float = 0.0
    """Added transport delay of each published measurement (plant seconds)."""
    meas_delay_jitter: float = 0.0
    pmu: str | None = None
    """Serve the plant's phasors over IEEE C37.118.2 at this tcp/HOST:PORT (emulator.pmu)."""
    pmu_rate: int = 50
    pmu_idcode: int = 1
    pmu_epoch: float | None = None
    """Unix seconds of plant time 0 in the PMU's timestamps (None: the loop's UTC start)."""
    udp_layout: Path | None = None
    """Raw UDP I/O in this layout (bridge.udp_link): measurements out to ``udp_send``, the
    add-on input in on ``udp_listen``, instead of the controller's Zenoh frames."""
    udp_listen: str | None = None
    udp_send: str | None = None
    udp_await_controller: bool = False
    """With UDP I/O, still wait for an upfc-hil controller's token before the loop starts
    (``run`` sets it: its controller listens only after its warm-up)."""


def build_plant(options: EmulatorOptions):
    """(plant, layout, steps) for the scenario: ``siso`` or a two-area scenario."""
    if options.scenario == "siso":
        n = round(options.duration / SAMPLE_TIME_S)
        return SisoRig(n, seed=options.seed), LAYOUT_SISO, n
    scenario = load_scenario(options.scenario)
    if options.ambient or options.ambient_seed is not None:
        scenario = with_ambient(scenario, options.ambient_seed)
    plant = TwoAreaPlant(scenario.condition, plant_setting(options.controller), options.dt,
                         events=scenario.events, ambient=scenario.ambient)
    return plant, LAYOUT_TWO_AREA, round(options.duration / options.dt)


class Outbox:
    """The emulator's frames out, each stream numbered: measurements (through their added
    delay) and events. It remembers when each recent measurement went out: a control that
    answers none of them is foreign, and an answer's arrival gives the loop latency."""

    def __init__(self, layout: int, meas_delay: DelayLine) -> None:
        self.layout = layout
        self.meas_delay = meas_delay
        self.sent_ns: dict[int, int] = {}
        self.stamps: dict[int, int] = {}
        """The sample measurements also sent as PMU data frames: timestamp (us) -> sequence
        (a control answering a data frame: ``bridge.wire.ANSWERS_BY_STAMP``)."""
        self.meas_seq = 0
        self.event_seq = 0
        self._first_values: tuple | None = None
        self._meas: zenoh.Publisher | None = None
        self._events: zenoh.Publisher | None = None

    def connect(self, session: zenoh.Session, keys: Keys, lossless: bool) -> None:
        self._meas = realtime_publisher(session, keys.meas, lossless=lossless)
        self._events = realtime_publisher(session, keys.event, lossless=lossless)

    def check(self, frame: Frame) -> str | None:
        """The control frames' check (``FrameDecoder.decode``)."""
        return None if self._answered(frame.answers) in self.sent_ns else "unknown_answer"

    def _answered(self, answers: int) -> int:
        if answers & ANSWERS_BY_STAMP:
            return self.stamps.get(answers & ~ANSWERS_BY_STAMP, -1)
        return answers

    def resolve(self, frame: Frame) -> Frame:
        """A control answering a PMU data frame as one answering the sample measurement of
        the same instant (the accounting, the lockstep and the loop latency then treat both
        alike)."""
        if frame.answers & ANSWERS_BY_STAMP:
            return replace(frame, answers=self._answered(frame.answers))
        return frame

    def stamped(self, stamp_us: int, seq: int) -> None:
        self.stamps[stamp_us] = seq
        if len(self.stamps) > _PUBLISHED_KEEP:
            self.stamps.pop(next(iter(self.stamps)))

    def measurement(self, k: int, plant_time: float, values: tuple, sample: bool) -> int:
        """Publish step ``k``'s values (or the delayed ones due); returns the sequence."""
        assert self._meas is not None, "connect() comes before the first measurement"
        if self._first_values is None:
            self._first_values = values
        self.meas_delay.push(k, values)
        values = self.meas_delay.held(k, self._first_values)
        seq = self.meas_seq
        now = time.monotonic_ns()
        # known before it is sent: the answer can arrive (on Zenoh's thread) before put()
        # returns here, and was then rejected as answering nothing (lockstep stalled on it)
        self.sent_ns[seq] = now
        self.sent_ns.pop(seq - _PUBLISHED_KEEP, None)
        self._meas.put(encode_meas(seq, plant_time, now, values, self.layout,
                                   FLAG_SAMPLE if sample else 0))
        self.meas_seq += 1
        return seq

    def event(self, plant_time: float, code: int, value: float = 0.0) -> int:
        """Publish an event; returns its send time."""
        assert self._events is not None, "connect() comes before the first event"
        now = time.monotonic_ns()
        self._events.put(encode_event(self.event_seq, plant_time, now, code, value))
        self.event_seq += 1
        return now

    def stops(self, plant_time: float, repeats: int) -> None:
        """The stop event (again): on a lossy link the one frame that ends the controller's
        run is sent a few times (the controller takes the first; the rest are duplicates),
        ``STOP_SPACING_S`` apart: back to back, one full socket buffer could swallow all of
        them (a controller over UDP at 1 % loss once saw none and waited for a restart)."""
        for _ in range(repeats):
            time.sleep(STOP_SPACING_S)
            self.event(plant_time, EVENT_STOP)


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
        self.every = max(1, round(SAMPLE_TIME_S / dt))
        self.outbox = Outbox(self.layout, DelayLine.of_seconds(
            options.meas_delay, options.meas_delay_jitter, dt, options.delay_seed + 1))
        self.decoder = FrameDecoder(KIND_CTRL)
        self.delay = DelayLine.of_seconds(options.delay, options.delay_jitter, dt,
                                          options.delay_seed)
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
        self.controller_appearances = 0
        self.events_announced = 0
        """The plant's scenario events published so far."""
        self.steps_done = 0
        self.controls: NewestFrame | None = None
        """The control frames' slot (made in the session)."""
        self.trajectory = np.full((self.n_steps, len(self.plant.measurement()) + 2), np.nan)
        self.pmu = self._make_pmu()
        self.pmu_sample: Sample | None = None
        """The sample measured in this real-time step, for the PMU at its end."""
        self.udp = self._make_udp()
        self.udp_samples: dict[int, int] = {}
        """Sample counter -> measurement sequence, of the measurements sent over UDP."""
        self.udp_controls = 0

    def _legends(self) -> dict[str, list[str]]:
        return legends(self.role, siso=self.layout == LAYOUT_SISO)

    def _make_udp(self) -> UdpLink | None:
        """The raw UDP link (``--udp-layout``), not yet bound (ValueError for a bad layout,
        a missing address, or lockstep: UDP has no answer to wait for)."""
        o = self.options
        if not udp_requested(o.udp_layout, o.udp_listen, o.udp_send):
            return None
        if o.mode != "realtime":
            raise ValueError("UDP I/O runs in real time: a lost datagram is a held input, "
                             "not a lockstep to wait on")
        if self.layout != LAYOUT_TWO_AREA:
            raise ValueError("UDP I/O serves the two-area plant (whose step is shorter than a "
                             "sample: it applies each input as it comes, never waits)")
        assert o.udp_layout and o.udp_listen and o.udp_send, "checked above"
        layout = load_layout(o.udp_layout, (*CONTROLLER_SIGNALS,
                                            *self.plant.measurement_names),
                             PLANT_SIGNALS, required_to_controller=())
        return UdpLink(layout.to_plant, layout.to_controller, o.udp_listen, o.udp_send)

    def _make_pmu(self) -> PmuServer | None:
        """The C37.118 server (``--pmu``), not yet listening (ValueError for a bad address,
        rate or IDCODE, or a plant without buses)."""
        o = self.options
        if o.pmu is None:
            return None
        if self.layout != LAYOUT_TWO_AREA:
            raise ValueError("--pmu serves the two-area plant's phasors: the SISO plant has "
                             "no buses")
        plant = self.plant
        if abs(self.every * plant.dt - SAMPLE_TIME_S) > 1e-9:
            raise ValueError(f"--pmu frames the controller's samples: --dt {plant.dt:g} must "
                             f"divide {SAMPLE_TIME_S:g} s")
        if o.pmu_epoch is not None and not 0 <= o.pmu_epoch < 2**32 - o.duration - 1:
            raise ValueError(f"--pmu-epoch must be Unix seconds that SOC (32 bits) can hold "
                             f"to the end of the run, got {o.pmu_epoch:g}")
        chans = channels(plant.network, o.pmu_idcode, o.pmu_rate, plant.has_upfc)
        header = (f"upfc-hil emulator PMU: Kundur two-area system, scenario {o.scenario}, "
                  f"run {o.run_id}. Positive-sequence phasors of the network solution, RMS "
                  f"line-to-neutral V and A; FREQ/ROCOF from the bus angle over 20 ms. Time is "
                  f"plant time from an epoch, not UTC-synchronised (STAT bit 13 set).")
        return PmuServer(o.pmu, chans, realtime=o.mode == "realtime",
                         epoch_us=None if o.pmu_epoch is None else round(o.pmu_epoch * 1e6),
                         header=header)

    # --- wire -------------------------------------------------------------------------
    def _publish_meas(self, sample: bool, k: int) -> int:
        measured = self.plant.measurement()
        values = (*self.plant.controller_inputs(measured), *measured)
        seq = self.outbox.measurement(k, self.plant.time, values, sample)
        if sample and self.pmu is not None:
            self._offer_pmu(seq, measured, values[2])
        if sample and self.udp is not None:
            self._send_udp(k // self.every, seq, values, measured)
        return seq

    def _send_udp(self, sample: int, seq: int, values: tuple, measured: np.ndarray) -> None:
        """The sample's datagram, by the layout's names (it takes those it lists)."""
        assert self.udp is not None, "called with a UDP link"
        self.udp_samples[sample] = seq
        self.udp_samples.pop(sample - _PUBLISHED_KEEP, None)
        named = dict(zip(self.plant.measurement_names, measured.tolist(), strict=True))
        named.update(sample=sample, time=self.plant.time, y=values[0], y_ref=values[1],
                     u_applied=values[2])
        self.udp.send(named)

    def _udp_control(self) -> Frame | None:
        """The newest control datagram not taken yet, as a control frame answering the
        measurement of its sample (or the latest one, for a layout without the counter)."""
        assert self.udp is not None, "called with a UDP link"
        got = self.udp.take()
        if got is None:
            return None
        sample = got.values.get("sample")
        answers = self.udp_samples.get(int(sample), -1) if sample is not None else \
            self.outbox.meas_seq - 1
        u = got.values["u"]
        if answers < 0 or abs(u) > VALUE_LIMIT:  # as the Zenoh frames' checks count them
            self.udp.rejected["unknown_answer" if answers < 0 else "range"] += 1
            return None
        self.udp_controls += 1
        return Frame(KIND_CTRL, self.udp_controls, self.plant.time, got.arrived_ns,
                     answers=answers, u=u)

    def _offer_pmu(self, seq: int, measured: np.ndarray, u_applied: float) -> None:
        """The sample's values for the PMU's thread (known by their stamp before they leave:
        the answer may come first). Lockstep hands them over at once; real time at the end
        of the step (``_account``), so that the server's encoding and sending fall in the
        loop's sleep and not in the rest of its step (GIL)."""
        assert self.pmu is not None, "called with a PMU"
        plant = self.plant
        t = plant.time
        self.outbox.stamped(self.pmu.stamp_us(t), seq)
        lag = self.wall_s(time.monotonic_ns()) - t if self.started_ns else math.nan
        self.pmu_sample = Sample(round(t * 1e6), lag, plant.v_bus.copy(), plant.tie_in_force,
                                 float(measured[dyn.A_P78]), float(measured[dyn.A_MSE]),
                                 u_applied)
        if self.options.mode == "lockstep":
            self._hand_to_pmu()

    def _hand_to_pmu(self) -> None:
        if self.pmu is not None and self.pmu_sample is not None:
            self.pmu.offer(self.pmu_sample)
            self.pmu_sample = None

    def _event(self, code: int, value: float = 0.0) -> None:
        """Publish an event and note it in the recording (the viewer's events view)."""
        now = self.outbox.event(self.plant.time, code, value)
        self._note(f"{EVENT_NAMES[code]}" + (f" ({value:g})" if value else ""), now)

    def _note(self, text: str, now_ns: int) -> None:
        self.telemetry.note("events/emulator", self.plant.time, self.wall_s(now_ns), text)

    # --- run --------------------------------------------------------------------------
    def _session(self, session: zenoh.Session) -> None:
        if self.udp is not None:
            self.udp.start()
            print(f"emulator: UDP I/O ({self.options.udp_layout}): measurements to "
                  f"{self.udp.send_to}, the add-on input on {self.udp.listen}"
                  + exposure(parse_endpoint(self.udp.listen, "udp")[0], "raw UDP"),
                  flush=True)
        try:
            self._session_pmu(session)
        finally:
            if self.udp is not None:
                self.udp.close()

    def _session_pmu(self, session: zenoh.Session) -> None:
        if self.pmu is None:
            self._serve(session)
            return
        self.pmu.start()
        print(f"emulator: PMU (IEEE C37.118.2) on tcp/{self.pmu.host}:{self.pmu.port}, "
              f"{self.options.pmu_rate} frames/s, IDCODE {self.options.pmu_idcode}"
              + exposure(self.pmu.host, "C37.118"), flush=True)
        try:
            self._serve(session)
        finally:
            self.pmu.close()

    def _serve(self, session: zenoh.Session) -> None:
        o = self.options
        lockstep = o.mode == "lockstep"
        self.outbox.connect(session, self.keys, lossless=lockstep)
        self._refuse_a_twin(session)
        token = session.liveliness().declare_token(self.keys.alive("emulator"))
        controls = self.controls = NewestFrame(session, self.keys.ctrl, self.decoder,
                                               keep_all=lockstep, check=self.outbox.check,
                                               resolve=self.outbox.resolve)
        # a new controller process starts its sequence at 0 again
        controller = PeerWatch(session, self.keys.alive("controller"),
                               on_appear=self.decoder.restart)
        print(f"emulator: {o.scenario}, {o.mode}, dt {self.plant.dt * 1e3:g} ms, "
              f"{o.duration:g} s; waiting for the controller on {o.prefix}", flush=True)
        if self.udp is None or o.udp_await_controller:
            # a UDP peer has no token: the plant runs, holding 0 till it speaks
            wait_for(controller.present, o.wait_peer, "controller", self.stop)
        self._warm_up()
        self._go_realtime()
        self._run(self._run_lockstep if lockstep else self._run_realtime, controls, controller)
        token.undeclare()
        controls.undeclare()

    def _run(self, loop: Callable[[NewestFrame, PeerWatch], None], controls: NewestFrame,
             controller: PeerWatch) -> None:
        """The paced ``loop`` between the start and the stop events."""
        self._event(EVENT_START)
        self.started_ns = time.monotonic_ns()
        if self.pmu is not None:
            self.pmu.anchor(time.time_ns() // 1000)
        try:
            loop(controls, controller)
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
    def _hold(self, k: int, u: float) -> None:
        """A control applied at step ``k``: through its added delay to the plant."""
        self.delay.push(k, u)
        self.controls_applied += 1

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
        else:
            self.telemetry.add("plant/output", t, wall_s, (100 * meas[dyn.A_P78],
                                                           100 * meas[dyn.A_PLINE]))
            self.telemetry.add("plant/m_se", t, wall_s, (meas[dyn.A_MSE], meas[dyn.A_U]))
            self.telemetry.add("plant/voltages", t, wall_s, (meas[dyn.A_V7],
                                                             meas[dyn.N_ALG]))

    def _scenario_events(self) -> None:
        events = getattr(self.plant, "events", ())
        while (self.events_announced < len(events)
               and events[self.events_announced].start_s <= self.plant.time + 1e-12):
            self._event(EVENT_SCENARIO, events[self.events_announced].start_s)
            self.events_announced += 1

    def _each_second(self, k: int) -> bool:
        return k % max(1, round(1.0 / self.plant.dt)) == 0  # once per plant second

    # --- lockstep -----------------------------------------------------------------------
    def _run_lockstep(self, controls: NewestFrame, controller: PeerWatch) -> None:
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            if k % self.every == 0:
                seq = self._publish_meas(True, k)
                self._hold(k, self._answer_of(seq, controls, controller).u)
            self._apply_due(k)
            self._step(k, self.wall_s(time.monotonic_ns()))
            if self._each_second(k):
                self.writer.request()
                self.writer.write_all()

    def _answer_of(self, seq: int, controls: NewestFrame, controller: PeerWatch) -> Frame:
        """Lockstep: block until the control answering ``seq``; the controller vanishing,
        a stop signal or ``wait_peer`` of silence end the wait."""
        assert controls.queue is not None, "lockstep subscribes with keep_all"
        waited = 0.0
        while True:
            try:
                frame = controls.queue.get(timeout=0.1)
            except queue.Empty:
                waited += 0.1
                if self.stop.is_set():
                    raise KeyboardInterrupt from None
                if controller.gone.is_set() or waited >= self.options.wait_peer:
                    raise PeerMissingError(
                        f"no control answering measurement {seq} (lockstep): the controller "
                        f"{'vanished' if controller.gone.is_set() else 'is silent'}") from None
                continue
            if frame.answers == seq:
                return frame

    # --- real time: wait -> publish -> answer -> apply -> step -> account ------------------
    def _run_realtime(self, controls: NewestFrame, controller: PeerWatch) -> None:
        pace = _Pace(PacingClock(self.plant.dt), round(self._answer_window() * 1e9))
        pace.clock.start()
        for k in range(self.n_steps):
            if self.stop.is_set():
                break
            step = self._wait(pace, k)
            self._publish(step)
            self._answer(pace, step, controls, controller)
            self._apply(pace, step, controls.take() if self.udp is None
                        else self._udp_control(), controller)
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

    def _answer(self, pace: _Pace, step: _Step, controls: NewestFrame,
                controller: PeerWatch) -> None:
        """A sample step waits up to the answer window for the control that answers it
        (unless the controller's token is gone: then the plant runs on its own grid; a UDP
        peer is never waited for)."""
        if not (pace.window_ns and step.sample) or controller.gone.is_set() or self.udp:
            return
        waiting = time.monotonic_ns()
        answered = controls.wait_until(lambda: controls.newest is not None
                                       and controls.newest.answers >= step.published,
                                       # from the wake-up when it is late: a late step still
                                       # waits for its answer, not on the held control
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
        now = step.applying_ns
        self.stale.fresh()
        pace.latency_us = (now - self.outbox.sent_ns.get(frame.answers, now)) / 1e3
        self.timing["loop_latency"].add(pace.latency_us)
        self.timing["control_age"].add((now - frame.send_ns) / 1e3)
        if self.watchdog.feed(now):
            self._event(EVENT_WATCHDOG_CLEAR)
        self._hold(step.k, frame.u)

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
        self._hand_to_pmu()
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
            "role": "emulator", "run_id": o.run_id, "scenario": o.scenario, "mode": o.mode,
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
            "control_delay": {"delay_s": o.delay, "jitter_s": o.delay_jitter},
            "measurement_delay": {"delay_s": o.meas_delay, "jitter_s": o.meas_delay_jitter},
            "controller_appearances": self.controller_appearances,
            "timing": self.timing.summary() if timing else {},
            "frames": {**self.decoder.counters(), "stale": self.stale.count,
                       **self._control_fates()},
            "stopped_by": self.stop.signal_name or "end",
            "realtime_warnings": self.warnings,
            "pmu": None if self.pmu is None else self.pmu.counters(),
            "udp": None if self.udp is None else self.udp.counters(),
        }

    def _control_fates(self) -> dict:
        """What became of the accepted controls besides being applied (real time): every
        accepted control is applied, superseded by a newer one before a step took it, or,
        at most one, still untaken when the loop ended."""
        c = self.controls
        return {"superseded": c.superseded if c else 0, "untaken": int(bool(c and c.untaken))}

    def _last_output(self) -> dict:
        """The plant's output now (the live status line and the verdict's divergence check)."""
        meas = self.plant.measurement()
        if self.layout == LAYOUT_SISO:
            return {"name": "y", "value": float(meas[0])}
        return {"name": "P78 (MW)", "value": float(100 * meas[dyn.A_P78])}

    def _write_results(self) -> None:
        try:
            np.save(self.options.out / "emulator-trajectory.npy",
                    self.trajectory[: self.steps_done])
        except OSError as exc:
            raise OutputError(f"cannot write the trajectory: {exc.strerror}") from exc
