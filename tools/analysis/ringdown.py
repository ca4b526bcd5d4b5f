"""Modal estimation of a sampled ringdown by the matrix pencil method (Hua & Sarkar, 1990).

The studies need the frequency and damping of the inter-area mode from a simulated or measured
tie-line power, not from a linearisation; a ringdown fit is the measurement-side counterpart of
``upfc-hil modes``. The window's signal is modelled as a sum of complex exponentials,

    x(t) ~ mean + sum_i R_i exp(s_i (t - t_start)),

whose poles s_i come from the matrix pencil of a Hankel matrix of the samples and whose residues
R_i come from least squares. Conjugate pole pairs are reported as one damped cosine,
``amplitude * exp(sigma (t - t_start)) * cos(omega (t - t_start) + phase)``; real poles as
aperiodic terms.

Steps and choices:

* The window mean is removed first (``detrend=True``): a large operating point (P78 is hundreds
  of MW around a swing of tens) would otherwise take the largest singular value, and the relative
  order threshold would be measured against the offset instead of the oscillation. Whatever
  offset remains (a ringdown settling away from the window mean) is a real pole at rate ~0 and
  shows up in ``aperiodic``.
* Long, fast records are block-averaged by an integer factor to about ``target_rate_hz``
  (50 Hz: 20 samples a cycle at 2.5 Hz). At 1 kHz every pole of interest would sit within
  0.02 rad of z = 1, which conditions the pencil badly, and the Hankel SVD would cost seconds
  to minutes. The block average is an FIR filter with nulls at multiples of the new rate, the
  frequencies that would alias onto the low-frequency band; its exact gain at each pole is divided
  out of the residues, so amplitudes and phases refer to the original samples.
* The pencil parameter is L = N/3 (Hua & Sarkar recommend N/3 to N/2 for noise), capped at
  ``MAX_PENCIL`` to bound the SVD cost on long windows.
* The model order is the number of singular values above both ``sv_threshold`` times the largest
  and ``noise_factor`` times the noise floor (the median of the smaller half of the singular
  values, which the model never uses since the order is at most L/2). The relative threshold
  alone cannot tell noise from signal, so a noisy record without an oscillation would otherwise
  get noise modes; white noise puts its largest Hankel singular value at about 2.5 (at most ~4)
  times that floor.
"""

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

INTER_AREA_BAND_HZ = (0.3, 0.7)
"""Where the inter-area mode lies in every condition and setting (paper: 0.43-0.58 Hz; the
linearised plant's, open loop and closed with each law: 0.40-0.55 Hz). 0.2-0.8 Hz let in the
transient a saturated add-on leaves in the window: II-C under pi+st fitted a 0.76 Hz, 29 %
component with more energy than the inter-area mode (0.457 Hz, 13.3 %; the closed loop's
eigenvalue 0.444 Hz, 14.2 %), which no eigenvalue of the closed loop has."""
WINDOW_DELAY_S = 0.5
"""A study's analysis window opens this long after the disturbance is over (a fault
cleared)."""
MIN_SAMPLES = 20
"""Fewest samples a window may hold: a handful of samples cannot separate modes from noise."""
UNIFORM_TOLERANCE = 1e-3
"""Largest relative deviation of a time step from the median step (CSV rounding is ~1e-6)."""
DEFAULT_SV_THRESHOLD = 1e-3
"""Relative singular-value threshold: a 60 dB dynamic range ("three significant digits")."""
DEFAULT_NOISE_FACTOR = 6.0
"""Singular values must exceed this many times the noise floor (white noise reaches ~4)."""
DEFAULT_MAX_ORDER = 40
"""Most exponentials in the model (20 oscillatory modes), before the L/2 cap."""
DEFAULT_TARGET_RATE_HZ = 50.0
"""Decimate to about this rate; well above the 0.1-2.5 Hz electromechanical band."""
MAX_PENCIL = 400
"""Largest pencil parameter L: the SVD costs O(N L^2)."""
_MIN_DECIMATED = 100
"""Decimate only as far as this many samples remain."""
_N_SINGULAR_REPORTED = 20


