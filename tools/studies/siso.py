"""The paper's SISO test (Section III-C, Figs. 6-8) as a batch study.

The unstable plant of eq. (21) under the self-tuning controller, a +-0.1 reference switching
every second, white equation noise; everything docs/CONTROLLER-SPEC.md sections 6 and 10 fix.
Runs as fast as the machine allows (batch mode: no clock, no transport).
"""

import json
import math
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bridge.entities import SISO_STUDY, legends
from bridge.recording import save_columns
from bridge.wire import LAYOUT_SISO, SAMPLE_TIME_S
from controller import SelfTuningController
from controller.pole_shift import pole_shift_gains
from controller.profiles import addon_profile
from controller.self_tuning import theta_names
from emulator.siso_rig import SisoRig
from tools.analysis.figures import pyplot
from tools.drivers.stepping import ClosedLoop

NA = 3
"""Order of A-hat and of B-hat: the third-order model of docs/CONTROLLER-SPEC.md 6 (na = nb)."""
THETA_NAMES = tuple(theta_names(NA, NA))
POLE_TIMES_S = (1.0, 10.0, 30.0, math.inf)
"""Instants of the Fig. 8 snapshots: early, identified, converged, and the last sample."""


@dataclass(frozen=True)
class SisoCase:
    """One SISO run; defaults are the spec's reference configuration (docs/CONTROLLER-SPEC.md 6,
    7.4a, 9)."""

    duration: float = 60.0
    seed: int = 1
    ts: float = SAMPLE_TIME_S
    switch_every: int = 50
    ref_amp: float = 0.1
    noise_std: float = 0.001
    u_limit: float = addon_profile(LAYOUT_SISO)["u_max"]
    alpha_min: float = addon_profile(LAYOUT_SISO)["alpha_min"]
    diverge_limit: float = 1e3
    controller: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.duration > 0 and self.ts > 0):
            raise ValueError("duration and ts must be positive")
        if self.switch_every < 1:
            raise ValueError("switch_every must be at least 1 sample")
        if not (self.noise_std >= 0 and self.u_limit > 0 and self.diverge_limit > 0):
            raise ValueError("noise_std >= 0, u_limit > 0 and diverge_limit > 0 are required")

    @property
    def n_samples(self) -> int:
        return round(self.duration / self.ts)


@dataclass
class SisoRun:
    """Trajectories (one row a sample) and the summary of one run."""

    case: SisoCase
    t: np.ndarray
    y: np.ndarray
    y_ref: np.ndarray
    u: np.ndarray
    alpha: np.ndarray
    alpha_lo: np.ndarray
    alpha_hi: np.ndarray
    active: np.ndarray
    theta: np.ndarray
    theta_true: np.ndarray
    summary: dict


def run_siso(case: SisoCase) -> SisoRun:
    """Close the loop on the paper's plant and measure identification and tracking."""
    n = case.n_samples
    rig = SisoRig(n, case.seed, case.ts, case.switch_every, case.ref_amp, case.noise_std)
    params = {"alpha_min": case.alpha_min, **case.controller}
    ctl = SelfTuningController(na=NA, nb=NA, u_min=-case.u_limit, u_max=case.u_limit, **params)
    y = np.full(n, np.nan)
    u = np.full(n, np.nan)
    alpha = np.full(n, np.nan)
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    active = np.zeros(n, dtype=bool)
    theta = np.full((n, 6), np.nan)

    def admit(k: int, inputs: tuple) -> bool:
        y[k] = inputs[0]
        return abs(y[k]) <= case.diverge_limit

    def sampled(k: int, _inputs: tuple, control: float) -> None:
        u[k] = control
        alpha[k] = ctl.alpha
        active[k] = ctl.status == "active"
        lo[k], hi[k] = ctl.alpha_bounds
        theta[k] = ctl.theta

    loop = ClosedLoop(rig, ctl, np.empty((n, 0)), columns=rig.recording(()), admit=admit,
                      sampled=sampled)
    started = time.perf_counter()
    stable = loop.run(n)
    wall = time.perf_counter() - started
    run = SisoRun(case, np.arange(n) * case.ts, y, rig.y_ref, u, alpha, lo, hi, active, theta,
                  rig.plant.theta, {})
    run.summary = summarise(run, stable, ctl.counters)
    run.summary["wall_time_s"] = wall
    run.summary["real_time_factor"] = int(np.isfinite(u).sum()) * case.ts / wall
    return run


