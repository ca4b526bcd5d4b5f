"""The controller process: the self-tuning loop on its own clock, answering over Zenoh.

Real time: wakes every Ts on an absolute grid, takes the period's sample measurement, runs
``SelfTuningController.step`` (numba, GIL released) and publishes the control. The grid is
phased on the plant's controller-sample instants (frames flagged ``FLAG_SAMPLE``; the grid
and the frames: ``controller.ports.zenoh_link``): it wakes
``SAMPLE_LEAD_S`` before the emulator publishes one and then blocks until that frame lands
(a fixed phase after the send either woke before the frame, using one a whole period old, or
spun through its arrival and delayed it); a frame that does not come within a share of the
deadline is replaced by the newest one there is, or, when nothing newer came, answered late
(either counted as a late sample). An emulator that
re-anchors after an overrun publishes its samples at another phase: the grid follows
(``rephases``). Per cycle: wake-up jitter, measurement age, compute and publish time, and
whether the control was out within ``deadline`` of the wake-up. A cycle without a new
measurement publishes nothing and is counted as stale. Lockstep: answers every measurement as
it arrives.
The controller is configured from the measurement layout and the chosen add-on variant
(``controller.profiles.make_addon``); the self-tuning add-on may start warm from a model file
(``model_in``) and leaves its model in service in one at the end (``model_out``). Every change
of the add-on's state (probing, in service, frozen, re-identifying) goes out as the control
frame's status and into the recording as an event.
Ports (``controller.ports``): fed by a transport instead (``ControllerOptions.transports``:
an IEEE C37.118 stream, raw UDP datagrams), every data frame or datagram is a sample answered
as it arrives (``_run_fed``); the answers go to the control sink the source names (its own
link) or over Zenoh.
An emulator that vanishes without its stop event (a crash, a kill) is waited for up to
``wait_peer``; when one publishes again, the identifier starts over (``reset``: back to no
model, the loaded one, or the profile's commissioned model), the sequence check accepts the
new stream from 0, and the grid is phased again; nothing measured before the restart is used.
"""

import math
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from bridge.entities import CONTROLLER, Entity, register
from bridge.runtime import (
    NewestFrame,
    PacedProcess,
    PeerMissingError,
    PeerWatch,
    ProcessOptions,
    wait_for,
)
from bridge.stats import Timings
from bridge.wire import (
    ADDON_VARIANTS,
    EVENT_STOP,
    KIND_EVENT,
    KIND_MEAS,
    LAYOUT_SISO,
    LAYOUT_TWO_AREA,
    SAMPLE_TIME_S,
    Frame,
    FrameDecoder,
)
from controller import pod
from controller.addon import SelfTuningAddon, load_model, save_model
from controller.laws import Addon, GuardedLaw, law_choice, make_law
from controller.pdc import PdcOptions
from controller.ports import ControlSink, SampleSource, SourceClosedError, Transport
from controller.ports.zenoh_link import ZenohControls, ZenohSamples
from controller.profiles import addon_overrides, make_addon
from controller.udp_source import ControllerUdpOptions

SILENCE_S = 1.0
"""In real time, no measurement for this long means the emulator is gone (a fallback to its
liveliness token, which a loaded machine can deliver late)."""
STOP_EVENT_GRACE_S = 0.5
"""How long the stop event is awaited after the emulator went, before it counts as a crash."""
TIMING = ("wake_jitter", "measurement_age", "compute", "publish")
STATES_KEPT = 100
"""State changes kept with their times for the run's summary (a run has a handful; a law
flapping between two states is counted on, not kept)."""
"""The timing series, by their names in the stats file."""
_CAPACITY = 1 << 20