class RingdownError(ValueError):
    """Bad input to the ringdown analysis: the message says what is wrong."""


@dataclass(frozen=True)
class RingdownMode:
    """One damped cosine ``amplitude exp(sigma t) cos(2 pi freq_hz t + phase_rad)``, t from the
    window start."""

    freq_hz: float
    damping_ratio: float
    """A fraction (not %): -sigma / |s|; negative for a growing oscillation."""
    amplitude: float
    """Peak amplitude of the real cosine at the window start (2 |R| of the pole pair)."""
    phase_rad: float
    """Phase of the cosine at the window start."""

    def as_dict(self) -> dict:
        """The keys of ``upfc-hil modes --json`` for frequency and damping, plus the residue."""
        return {"freq_hz": self.freq_hz, "damping_ratio": self.damping_ratio,
                "amplitude": self.amplitude, "phase_rad": self.phase_rad}


@dataclass(frozen=True)
class RingdownFit:
    """The modes of one window and how well the model explains it."""

    modes: list[RingdownMode]
    """Oscillatory modes, by frequency ascending (``by_amplitude`` for the strongest first). A
    sequence alternating every (decimated) sample is a mode at the Nyquist frequency."""
    order: int
    """Number of complex exponentials in the model (a pair counts two)."""
    snr_db: float
    """20 log10(||x - mean x|| / ||x - xhat||) over the window's original samples (the residual
    is floored at machine epsilon, so at most ~313 dB)."""
    singular_values: list[float]
    """The largest Hankel singular values, divided by the first (at most 20)."""
    n_samples: int
    """Original samples analysed (the window, less any tail that does not fill a block)."""
    sample_time_s: float
    """Original sample time (mean step over the window)."""
    decimation: int
    """Block-average factor; the pencil ran at sample time ``decimation * sample_time_s``."""
    t_start_s: float
    t_end_s: float
    aperiodic: list[dict] = field(default_factory=list)
    """Real exponentials ``amplitude exp(rate_per_s (t - t_start))``, largest |amplitude|
    first; keys ``rate_per_s``, ``time_constant_s`` (-1/rate, None at rate 0), ``amplitude``
    (signed)."""

    def by_amplitude(self) -> list[RingdownMode]:
        """Oscillatory modes, largest amplitude at the window start first."""
        return sorted(self.modes, key=lambda m: m.amplitude, reverse=True)

    def energy(self, mode: RingdownMode) -> float:
        """The mode's energy over the window, integral of its squared envelope / 2: a heavily
        damped transient can start larger than the mode that swings through the window."""
        duration = self.t_end_s - self.t_start_s
        omega = 2.0 * math.pi * mode.freq_hz
        zeta = min(mode.damping_ratio, 1.0 - 1e-12)
        sigma = zeta * omega / math.sqrt(1.0 - zeta * zeta)
        if abs(sigma) * duration < 1e-9:
            return 0.5 * mode.amplitude ** 2 * duration
        return mode.amplitude ** 2 * -math.expm1(-2.0 * sigma * duration) / (4.0 * sigma)

    def by_energy(self) -> list[RingdownMode]:
        """Oscillatory modes, most energy in the window first."""
        return sorted(self.modes, key=self.energy, reverse=True)

    def as_dict(self) -> dict:
        """JSON-ready: ``{"modes": [...], "fit": {...}}``."""
        return {"modes": [m.as_dict() for m in self.modes],
                "fit": {"order": self.order, "snr_db": self.snr_db,
                        "singular_values": list(self.singular_values),
                        "n_samples": self.n_samples, "sample_time_s": self.sample_time_s,
                        "decimation": self.decimation, "t_start_s": self.t_start_s,
                        "t_end_s": self.t_end_s, "aperiodic": [dict(a) for a in self.aperiodic]}}


def require_oscillation(fit: RingdownFit) -> list[RingdownMode]:
    """The fit's oscillatory modes; a record without one is an error, never a made-up mode."""
    if not fit.modes:
        raise RingdownError(
            f"no oscillation found in {fit.t_start_s:g}-{fit.t_end_s:g} s (model order "
            f"{fit.order}, {len(fit.aperiodic)} aperiodic terms)")
    return fit.modes