def _sample_at(run: SisoRun, seconds: float) -> int:
    """The sample ending ``seconds`` (the last one past the end; -1 before the first)."""
    return round(min(seconds, run.case.duration) / run.case.ts) - 1


def _param_error_at(run: SisoRun, seconds: float) -> float | None:
    k = _sample_at(run, seconds)
    if k < 0 or not np.all(np.isfinite(run.theta[k])):
        return None
    return float(np.linalg.norm(run.theta[k] - run.theta_true) / np.linalg.norm(run.theta_true))


def summarise(run: SisoRun, stable: bool, counters: dict) -> dict:
    """The figures the SISO test is judged by, plus what a reviewer needs to judge them."""
    case = run.case
    done = np.isfinite(run.u)
    tail = done & (run.t >= case.duration - 30.0) if case.duration > 30.0 else done
    on = run.active & done
    tol = 1e-12
    outside = on & ((run.alpha < run.alpha_lo - tol) | (run.alpha > run.alpha_hi + tol))
    final = run.theta[done][-1] if done.any() else np.full(6, np.nan)
    poles = np.roots(np.r_[1.0, final[:NA]]) if np.all(np.isfinite(final)) else np.zeros(0)
    return {
        "seed": case.seed,
        "duration_s": case.duration,
        "n_samples": case.n_samples,
        "samples_run": int(done.sum()),
        "stable": bool(stable),
        "max_abs_y": float(np.nanmax(np.abs(run.y))),
        "param_error_1s": _param_error_at(run, 1.0),
        "param_error_10s": _param_error_at(run, 10.0),
        "param_error_end": _param_error_at(run, case.duration),
        "tracking_rms_last_30s": float(np.sqrt(np.mean((run.y[tail] - run.y_ref[tail]) ** 2))),
        "max_abs_u": float(np.nanmax(np.abs(run.u))),
        "alpha_min_setting": case.alpha_min,
        "alpha_range": [float(np.min(run.alpha[on])), float(np.max(run.alpha[on]))]
        if on.any() else None,
        "alpha_median": float(np.median(run.alpha[on])) if on.any() else None,
        "alpha_outside_feasible": int(outside.sum()),
        "theta_final": [float(v) for v in final],
        "theta_true": [float(v) for v in run.theta_true],
        "identified_poles": _pairs(_by_modulus(poles)),
        "controller_counters": counters,
    }


def _by_modulus(z: np.ndarray) -> np.ndarray:
    """Roots in a reproducible order: by modulus, then imaginary part."""
    return z[np.lexsort((z.imag, np.abs(z)))]


def _pairs(z: np.ndarray) -> list[list[float]]:
    """Complex numbers as [re, im] pairs, the form JSON can hold."""
    return [[float(p.real), float(p.imag)] for p in z]