@dataclass(kw_only=True)
class ControllerOptions(ProcessOptions):
    ts: float = SAMPLE_TIME_S
    deadline: float = 0.002
    duration: float | None = None
    addon: str = "pi+st"
    """The two-area plant's add-on variant (controller.profiles.ADDON_VARIANTS)."""
    u_limit: float | None = None
    alpha_min: float | None = None
    probe: bool = True
    """The self-tuning add-on may excite the plant to identify it (``--no-probe``: False)."""
    model_in: Path | None = None
    model_out: Path | None = None
    law: str | None = None
    """A plug-in law instead of the add-on (``controller.laws``: a name, module:factory or
    path.py:factory), with its ``law_param`` (key=value) or a ``law_file``."""
    law_param: list[str] = field(default_factory=list)
    law_file: Path | None = None
    c37118: PdcOptions = field(default_factory=PdcOptions)
    raw_udp: ControllerUdpOptions = field(default_factory=ControllerUdpOptions)

    def transports(self) -> tuple[Transport, ...]:
        """The transports that may feed the controller (one at a time)."""
        return (self.c37118, self.raw_udp)


def check_options(options: ControllerOptions) -> None:
    """ValueError for settings no run can use (before anything starts)."""
    if not (options.ts > 0 and 0 < options.deadline <= options.ts):
        raise ValueError(f"need ts > 0 and 0 < deadline <= ts, got ts={options.ts}, "
                         f"deadline={options.deadline}")
    if options.addon not in ADDON_VARIANTS:
        raise ValueError(f"add-on must be one of {ADDON_VARIANTS}, got {options.addon!r}")
    transports = options.transports()
    if sum(transport.requested() for transport in transports) > 1:
        raise ValueError(f"one input at a time: {' or '.join(t.flag for t in transports)}")


def warm_up_kernels(addon: str) -> None:
    """Compile or load the controller's kernels for every plant and the built-in POD law
    (before the process says it is ready: not on the first sample, against its deadline)."""
    make_addon(LAYOUT_SISO).step(0.0)
    make_addon(LAYOUT_TWO_AREA, addon).step(0.0)
    pod.warm_up()


