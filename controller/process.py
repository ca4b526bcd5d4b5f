"""The controller process: the self-tuning loop on its own clock, answering over Zenoh.

Real time: wakes every Ts on an absolute grid, takes the period's sample measurement, runs
``SelfTuningController.step`` (numba, GIL released) and publishes the control. The grid is
phased on the plant's controller-sample instants (frames flagged ``FLAG_SAMPLE``): it wakes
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
An emulator that vanishes without its stop event (a crash, a kill) is waited for up to
``wait_peer_s``; when one publishes again, the identifier starts over (``reset``: back to no
model, the loaded one, or the profile's commissioned model), the sequence check accepts the
new stream from 0, and the grid is phased again; nothing measured before the restart is used.
"""

import queue
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from bridge.clock import PacingClock, phase_shift_ns, prepare_loop, realtime_setup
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
from bridge.stats import MissCounter, Series, format_table, write_json
from bridge.telemetry import Telemetry
from bridge.wire import (
    ADDON_VARIANTS,
    EVENT_STOP,
    KIND_EVENT,
    KIND_MEAS,
    LAYOUT_SISO,
    LAYOUT_TWO_AREA,
    Frame,
    FrameDecoder,
    Keys,
    encode_ctrl,
)
from controller.addon import load_model, save_model
from controller.profiles import addon_overrides, make_addon

SAMPLE_LEAD_S = 0.0002
"""How long before the emulator publishes a sample measurement the controller wakes (then
blocks until the frame lands: it sleeps through the arrival instead of spinning into it)."""
SAMPLE_WAIT_SHARE = 0.5
"""The share of the deadline a cycle waits for its sample frame (the rest computes); then it
takes the newest frame, or, when nothing newer came, waits on for the sample up to Ts/2."""
REPHASE_TOLERANCE_S = 0.0003
"""A sample frame sent further than this off the grid (modulo Ts) re-phases the grid."""
SILENCE_S = 1.0
"""In real time, no measurement for this long means the emulator is gone (a fallback to its
liveliness token, which a loaded machine can deliver late)."""


@dataclass
class ControllerOptions:
    out: Path
    prefix: str
    run_id: str
    session: SessionOptions
    ts: float = 0.02
    deadline: float = 0.002
    mode: str = "realtime"
    duration: float | None = None
    wait_peer_s: float = 20.0
    priority: int | None = None
    cpu: int | None = None
    lock_memory: bool = False
    addon: str = "pi+st"
    """The two-area plant's add-on variant (controller.profiles.ADDON_VARIANTS)."""
    u_limit: float | None = None
    alpha_min: float | None = None
    probe: bool = True
    """The self-tuning add-on may excite the plant to identify it (``--no-probe``: False)."""
    model_in: Path | None = None
    model_out: Path | None = None
    warnings: list = field(default_factory=list)
    viewer: str | None = None
    """Also stream the recording to a live Rerun viewer at this gRPC URL."""


def warm_up_kernels(addon: str) -> None:
    """Compile or load the controller's kernels for every plant (before the process says it
    is ready)."""
    make_addon(LAYOUT_SISO).step(0.0)
    make_addon(LAYOUT_TWO_AREA, addon).step(0.0)