def _closed_loop_poles(a: np.ndarray, b: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Roots of A F + B G (B with its delay) in z; trailing near-zero terms are exact zeros.

    Without that trim np.roots resolves the multiple root at z = 0 only to about 1e-8
    (docs/CONTROLLER-SPEC.md 8: |T_k| <= 1e-12 max|T| counts as zero).
    """
    T = np.convolve(np.r_[1.0, a], np.r_[1.0, f]) + np.convolve(np.r_[0.0, b], g)
    k = T.size
    while k > 1 and abs(T[k - 1]) <= 1e-12 * np.max(np.abs(T)):
        k -= 1
    return _by_modulus(np.r_[np.roots(T[:k]), np.zeros(T.size - k)])


@dataclass(frozen=True)
class PoleSnapshot:
    """The z-plane poles of Fig. 8 at one sample (complex arrays, by modulus).

    ``open_loop``: roots of the identified A-hat. ``designed``: roots of A-hat F + B-hat G,
    which the law makes A-hat(alpha q^-1), i.e. alpha x open_loop and nb - 1 zeros.
    ``true_loop``: the true plant (21) closed with the same F and G.
    """

    sample: int
    t: float
    alpha: float
    open_loop: np.ndarray
    designed: np.ndarray
    true_loop: np.ndarray

    def to_json(self) -> dict:
        """The snapshot with its poles as [re, im] pairs, for siso.json and the reports."""
        return {"sample": self.sample, "t": self.t, "alpha": self.alpha,
                "open_loop": _pairs(self.open_loop), "designed": _pairs(self.designed),
                "true_loop": _pairs(self.true_loop)}


def pole_samples(run: SisoRun, times: Iterable[float] = POLE_TIMES_S) -> list[int]:
    """The samples ending ``times`` at which the law was designed, in order, once each.

    Instants before the law is on (warm-up), with a singular design or after a divergence
    have no F and G to look at and are left out.
    """
    samples = {_sample_at(run, t) for t in times}
    return sorted(k for k in samples if k >= 0 and run.active[k])


def pole_snapshots(run: SisoRun, samples: Iterable[int]) -> list[PoleSnapshot]:
    """Fig. 8 at ``samples``: identified, designed and true-plant closed-loop poles.

    F and G are redesigned from the recorded theta-hat and alpha with the controller's own
    kernel, so ``designed`` checks the design instead of restating it, and ``true_loop`` is the
    loop that really ran at that instant, frozen and unsaturated. Raises ValueError where the
    design is singular (``pole_samples`` leaves those out).
    """
    a_true, b_true = run.theta_true[:NA], run.theta_true[NA:]
    snapshots = []
    for k in samples:
        a, b = run.theta[k, :NA], run.theta[k, NA:]
        f, g = pole_shift_gains(a, b, run.alpha[k])
        snapshots.append(PoleSnapshot(
            int(k), float(run.t[k]), float(run.alpha[k]), _by_modulus(np.roots(np.r_[1.0, a])),
            _closed_loop_poles(a, b, f, g), _closed_loop_poles(a_true, b_true, f, g)))
    return snapshots


def sweep(seeds: range, **case_fields: Any) -> dict:
    """Run one case over several seeds; the aggregate the test is judged by."""
    summaries = [run_siso(SisoCase(seed=s, **case_fields)).summary for s in seeds]
    err10 = [s["param_error_10s"] for s in summaries]
    finite_err = [e for e in err10 if e is not None]
    rms = [s["tracking_rms_last_30s"] for s in summaries]
    return {
        "seeds": list(seeds),
        "stable": sum(s["stable"] for s in summaries),
        "param_error_10s_median": float(np.median(finite_err)) if finite_err else None,
        "param_error_10s_worst": max(finite_err) if len(finite_err) == len(err10) else None,
        "tracking_rms_last_30s_median": float(np.median(rms)),
        "tracking_rms_last_30s_worst": float(np.max(rms)),
        "alpha_outside_feasible": sum(s["alpha_outside_feasible"] for s in summaries),
        "max_abs_u": max(s["max_abs_u"] for s in summaries),
        "runs": summaries,
    }


def write_csv(run: SisoRun, path: Path) -> None:
    columns = {"t": run.t, "y": run.y, "y_ref": run.y_ref, "u": run.u, "alpha": run.alpha,
               "alpha_lo": run.alpha_lo, "alpha_hi": run.alpha_hi,
               "active": run.active.astype(float)}
    columns.update({name: run.theta[:, i] for i, name in enumerate(THETA_NAMES)})
    header = ",".join(columns)
    np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=header,
               comments="", fmt="%.10g")


def write_figure(run: SisoRun, path: Path) -> None:
    """The panels of the paper's Fig. 7: output and reference, alpha, a's, b's."""
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    axes[0].plot(run.t, run.y_ref, "k--", lw=1, label="reference $u_{ref}$")
    axes[0].plot(run.t, run.y, lw=1, label="plant output $y$")
    axes[0].set_ylabel("(a) output")
    axes[1].plot(run.t, run.alpha, lw=1, label=r"$\alpha$")
    axes[1].plot(run.t, run.alpha_lo, ":", lw=0.8, color="grey", label="feasible interval")
    axes[1].plot(run.t, run.alpha_hi, ":", lw=0.8, color="grey")
    axes[1].set_ylabel(r"(b) $\alpha$")
    for panel, offset in ((2, 0), (3, 3)):
        for i in range(3):
            line, = axes[panel].plot(run.t, run.theta[:, offset + i], lw=1,
                                     label=THETA_NAMES[offset + i])
            axes[panel].axhline(run.theta_true[offset + i], color=line.get_color(), ls="--",
                                lw=0.8)
    axes[2].set_ylabel("(c) a-parameters")
    axes[3].set_ylabel("(d) b-parameters")
    axes[3].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    fig.suptitle(f"SISO test plant (21) under CRLS + pole shift, seed {run.case.seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_pole_figure(snapshots: list[PoleSnapshot], seed: int, path: Path) -> None:
    """The paper's Fig. 8: open-loop (x), designed (o) and true-plant closed-loop (+) poles."""
    plt = pyplot()
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(9.5, 6))
    circle = np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 361))
    ax.plot(circle.real, circle.imag, color="grey", lw=0.8)
    kinds = [Line2D([], [], ls="", color="k", marker="x", label=r"open loop, identified $\hat A$"),
             Line2D([], [], ls="", color="k", marker="o", mfc="none",
                    label=r"designed, $\hat A(\alpha q^{-1})$"),
             Line2D([], [], ls="", color="k", marker="+", ms=9,
                    label="true plant (21) with the same F, G")]
    instants = []
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(snapshots)))
    for snap, colour in zip(snapshots, colours, strict=True):
        ax.scatter(snap.open_loop.real, snap.open_loop.imag, marker="x", color=colour, s=50)
        ax.scatter(snap.designed.real, snap.designed.imag, marker="o", facecolors="none",
                   edgecolors=colour, s=60)
        ax.scatter(snap.true_loop.real, snap.true_loop.imag, marker="+", color=colour, s=90)
        instants.append(Line2D([], [], ls="", marker="s", color=colour,
                               label=rf"t = {snap.t:.2f} s, $\alpha$ = {snap.alpha:.3f}"))
    ax.legend(handles=kinds + instants, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlim(-1.25, 1.25)
    ax.set_ylim(-1.25, 1.25)
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.axvline(0.0, color="grey", lw=0.5)
    ax.grid(alpha=0.3)
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(f"SISO test plant (21): poles in the z-plane (Fig. 8), seed {seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_recording(run: SisoRun, path: Path) -> None:
    """The trajectories as a Rerun recording on the plant-time timeline."""
    done = np.isfinite(run.u)
    save_columns(path, f"siso-seed{run.case.seed}", run.t[done], {
        "plant/output": np.column_stack([run.y[done], run.y_ref[done]]),
        # as the emulator records the SISO plant: its one input in both of the view's lines
        "plant/m_se": np.column_stack([run.u[done], run.u[done]]),
        "controller/alpha": np.column_stack([run.alpha[done], run.alpha_lo[done],
                                             run.alpha_hi[done]]),
        "controller/theta": run.theta[done],
    }, names={**legends(SISO_STUDY, siso=True), "controller/theta": list(THETA_NAMES)})


def write_outputs(run: SisoRun, out: Path,
                  pole_times: Iterable[float] = POLE_TIMES_S) -> dict[str, Path]:
    """siso.csv, siso.png, siso-poles.png, siso.rrd and siso.json in ``out``; returns the paths.

    siso.json is the summary plus the Fig. 8 poles at ``pole_times`` (see ``pole_samples``).
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"siso.{name}" for name in ("csv", "png", "rrd", "json")}
    paths["poles_png"] = out / "siso-poles.png"
    write_csv(run, paths["csv"])
    write_figure(run, paths["png"])
    snapshots = pole_snapshots(run, pole_samples(run, pole_times))
    write_pole_figure(snapshots, run.case.seed, paths["poles_png"])
    write_recording(run, paths["rrd"])
    summary = {**run.summary, "case": asdict(run.case),
               "poles": [snap.to_json() for snap in snapshots]}
    paths["json"].write_text(json.dumps(summary, indent=2) + "\n")
    return paths