class ControllerProcess(PacedProcess[ControllerOptions]):
    role = CONTROLLER
    sink: ControlSink
    """Where the answers go (made in the session)."""

    def __init__(self, options: ControllerOptions) -> None:
        check_options(options)
        super().__init__(options, Timings(_CAPACITY, TIMING))
        self.model = None if options.model_in is None else load_model(options.model_in)
        # a bad model file, law or parameter fails here, before any session starts
        make_addon(LAYOUT_TWO_AREA, options.addon, self._overrides(LAYOUT_TWO_AREA),
                   self.model)
        self.law = law_choice(options.law, options.law_param, options.law_file)
        self.law_ctl = None if self.law is None else GuardedLaw(
            make_law(*self.law), self.law[0],
            # real time: the law's budget is the deadline; lockstep waits for it
            options.deadline if options.mode == "realtime" else None)
        self.law_diagnostics: tuple[str, ...] = ()
        if self.law_ctl is not None:
            self.law_diagnostics = tuple(self.law_ctl.diagnostics())
            if self.law_diagnostics:  # a view of its own in the recording (bridge.entities)
                register(Entity("controller/law", f"Law diagnostics ({self.law_ctl.name})",
                                (CONTROLLER,), self.law_diagnostics))
        self.saved_model: str | None = None
        self.decoder = FrameDecoder(KIND_MEAS)
        self.event_decoder = FrameDecoder(KIND_EVENT)
        self.cycles = 0
        self.stale = 0
        self.late_samples = 0
        """Cycles whose sample frame did not come within the wait (the newest frame was used,
        or the sample answered late)."""
        self.rephases = 0
        self.ctrl_seq = 0
        self.ctl: Addon | None = None
        """Made for the plant's layout by its first measurement (``_controller_for``)."""
        self.layout = 0
        self.last_status = -1
        self.state_changes = 0
        self.states: list[dict] = []
        """The first ``STATES_KEPT`` state changes: plant time, state, the law's mode then."""
        self.silent_stop = False
        self.emulator_stopped = threading.Event()
        """The emulator ended its run (its stop event): not a restart to wait for."""
        self.emulator_restarts = 0
        self.emulator_stalls = 0
        """Silences after which the same emulator published on (not a restart)."""
        self.last_u = 0.0
        self.sources = {transport.name: transport.make() for transport in options.transports()}
        """Each transport's source by its stats key (None: off); at most one is on."""
        self.fed: SampleSource | None = next(
            (source for source in self.sources.values() if source is not None), None)
        """The source that feeds the loop (None: the Zenoh measurements, on the grid)."""

    def _overrides(self, layout: int) -> dict:
        o = self.options
        return addon_overrides(layout, o.addon, o.u_limit, o.alpha_min, o.probe)

    def _controller_for(self, frame: Frame
                        ) -> Addon:
        if self.ctl is None:
            self.layout = frame.layout
            o = self.options
            if self.law_ctl is not None:
                self.ctl = self.law_ctl
            else:
                self.ctl = make_addon(frame.layout, o.addon, self._overrides(frame.layout),
                                      self.model if frame.layout == LAYOUT_TWO_AREA else None)
            ts = self.ctl.config.ts
            if abs(ts - self.options.ts) > 1e-12:
                raise ValueError(f"this plant's add-on (model, prefilter) is made for Ts = "
                                 f"{ts} s: run the controller with --ts {ts}")
            self.telemetry.label("controller/theta", self.ctl.theta_names)
        return self.ctl

    def _answer(self, frame: Frame, wall_s: float) -> tuple[int, int]:
        """Step the controller on ``frame`` and publish; returns (t_computed, t_published)."""
        ctl = self._controller_for(frame)
        y, y_ref, u_applied = frame.values[:3]
        u = self.last_u = ctl.step(y, y_ref, u_applied, np.asarray(frame.values[3:]))
        computed = time.monotonic_ns()
        status = ctl.status_code
        self.sink.deliver(self.ctrl_seq, frame, u, ctl.alpha, status)
        published = time.monotonic_ns()
        self.ctrl_seq += 1
        self._log(ctl, frame.plant_time, wall_s, u, status)
        return computed, published

    def _log(self, ctl: Addon, t: float,
             wall_s: float, u: float, status: int) -> None:
        """The add-on's state into the recording (a change of state as an event)."""
        if status != self.last_status:
            self.last_status = status
            self.state_changes += 1
            self.telemetry.note("events/controller", t, wall_s, f"add-on: {ctl.status}")
            if len(self.states) < STATES_KEPT:
                self.states.append({"t": t, "status": ctl.status,
                                    **dict(zip(("freq_hz", "damping_ratio"),
                                               map(float, ctl.mode), strict=True))})
        if isinstance(ctl, GuardedLaw):
            for text in ctl.events():
                self.telemetry.note("events/controller", t, wall_s, f"law: {text}")
            if self.law_diagnostics:
                now = ctl.diagnostics()
                self.telemetry.add("controller/law", t, wall_s,
                                   tuple(now.get(k, math.nan) for k in self.law_diagnostics))
        freq, damping = ctl.mode
        self.telemetry.add("controller/alpha", t, wall_s, ctl.alpha)
        self.telemetry.add("controller/theta", t, wall_s, tuple(ctl.theta))
        self.telemetry.add("controller/u", t, wall_s, u)
        self.telemetry.add("controller/mode", t, wall_s, (freq, 100.0 * damping))
        self.telemetry.add("controller/validity", t, wall_s, ctl.validity)
        self.telemetry.add("controller/status", t, wall_s, float(status))

    def _session(self, session: zenoh.Session) -> None:
        if self.fed is not None:
            self._session_fed(session, self.fed)
            return
        o = self.options
        lockstep = o.mode == "lockstep"
        self.sink = ZenohControls(session, self.keys, lossless=lockstep)
        measurements = ZenohSamples(session, self.keys, self.decoder, lockstep)
        emulator = PeerWatch(session, self.keys.alive("emulator"))
        events = session.declare_subscriber(self.keys.event, self._on_event)
        warm_up_kernels(o.addon)
        self._go_realtime()
        # the emulator starts on this token: ready only now (kernels loaded, real-time set,
        # GC frozen); earlier, the first half second of measurements queued behind all that
        token = session.liveliness().declare_token(self.keys.alive("controller"))
        print(f"controller: {o.mode}, Ts {o.ts * 1e3:g} ms, deadline "
              f"{o.deadline * 1e3:g} ms; waiting for measurements on {o.prefix}", flush=True)
        wait_for(measurements.arrived, o.wait_peer, "measurement", self.stop)
        first = measurements.newest
        assert first is not None, "arrived is set only after newest"
        self._controller_for(first)
        self.started_ns = time.monotonic_ns()
        run = self._run_lockstep if lockstep else self._run_realtime
        while True:
            run(measurements, emulator)
            if not self._emulator_came_back(measurements, emulator):
                break
        token.undeclare()
        events.undeclare()
        measurements.undeclare()

    def _session_fed(self, session: zenoh.Session, source: SampleSource) -> None:
        """Fed by a transport (a PMU stream, UDP datagrams): every data frame or datagram is
        a sample, answered as it arrives (lockstep and real time alike: the source paces the
        loop); the control goes to the source's own sink (a datagram) or over Zenoh (PDC)."""
        o = self.options
        self.sink = source.sink() or ZenohControls(session, self.keys,
                                                   lossless=o.mode == "lockstep")
        emulator = PeerWatch(session, self.keys.alive("emulator"))
        events = session.declare_subscriber(self.keys.event, self._on_event)
        warm_up_kernels(o.addon)
        try:
            # the stream on before the token: in lockstep the emulator starts on it
            source.open(o.wait_peer, self.stop.is_set)
        except BaseException as exc:
            source.close()
            events.undeclare()
            if isinstance(exc, ConnectionError):
                raise PeerMissingError(f"{source.label}: {exc}") from None
            raise
        self._go_realtime()
        token = session.liveliness().declare_token(self.keys.alive("controller"))
        print(f"controller: {o.mode}, fed by {source.feed()}, deadline "
              f"{o.deadline * 1e3:g} ms", flush=True)
        self.started_ns = time.monotonic_ns()
        try:
            self._run_fed(source, emulator)
        finally:
            source.close()
            token.undeclare()
            events.undeclare()

    def _run_fed(self, source: SampleSource, emulator: PeerWatch) -> None:
        last = time.monotonic_ns()
        deadline_ns = self.options.deadline * 1e9
        while not (self.stop.is_set() or self.emulator_stopped.is_set() or
                   self._duration_over()):
            try:
                frames = source.samples(0.05)
            except SourceClosedError as exc:
                print(f"controller: {exc}; stopping", flush=True)
                self.silent_stop = True
                return
            if not frames:
                if (time.monotonic_ns() - last) / 1e9 > self.options.wait_peer or \
                        (emulator.gone.is_set() and emulator.appearances):
                    self.silent_stop = True
                    return
                continue
            last = time.monotonic_ns()
            for frame in frames:
                self.cycles += 1
                start = time.monotonic_ns()
                computed, published = self._answer(frame, self.wall_s(start))
                source.last_u = self.last_u
                self.timing["measurement_age"].add((start - frame.send_ns) / 1e3)
                self.timing["compute"].add((computed - start) / 1e3)
                self.timing["publish"].add((published - computed) / 1e3)
                self.deadline.add(published - frame.send_ns > deadline_ns)
            self._maybe_flush()

    def _on_event(self, sample: zenoh.Sample) -> None:
        frame = self.event_decoder.decode(sample.payload.to_bytes())
        if frame is not None and frame.code == EVENT_STOP:
            self.emulator_stopped.set()

    def _emulator_came_back(self, measurements: NewestFrame, emulator: PeerWatch) -> bool:
        """After the loop ended: wait for the emulator to publish again, unless the run
        ended (stop signal, duration, the emulator's stop event). A restarted emulator (a new
        liveliness token, its sequence from 0) is started over on; the same one, silent
        for a while (a stalled host), is carried on with as it was: resetting the
        identifier then made the SISO plant diverge under a CPU hog on each core."""
        o = self.options
        # the stop event and the token's end come on two subscribers, in no promised order:
        # a CI run's controller saw the token go first and waited out the whole wait_peer.
        # Only a gone token is given the grace: a stalled emulator's next frame is answered
        # at once
        grace = STOP_EVENT_GRACE_S if emulator.gone.is_set() else 0.0
        if self.emulator_stopped.wait(grace) or self.stop.is_set() or self._duration_over():
            return False
        how = "vanished" if emulator.gone.is_set() else f"was silent for {SILENCE_S:g} s"
        print(f"controller: the emulator {how} without stopping; waiting up to "
              f"{o.wait_peer:g} s for it to come back", flush=True)
        appearances, last_seq = emulator.appearances, self.decoder.last_seq
        measurements.clear()
        self.decoder.restart()
        self.event_decoder.restart()
        try:
            if not wait_for(measurements.arrived, o.wait_peer, "restarted emulator", self.stop,
                            unless=self.emulator_stopped):
                print("controller: the emulator's stop event came; stopping", flush=True)
                return False
        except PeerMissingError:
            return False
        first = measurements.newest
        assert first is not None, "arrived is set only after newest"
        if emulator.appearances == appearances and first.seq > last_seq:
            self.emulator_stalls += 1
            self.silent_stop = False
            print(f"controller: the emulator is back, the same run (stall "
                  f"#{self.emulator_stalls}); carrying on", flush=True)
        else:
            self._start_over(first)
        return True

    def _start_over(self, first: Frame) -> None:
        """On a restarted emulator: the identifier from the start, the restart noted."""
        assert self.ctl is not None, "made on the first measurement, before the first loop"
        self.ctl.reset()
        self.last_status = -1
        self.silent_stop = False
        self.emulator_restarts += 1
        self.telemetry.note("events/controller", first.plant_time,
                            self.wall_s(time.monotonic_ns()),
                            f"emulator restart #{self.emulator_restarts}: identifier reset")
        print(f"controller: emulator back (restart #{self.emulator_restarts}); identifier "
              f"reset", flush=True)

    def _duration_over(self) -> bool:
        elapsed = (time.monotonic_ns() - self.started_ns) / 1e9
        return self.options.duration is not None and elapsed >= self.options.duration

    def _over(self, emulator: PeerWatch, measurements: NewestFrame) -> bool:
        if self.stop.is_set() or emulator.gone.is_set():
            return True
        silence = (time.monotonic_ns() - measurements.arrived_ns) / 1e9
        limit = self.options.wait_peer if self.options.mode == "lockstep" else SILENCE_S
        if silence > limit:
            self.silent_stop = True
            return True
        return self._duration_over()

    def _run_lockstep(self, measurements: NewestFrame, emulator: PeerWatch) -> None:
        assert measurements.queue is not None, "lockstep subscribes with keep_all"
        while not self._over(emulator, measurements):
            try:
                frame = measurements.queue.get(timeout=0.05)
            except queue.Empty:
                continue
            self._answer(frame, self.wall_s(time.monotonic_ns()))
            self.cycles += 1
            self._maybe_flush()

    # --- real time: wake -> take the sample -> answer -> follow the plant's phase ---------
    def _run_realtime(self, measurements: ZenohSamples, emulator: PeerWatch) -> None:
        o = self.options
        grid = measurements.phase_grid(o.ts, o.deadline,
                                       lambda: self._over(emulator, measurements))
        while grid is not None and not self._over(emulator, measurements):
            late = grid.clock.wait()
            woke = grid.clock.deadline_ns()
            self.timing["wake_jitter"].add(late / 1e3)
            self.cycles += 1
            frame, missed = measurements.sample_of(grid, woke)
            self.late_samples += missed
            if frame is None or frame.seq <= grid.used_seq:
                self.stale += 1
            else:
                grid.used_seq = frame.seq
                self._cycle(frame, late, woke, grid.deadline_ns)
            self.rephases += measurements.follow_phase(grid, woke)
            self._maybe_flush()

    def _cycle(self, frame: Frame, late_ns: int, woke_ns: int, deadline_ns: float) -> None:
        start = time.monotonic_ns()
        age_us = (start - frame.send_ns) / 1e3
        self.timing["measurement_age"].add(age_us)
        computed, published = self._answer(frame, self.wall_s(start))
        self.timing["compute"].add((computed - start) / 1e3)
        self.timing["publish"].add((published - computed) / 1e3)
        self.deadline.add(published - woke_ns > deadline_ns)
        self.telemetry.add("timing/controller", frame.plant_time, self.wall_s(start),
                           (late_ns / 1e3, age_us, (computed - start) / 1e3))

    def _maybe_flush(self) -> None:
        """Once a second, right after a cycle's control went out (the next sample is most of
        a period away): the recording's buffers and the stats file, on this thread."""
        if self.cycles % max(1, round(1.0 / self.options.ts)) == 0:
            self.writer.request()
            self.writer.write_all()

    # --- end --------------------------------------------------------------------------
    def summary(self, timing: bool = True) -> dict:
        o = self.options
        return {
            "role": "controller", "run_id": o.run_id, "mode": o.mode, "ts_s": o.ts,
            "deadline_s": o.deadline, "cycles": self.cycles, "controls_published": self.ctrl_seq,
            "deadline": self.deadline.summary(),
            "timing": self.timing.summary() if timing else {},
            "frames": {**self.decoder.counters(), "stale": self.stale,
                       "late_samples": self.late_samples},
            "rephases": self.rephases,
            "emulator_restarts": self.emulator_restarts,
            "emulator_stalls": self.emulator_stalls,
            "controller": self._addon_summary(),
            "stopped_by": self.stop.signal_name or ("emulator silent" if self.silent_stop
                                                    else "end"),
            "realtime_warnings": self.warnings,
            **{name: None if source is None else source.counters()
               for name, source in self.sources.items()},
        }

    def _addon_summary(self) -> dict | None:
        ctl, o = self.ctl, self.options
        if ctl is None:
            return None
        return {
            "layout": self.layout, "addon": o.addon if self.law is None else None,
            "law": None if self.law is None else {"law": self.law[0], "params": self.law[1]},
            "status": ctl.status,
            "state_changes": self.state_changes, "states": self.states,
            "counters": ctl.counters,
            "theta": [float(v) for v in ctl.theta], "alpha": ctl.alpha,
            "mode": dict(zip(("freq_hz", "damping_ratio"), map(float, ctl.mode), strict=True)),
            "validity": [float(v) for v in ctl.validity],
            "model_in": None if o.model_in is None else str(o.model_in),
            "model_out": self.saved_model}

    def _save_model(self) -> None:
        """``--model-out``: the self-tuning add-on's model in service at the end, if any."""
        o, ctl = self.options, self.ctl
        if o.model_out is None or ctl is None or self.layout != LAYOUT_TWO_AREA:
            return
        # the two-area plant's pi+st add-on, the one variant that is a SelfTuningAddon
        if not isinstance(ctl, SelfTuningAddon) or not ctl.in_service:
            print(f"controller: warning: no self-tuning model in service to write to "
                  f"{o.model_out}", flush=True)
            return
        save_model(ctl.model(), o.model_out, run_id=o.run_id,
                   made_by="upfc-hil controller --model-out")
        self.saved_model = str(o.model_out)

    def finish(self) -> None:
        """The model first: the stats report where it went."""
        self._save_model()
        super().finish()