class ControllerProcess:
    def __init__(self, options: ControllerOptions) -> None:
        if not (options.ts > 0 and 0 < options.deadline <= options.ts):
            raise ValueError(f"need ts > 0 and 0 < deadline <= ts, got ts={options.ts}, "
                             f"deadline={options.deadline}")
        if options.addon not in ADDON_VARIANTS:
            raise ValueError(f"add-on must be one of {ADDON_VARIANTS}, got {options.addon!r}")
        self.o = options
        self.model = None if options.model_in is None else load_model(options.model_in)
        # a bad model file or parameter fails here, before any session starts
        make_addon(LAYOUT_TWO_AREA, options.addon, self._overrides(LAYOUT_TWO_AREA),
                   self.model)
        self.saved_model: str | None = None
        self.keys = Keys(options.prefix)
        self.stop = StopFlag()
        capacity = 1 << 20
        self.jitter = Series(capacity)
        self.age = Series(capacity)
        self.compute = Series(capacity)
        self.publish = Series(capacity)
        self.deadline = MissCounter()
        self.cycles = 0
        self.stale = 0
        self.late_samples = 0
        """Cycles whose sample frame did not come within the wait (the newest frame was used,
        or the sample answered late)."""
        self.rephases = 0
        self.ctrl_seq = 0
        self.ctl = None
        self.layout = 0
        self.last_status = -1
        self.state_changes = 0
        self.silent_stop = False
        self.emulator_stopped = False
        """The emulator ended its run (its stop event): not a restart to wait for."""
        self.emulator_restarts = 0

    def _overrides(self, layout: int) -> dict:
        o = self.o
        return addon_overrides(layout, o.addon, o.u_limit, o.alpha_min, o.probe)

    def _controller_for(self, frame: Frame):
        if self.ctl is None:
            self.layout = frame.layout
            self.ctl = make_addon(frame.layout, self.o.addon, self._overrides(frame.layout),
                                  self.model if frame.layout == LAYOUT_TWO_AREA else None)
            ts = self.ctl.config.ts
            if abs(ts - self.o.ts) > 1e-12:
                raise ValueError(f"this plant's add-on (model, prefilter) is made for Ts = "
                                 f"{ts} s: run the controller with --ts {ts}")
            self.telemetry.label("controller/theta", self.ctl.theta_names)
        return self.ctl

    def _answer(self, frame: Frame, wall_s: float) -> tuple[int, int]:
        """Step the controller on ``frame`` and publish; returns (t_computed, t_published)."""
        ctl = self._controller_for(frame)
        y, y_ref, u_applied = frame.values[:3]
        u = ctl.step(y, y_ref, u_applied)
        computed = time.monotonic_ns()
        status = ctl.status_code
        self.ctrl_pub.put(encode_ctrl(self.ctrl_seq, frame.plant_time, time.monotonic_ns(),
                                      frame.seq, u, ctl.alpha, status))
        published = time.monotonic_ns()
        self.ctrl_seq += 1
        t = frame.plant_time
        if status != self.last_status:
            self.last_status = status
            self.state_changes += 1
            self.telemetry.note("events/controller", t, wall_s, f"add-on: {ctl.status}")
        freq, damping = ctl.mode
        self.telemetry.add("controller/alpha", t, wall_s, ctl.alpha)
        self.telemetry.add("controller/theta", t, wall_s, tuple(ctl.theta))
        self.telemetry.add("controller/u", t, wall_s, u)
        self.telemetry.add("controller/mode", t, wall_s, (freq, 100.0 * damping))
        self.telemetry.add("controller/validity", t, wall_s, ctl.validity)
        self.telemetry.add("controller/status", t, wall_s, float(status))
        return computed, published

    def run(self) -> int:
        o = self.o
        o.out.mkdir(parents=True, exist_ok=True)
        self.telemetry = Telemetry(o.out / "controller.rrd", o.run_id, viewer=o.viewer, names={
            "timing/controller": ["wake jitter", "measurement age", "compute"],
            "controller/mode": ["mode frequency (Hz)", "mode damping (%)"],
            "controller/validity": ["model in service", "identifier's estimate"]})
        self.writer = ProgressWriter(self.telemetry, self._write_stats)
        self.decoder = FrameDecoder(KIND_MEAS)
        self.event_decoder = FrameDecoder(KIND_EVENT)
        # mlockall first (it takes seconds), SCHED_FIFO and pinning just before the loop:
        # Zenoh's threads, started in between, keep the normal policy and every CPU
        o.warnings += realtime_setup(None, None, o.lock_memory)
        return guarded("controller", o.session, self._session, self.finish)

    def _session(self, session: zenoh.Session) -> None:
        o = self.o
        self.ctrl_pub = realtime_publisher(session, self.keys.ctrl, lossless=o.mode == "lockstep")
        measurements = NewestFrame(session, self.keys.meas, self.decoder,
                                   keep_all=o.mode == "lockstep")
        emulator = PeerWatch(session, self.keys.alive("emulator"))
        events = session.declare_subscriber(self.keys.event, self._on_event)
        warm_up_kernels(o.addon)
        o.warnings += realtime_setup(o.priority, o.cpu, False)
        for w in o.warnings:
            print(f"controller: warning: {w}", flush=True)
        prepare_loop()
        # the emulator starts on this token: ready only now (kernels loaded, real-time set,
        # GC frozen); earlier, the first half second of measurements queued behind all that
        token = session.liveliness().declare_token(self.keys.alive("controller"))
        print(f"controller: {o.mode}, Ts {o.ts * 1e3:g} ms, deadline "
              f"{o.deadline * 1e3:g} ms; waiting for measurements on {o.prefix}", flush=True)
        wait_for(measurements.arrived, o.wait_peer_s, "measurement", self.stop)
        self._controller_for(measurements.newest)
        self.started_ns = time.monotonic_ns()
        while True:
            if o.mode == "lockstep":
                self._run_lockstep(measurements, emulator)
            else:
                self._run_realtime(measurements, emulator)
            if not self._emulator_came_back(measurements):
                break
        token.undeclare()
        events.undeclare()
        measurements.undeclare()

    def _on_event(self, sample: zenoh.Sample) -> None:
        frame = self.event_decoder.decode(sample.payload.to_bytes())
        if frame is not None and frame.code == EVENT_STOP:
            self.emulator_stopped = True

    def _emulator_came_back(self, measurements: NewestFrame) -> bool:
        """After the loop ended: wait for a restarted emulator and start over on it, unless
        the run ended (stop signal, duration, the emulator's stop event)."""
        o = self.o
        elapsed = (time.monotonic_ns() - self.started_ns) / 1e9
        if (self.stop.is_set() or self.emulator_stopped
                or (o.duration is not None and elapsed >= o.duration)):
            return False
        print(f"controller: the emulator vanished without stopping; waiting up to "
              f"{o.wait_peer_s:g} s for it to come back", flush=True)
        measurements.clear()
        self.decoder.restart()
        self.event_decoder.restart()
        try:
            wait_for(measurements.arrived, o.wait_peer_s, "restarted emulator", self.stop)
        except PeerMissingError:
            return False
        self.ctl.reset()
        self.last_status = -1
        self.silent_stop = False
        self.emulator_restarts += 1
        wall_s = (time.monotonic_ns() - self.started_ns) / 1e9
        self.telemetry.note("events/controller", measurements.newest.plant_time, wall_s,
                            f"emulator restart #{self.emulator_restarts}: identifier reset")
        print(f"controller: emulator back (restart #{self.emulator_restarts}); identifier "
              f"reset", flush=True)
        return True

    def _over(self, emulator: PeerWatch, measurements: NewestFrame) -> bool:
        if self.stop.is_set() or emulator.gone.is_set():
            return True
        silence = (time.monotonic_ns() - measurements.arrived_ns) / 1e9
        limit = self.o.wait_peer_s if self.o.mode == "lockstep" else SILENCE_S
        if silence > limit:
            self.silent_stop = True
            return True
        elapsed = (time.monotonic_ns() - self.started_ns) / 1e9
        return self.o.duration is not None and elapsed >= self.o.duration

    def _run_lockstep(self, measurements: NewestFrame, emulator: PeerWatch) -> None:
        while not self._over(emulator, measurements):
            try:
                frame = measurements.queue.get(timeout=0.05)
            except queue.Empty:
                continue
            wall = (time.monotonic_ns() - self.started_ns) / 1e9
            self._answer(frame, wall)
            self.cycles += 1
            self._maybe_flush()

    def _run_realtime(self, measurements: NewestFrame, emulator: PeerWatch) -> None:
        o = self.o
        ts_ns = round(o.ts * 1e9)
        lead_ns = round(SAMPLE_LEAD_S * 1e9)
        wait_ns = round(o.deadline * SAMPLE_WAIT_SHARE * 1e9)
        tolerance_ns = round(REPHASE_TOLERANCE_S * 1e9)
        first = measurements.newest_sample
        while first is None and not self._over(emulator, measurements):
            time.sleep(0.0005)  # phase on a sample instant of the plant
            first = measurements.newest_sample
        if first is None:
            return
        # the grid: wake SAMPLE_LEAD_S before the emulator publishes a sample measurement
        # (same host: the same monotonic clock), then wait for that very frame
        clock = PacingClock(o.ts)
        periods = (time.monotonic_ns() - first.send_ns) // ts_ns + 1
        clock.start(first.send_ns - lead_ns + (periods - 1) * ts_ns)
        used_seq = -1
        deadline_ns = o.deadline * 1e9
        while not self._over(emulator, measurements):
            late = clock.wait()
            woke = clock.deadline_ns()
            self.jitter.add(late / 1e3)
            self.cycles += 1
            # this period's sample frame: sent after the middle of the previous period
            since_ns = woke + lead_ns - ts_ns // 2

            def sampled(since_ns=since_ns) -> bool:
                frame = measurements.newest_sample
                return frame is not None and frame.send_ns >= since_ns

            if measurements.wait_until(sampled, woke + wait_ns):
                frame = measurements.newest_sample
            else:
                self.late_samples += 1
                frame = measurements.newest  # no sample in time: the newest there is
                if (frame is None or frame.seq <= used_seq) and measurements.wait_until(
                        sampled, woke + ts_ns // 2):
                    # nothing newer (a plant that publishes only its samples): answer the
                    # late sample late, a counted deadline miss, rather than skip it (a
                    # skipped sample shifts the identifier's history: the SISO plant
                    # diverged after about 30 s of host stalls that way)
                    frame = measurements.newest_sample
            if frame is None or frame.seq <= used_seq:
                self.stale += 1
            else:
                used_seq = frame.seq
                self._cycle(frame, late, woke, deadline_ns)
            self._follow_phase(clock, measurements.newest_sample, woke + lead_ns, ts_ns,
                               tolerance_ns)
            self._maybe_flush()

    def _cycle(self, frame: Frame, late_ns: int, woke_ns: int, deadline_ns: float) -> None:
        start = time.monotonic_ns()
        self.age.add((start - frame.send_ns) / 1e3)
        computed, published = self._answer(frame, (start - self.started_ns) / 1e9)
        self.compute.add((computed - start) / 1e3)
        self.publish.add((published - computed) / 1e3)
        self.deadline.add(published - woke_ns > deadline_ns)
        self.telemetry.add("timing/controller", frame.plant_time,
                           (start - self.started_ns) / 1e9,
                           (late_ns / 1e3, (start - frame.send_ns) / 1e3,
                            (computed - start) / 1e3))

    def _follow_phase(self, clock: PacingClock, sample: Frame | None, expected_ns: int,
                      ts_ns: int, tolerance_ns: int) -> None:
        """Keep the grid on the plant's sample instants: an emulator that re-anchored after
        an overrun (or a restarted one) publishes them at another phase of the period; the
        grid moves later by that offset (modulo Ts), counted in ``rephases``."""
        if sample is None:
            return
        shift = phase_shift_ns(sample.send_ns, expected_ns, ts_ns, tolerance_ns)
        if shift:
            clock.shift(shift)
            self.rephases += 1

    def _maybe_flush(self) -> None:
        """Once a second, right after a cycle's control went out (the next sample is most of
        a period away): the recording's buffers and the stats file, on this thread."""
        if self.cycles % max(1, round(1.0 / self.o.ts)) == 0:
            self.writer.request()
            self.writer.write_all()

    def _write_stats(self) -> None:
        # counters only: percentiles of the whole run cost milliseconds, fine once at the end
        write_json(self.o.out / "controller-stats.json", self.summary(timing=False))

    def summary(self, timing: bool = True) -> dict:
        """The stats file's content; ``timing=False`` (the in-run updates) skips percentiles."""
        o = self.o
        ctl = self.ctl
        return {
            "role": "controller", "run_id": o.run_id, "mode": o.mode, "ts_s": o.ts,
            "deadline_s": o.deadline, "cycles": self.cycles, "controls_published": self.ctrl_seq,
            "deadline": self.deadline.summary(),
            "timing": {"wake_jitter": self.jitter.summary(),
                       "measurement_age": self.age.summary(),
                       "compute": self.compute.summary(),
                       "publish": self.publish.summary()} if timing else {},
            "frames": {**self.decoder.counters(), "stale": self.stale,
                       "late_samples": self.late_samples},
            "rephases": self.rephases,
            "emulator_restarts": self.emulator_restarts,
            "controller": None if ctl is None else {
                "layout": self.layout, "addon": o.addon, "status": ctl.status,
                "state_changes": self.state_changes, "counters": ctl.counters,
                "theta": [float(v) for v in ctl.theta], "alpha": ctl.alpha,
                "mode": dict(zip(("freq_hz", "damping_ratio"), map(float, ctl.mode),
                                 strict=True)),
                "validity": [float(v) for v in ctl.validity],
                "model_in": None if o.model_in is None else str(o.model_in),
                "model_out": self.saved_model},
            "stopped_by": self.stop.signal_name or ("emulator silent" if self.silent_stop
                                                    else "end"),
            "realtime_warnings": o.warnings,
        }

    def _save_model(self) -> None:
        """``--model-out``: the self-tuning add-on's model in service at the end, if any."""
        o = self.o
        if o.model_out is None or self.ctl is None or self.layout != LAYOUT_TWO_AREA:
            return
        if o.addon != "pi+st" or not self.ctl.in_service:
            print(f"controller: warning: no self-tuning model in service to write to "
                  f"{o.model_out}", flush=True)
            return
        save_model(self.ctl.model(), o.model_out, run_id=o.run_id,
                   made_by="upfc-hil controller --model-out")
        self.saved_model = str(o.model_out)

    def finish(self) -> None:
        self._save_model()
        summary = self.summary()
        try:
            write_json(self.o.out / "controller-stats.json", summary)
        finally:
            self.telemetry.close()
        print(format_table({"controller": summary}), flush=True)
