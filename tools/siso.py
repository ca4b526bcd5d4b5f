"""The paper's SISO test (Section III-C, Figs. 6-8) as a batch study.

The unstable plant of eq. (21) under the self-tuning controller, a +-0.1 reference switching
every second, white equation noise; everything SPEC-ST sections 6 and 10 fix. Runs as fast as
the machine allows (batch mode: no clock, no transport).
"""

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from bridge.recording import save_columns
from bridge.wire import LAYOUT_SISO
from controller import SelfTuningController
from controller.profiles import PROFILES
from emulator.siso_rig import SisoRig

THETA_NAMES = ("a1", "a2", "a3", "b1", "b2", "b3")


@dataclass(frozen=True)
class SisoCase:
    """One SISO run; defaults are the spec's reference configuration (SPEC-ST 6, 7.4a, 9)."""

    duration: float = 60.0
    seed: int = 1
    ts: float = 0.02
    switch_every: int = 50
    ref_amp: float = 0.1
    noise_std: float = 0.001
    u_limit: float = PROFILES[LAYOUT_SISO]["u_max"]
    alpha_min: float = PROFILES[LAYOUT_SISO]["alpha_min"]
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
    ctl = SelfTuningController(na=3, nb=3, u_min=-case.u_limit, u_max=case.u_limit, **params)
    y = np.full(n, np.nan)
    u = np.full(n, np.nan)
    alpha = np.full(n, np.nan)
    lo = np.full(n, np.nan)
    hi = np.full(n, np.nan)
    active = np.zeros(n, dtype=bool)
    theta = np.full((n, 6), np.nan)
    stable = True
    started = time.perf_counter()
    for k in range(n):
        y[k], y_ref_k, _ = rig.controller_inputs()
        if not abs(y[k]) <= case.diverge_limit:
            stable = False
            break
        u[k] = rig.u = ctl.step(y[k], y_ref_k)
        rig.step()
        alpha[k] = ctl.alpha
        active[k] = ctl.status == "active"
        lo[k], hi[k] = ctl.alpha_bounds
        theta[k] = ctl.theta
    wall = time.perf_counter() - started
    run = SisoRun(case, np.arange(n) * case.ts, y, rig.y_ref, u, alpha, lo, hi, active, theta,
                  rig.plant.theta, {})
    run.summary = summarise(run, stable, ctl.counters)
    run.summary["wall_time_s"] = wall
    run.summary["real_time_factor"] = int(np.isfinite(u).sum()) * case.ts / wall
    return run


def _param_error_at(run: SisoRun, seconds: float) -> float | None:
    k = min(round(seconds / run.case.ts), run.case.n_samples) - 1
    if k < 0 or not np.all(np.isfinite(run.theta[k])):
        return None
    return float(np.linalg.norm(run.theta[k] - run.theta_true) / np.linalg.norm(run.theta_true))


def summarise(run: SisoRun, stable: bool, counters: dict) -> dict:
    """The figures the issue asks for, plus what a reviewer needs to judge them."""
    case = run.case
    done = np.isfinite(run.u)
    tail = done & (run.t >= case.duration - 30.0) if case.duration > 30.0 else done
    on = run.active & done
    tol = 1e-12
    outside = on & ((run.alpha < run.alpha_lo - tol) | (run.alpha > run.alpha_hi + tol))
    final = run.theta[done][-1] if done.any() else np.full(6, np.nan)
    poles = np.roots(np.r_[1.0, final[:3]]) if np.all(np.isfinite(final)) else []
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
        "identified_poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=abs)],
        "controller_counters": counters,
    }


def sweep(seeds: range, **case_fields: object) -> dict:
    """Run one case over several seeds; the aggregate the issue's acceptance bar is about."""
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def write_recording(run: SisoRun, path: Path) -> None:
    """The trajectories as a Rerun recording on the plant-time timeline."""
    done = np.isfinite(run.u)
    save_columns(path, f"siso-seed{run.case.seed}", run.t[done], {
        "plant/output": np.column_stack([run.y[done], run.y_ref[done]]),
        "plant/m_se": run.u[done],
        "controller/alpha": np.column_stack([run.alpha[done], run.alpha_lo[done],
                                             run.alpha_hi[done]]),
        "controller/theta": run.theta[done],
    }, names={
        "plant/output": ["y", "y_ref"],
        "controller/alpha": ["alpha", "feasible low", "feasible high"],
        "controller/theta": list(THETA_NAMES),
    })


def write_outputs(run: SisoRun, out: Path) -> dict[str, Path]:
    """siso.csv, siso.png, siso.rrd and siso.json (the summary) in ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"siso.{name}" for name in ("csv", "png", "rrd", "json")}
    write_csv(run, paths["csv"])
    write_figure(run, paths["png"])
    write_recording(run, paths["rrd"])
    summary = {**run.summary, "case": asdict(run.case)}
    paths["json"].write_text(json.dumps(summary, indent=2) + "\n")
    return paths