def dominant_mode(fit: RingdownFit, f_min: float = 0.1, f_max: float = 2.5) -> RingdownMode:
    """The mode with the most energy in the window between f_min and f_max Hz: the inter-area
    mode of P78 is the swing of the tie-line power that lasts, in the electromechanical band.
    (Ranking by start amplitude picked a 69 %-damped transient over the 6 % mode of a pi+st
    run whose response has a staircase from the add-on's switching.)"""
    modes = require_oscillation(fit)
    for mode in fit.by_energy():
        if f_min <= mode.freq_hz <= f_max:
            return mode
    found = ", ".join(f"{m.freq_hz:.3g}" for m in modes)
    raise RingdownError(f"no oscillation between {f_min:g} and {f_max:g} Hz (found at {found} Hz)")


def analyse(t: np.ndarray, x: np.ndarray, *, start: float | None = None,
            end: float | None = None, max_order: int | None = None,
            sv_threshold: float = DEFAULT_SV_THRESHOLD,
            noise_factor: float = DEFAULT_NOISE_FACTOR, detrend: bool = True,
            target_rate_hz: float = DEFAULT_TARGET_RATE_HZ) -> RingdownFit:
    """Fit the window [start, end] s of the uniformly sampled x(t) by the matrix pencil.

    ``max_order`` caps the number of exponentials (default 40, and never above L/2);
    ``noise_factor=0`` turns the noise-floor test off; ``detrend=False`` models any offset as a
    rate-0 exponential instead of removing the mean first.
    """
    if not 0.0 < sv_threshold < 1.0:
        raise RingdownError(f"sv_threshold must be in (0, 1), got {sv_threshold}")
    if not noise_factor >= 0.0:
        raise RingdownError(f"noise_factor must be >= 0, got {noise_factor}")
    if max_order is not None and max_order < 1:
        raise RingdownError(f"max_order must be at least 1, got {max_order}")
    if not 0.0 < target_rate_hz < math.inf:
        raise RingdownError(f"target_rate_hz must be positive, got {target_rate_hz}")
    t, x = _as_series(t, x)
    first, last = _window(t, start, end)
    n = last - first
    dt = (t[last - 1] - t[first]) / (n - 1)
    q = _decimation(dt, n, target_rate_hz)
    n_used = (n // q) * q
    tw = t[first:first + n_used] - t[first]
    xw = x[first:first + n_used]
    scale = 1e-12 * np.max(np.abs(xw))
    if np.ptp(xw) <= scale:
        raise RingdownError(f"no variation: the signal is constant ({xw[0]:g}) in the window")
    offset = float(np.mean(xw)) if detrend else 0.0
    y = (xw - offset).reshape(-1, q).mean(axis=1)
    if np.ptp(y) <= scale:
        raise RingdownError(f"no variation left after averaging blocks of {q} samples: the "
                            f"signal varies only at {1.0 / (q * dt):g} Hz or faster")
    dt_pencil = q * dt

    L = min(y.size // 3, MAX_PENCIL)
    hankel = np.lib.stride_tricks.sliding_window_view(y, L + 1)
    _, sv, vh = np.linalg.svd(hankel, full_matrices=False)
    rel = sv / sv[0]
    floor = noise_factor * float(np.median(rel[rel.size // 2:]))
    cap = min(max_order or DEFAULT_MAX_ORDER, L // 2)
    order = min(int(np.count_nonzero(rel > max(sv_threshold, floor))), cap)

    z = s = np.zeros(0, dtype=complex)
    residues = np.zeros(0, dtype=complex)
    if order:
        v = vh[:order]
        shift = np.linalg.lstsq(v[:, :-1].T, v[:, 1:].T, rcond=None)[0].T
        z = np.linalg.eigvals(shift).astype(complex)
        z = np.where(np.abs(z) < 1e-300, 1e-300, z)  # a pole at z = 0: decays within a sample
        s = _poles(z, dt_pencil)
        vandermonde = np.exp(np.outer(np.arange(y.size) * dt_pencil, s))
        c = np.linalg.lstsq(vandermonde, y.astype(complex), rcond=None)[0]
        gain = np.exp(np.outer(s, np.arange(q) * dt)).mean(axis=1)
        residues = c / gain

    xhat = offset + (np.exp(np.outer(tw, s)) @ residues).real
    signal = float(np.linalg.norm(xw - np.mean(xw)))
    residual = max(float(np.linalg.norm(xw - xhat)), np.finfo(float).eps * signal)
    modes, aperiodic = _split(z, s, residues)
    return RingdownFit(
        modes=modes, order=order, snr_db=20.0 * math.log10(signal / residual),
        singular_values=[float(r) for r in rel[:_N_SINGULAR_REPORTED]], n_samples=n_used,
        sample_time_s=float(dt), decimation=q, t_start_s=float(t[first]),
        t_end_s=float(t[first + n_used - 1]), aperiodic=aperiodic)


def load_csv_column(path: str | Path, column: str,
                    time_column: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) from a comma-separated file with a header row, such as ``run.csv``.

    The time column is ``time_column``, else ``t``, else ``time``, else the first column. Time
    must be finite, strictly increasing and uniform, since the pencil assumes one sample step.
    """
    path = Path(path)
    if not path.is_file():
        raise RingdownError(f"no such file: {path}")
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = [name.strip() for name in next(reader, [])]
        if not header:
            raise RingdownError(f"{path}: empty file, expected a header row")
        if time_column is None:
            time_column = next((c for c in ("t", "time") if c in header), header[0])
        for name in (time_column, column):
            if name not in header:
                raise RingdownError(f"{path}: no column {name!r}; available: "
                                    f"{', '.join(header)}")
        picks = [(header.index(time_column), time_column), (header.index(column), column)]
        rows: list[list[float]] = []
        for row in reader:
            if not row:
                continue
            if len(row) != len(header):
                raise RingdownError(f"{path}: line {reader.line_num} has {len(row)} fields, "
                                    f"the header has {len(header)}")
            rows.append([_number(row[i], path, reader.line_num, name) for i, name in picks])
    if len(rows) < 2:
        raise RingdownError(f"{path}: too short, {len(rows)} data rows")
    data = np.array(rows)
    _check_time(data[:, 0])
    return data[:, 0], data[:, 1]


def format_table(fit: RingdownFit) -> str:
    """The modes as a table, then the aperiodic terms and one line on the fit."""
    lines = [f"  {'freq (Hz)':>9}  {'damping (%)':>11}  {'amplitude':>10}  {'phase (rad)':>11}"]
    lines += [f"  {m.freq_hz:9.3f}  {100 * m.damping_ratio:11.2f}  {m.amplitude:10.4g}  "
              f"{m.phase_rad:11.3f}" for m in fit.modes]
    if not fit.modes:
        lines.append("  (no oscillatory mode)")
    for term in fit.aperiodic:
        tau = term["time_constant_s"]
        tau_text = "inf" if tau is None else f"{tau:.4g}"
        lines.append(f"  aperiodic: rate {term['rate_per_s']:.4g} 1/s (time constant "
                     f"{tau_text} s), amplitude {term['amplitude']:.4g}")
    lines.append(f"fit: order {fit.order}, SNR {fit.snr_db:.1f} dB, window {fit.t_start_s:g}-"
                 f"{fit.t_end_s:g} s ({fit.n_samples} samples at {fit.sample_time_s:g} s, "
                 f"decimated by {fit.decimation})")
    return "\n".join(lines)


def _as_series(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    try:
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RingdownError(f"t and x must be numeric arrays: {exc}") from None
    if t.ndim != 1 or x.ndim != 1:
        raise RingdownError(f"t and x must be 1-D, got shapes {t.shape} and {x.shape}")
    if t.size != x.size:
        raise RingdownError(f"t and x differ in length: {t.size} and {x.size}")
    if t.size < MIN_SAMPLES:
        raise RingdownError(f"too short: {t.size} samples, need at least {MIN_SAMPLES}")
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise RingdownError(f"x has a non-finite value ({x[bad[0]]}) at index {bad[0]}")
    _check_time(t)
    return t, x


def _check_time(t: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise RingdownError(f"time has a non-finite value ({t[bad[0]]}) at index {bad[0]}")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        i = bad[0] + 1
        raise RingdownError(f"time is not strictly increasing at index {i} "
                            f"({t[i - 1]:g} then {t[i]:g})")
    median = float(np.median(steps))
    deviation = np.abs(steps - median) / median
    i = int(np.argmax(deviation))
    if deviation[i] > UNIFORM_TOLERANCE:
        raise RingdownError(f"non-uniform sampling: the step after index {i} is {steps[i]:g} s, "
                            f"the median step {median:g} s")


def _window(t: np.ndarray, start: float | None, end: float | None) -> tuple[int, int]:
    """Index range [first, last) of the window; bounds may overshoot the data by one step."""
    step = float(np.median(np.diff(t)))
    lo = t[0] if start is None else float(start)
    hi = t[-1] if end is None else float(end)
    if lo < t[0] - step or lo > t[-1] or hi > t[-1] + step or hi < t[0]:
        raise RingdownError(f"window {lo:g}-{hi:g} s is outside the data {t[0]:g}-{t[-1]:g} s")
    if not lo < hi:
        raise RingdownError(f"empty window: start {lo:g} s is not before end {hi:g} s")
    tolerance = 1e-6 * step
    first = int(np.searchsorted(t, lo - tolerance, side="left"))
    last = int(np.searchsorted(t, hi + tolerance, side="right"))
    if last - first < MIN_SAMPLES:
        raise RingdownError(f"too short: the window {lo:g}-{hi:g} s holds {last - first} samples, "
                            f"need at least {MIN_SAMPLES}")
    return first, last


def _decimation(dt: float, n: int, target_rate_hz: float) -> int:
    """Integer block length bringing the rate down to about the target, keeping enough samples."""
    by_rate = math.floor((1.0 + 1e-6) / (dt * target_rate_hz))
    return max(1, min(by_rate, n // _MIN_DECIMATED))


def _poles(z: np.ndarray, dt: float) -> np.ndarray:
    """s = ln(z) / dt, with +pi/dt for a negative real z (a sequence alternating each sample)."""
    angle = np.where((z.imag == 0.0) & (z.real < 0.0), math.pi, np.angle(z))
    return (np.log(np.abs(z)) + 1j * angle) / dt


def _split(z: np.ndarray, s: np.ndarray,
           residues: np.ndarray) -> tuple[list[RingdownMode], list[dict]]:
    """Oscillatory modes (one per conjugate pair, plus any pole at the Nyquist frequency, a
    negative real z) and aperiodic terms (positive real z)."""
    modes = []
    aperiodic: list[dict[str, Any]] = []
    for zi, pole, residue in zip(z, s, residues, strict=True):
        if zi.imag < 0.0:
            continue  # the conjugate of a pair, reported through its partner
        if zi.imag == 0.0 and zi.real > 0.0:
            rate = float(pole.real)
            aperiodic.append({"rate_per_s": rate,
                              "time_constant_s": -1.0 / rate if rate != 0.0 else None,
                              "amplitude": float(residue.real)})
            continue
        amplitude = 2.0 * abs(residue) if zi.imag > 0.0 else abs(residue)
        modes.append(RingdownMode(freq_hz=float(pole.imag / (2.0 * math.pi)),
                                  damping_ratio=float(-pole.real / abs(pole)),
                                  amplitude=float(amplitude),
                                  phase_rad=float(np.angle(residue))))
    modes.sort(key=lambda m: m.freq_hz)
    aperiodic.sort(key=lambda a: abs(a["amplitude"]), reverse=True)
    return modes, aperiodic


def _number(cell: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise RingdownError(f"{path}: line {line}, column {column!r}: not a number: "
                            f"{cell.strip()!r}") from None
    if not math.isfinite(value):
        raise RingdownError(f"{path}: line {line}, column {column!r}: not finite: {cell.strip()!r}")
    return value
