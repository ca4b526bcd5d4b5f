"""A plain-numpy self-tuning controller: the same algorithm, written the obvious way.

Written independently of the numba kernels (np.linalg.inv, np.roots, vectorised RLS), it is
the baseline of the benchmark's speed-up and a cross-check of the kernels in the tests.
It allocates freely and is not meant for a paced loop.
"""

import numpy as np

from controller import STConfig


def _prbs_chips(seed: int):
    """The same 16-bit LFSR as the kernel (x^16 + x^14 + x^13 + x^11 + 1), as a generator."""
    lfsr = seed
    while True:
        bit = (lfsr ^ (lfsr >> 2) ^ (lfsr >> 3) ^ (lfsr >> 5)) & 1
        lfsr = (lfsr >> 1) | (bit << 15)
        yield 1.0 if lfsr & 1 else -1.0


def _design_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sylvester matrix of eq. (14): shifted copies of [1, a] and [0, b] as columns."""
    na, nb = a.size, b.size
    m = na + nb - 1
    M = np.zeros((m, m))
    for j in range(nb - 1):
        M[j : j + na + 1, j] = np.r_[1.0, a]
    for j in range(na):
        M[j : j + nb, nb - 1 + j] = b
    return M


def _real_roots(coefficients_ascending: np.ndarray, lo: float, hi: float) -> list[float]:
    poly = np.polynomial.Polynomial(coefficients_ascending).trim()
    if poly.degree() < 1:
        return []
    roots = poly.roots()
    real = roots[np.abs(roots.imag) <= 1e-9 * (1.0 + np.abs(roots.real))].real
    return [float(r) for r in real if lo <= r <= hi]


class NumpySelfTuning:
    """``step(y, y_ref, u_applied)`` with the semantics of ``SelfTuningController.step``."""

    def __init__(self, config: STConfig, prbs_seed: int = 0xACE1) -> None:
        self.cfg = config
        na, nb = config.na, config.nb
        self.theta = (np.zeros(na + nb) if config.theta0 is None
                      else np.asarray(config.theta0, dtype=float).copy())
        self.P = np.eye(na + nb) * config.p0
        self.y_past = np.zeros(na)
        self.u_past = np.zeros(nb)
        self.e_past = np.zeros(na - 1)
        self.uc_past = np.zeros(nb - 1)
        self.omega: np.ndarray | None = None
        self.rho = config.rho_init
        self.alpha = 1.0
        self.u = 0.0
        self.t = 0
        self._chips = _prbs_chips(prbs_seed)

    def _identify(self, y: float) -> None:
        cfg = self.cfg
        phi = np.r_[-self.y_past, self.u_past]
        eps = y - self.theta @ phi
        p_phi = self.P @ phi
        gain = p_phi / (self.rho + phi @ p_phi)
        step = gain * eps
        n2 = float(np.linalg.norm(step))
        n1 = max(float(np.linalg.norm(self.theta)), cfg.n1_floor)
        beta = 1.0
        if cfg.constrained and self.t >= cfg.constrain_after and n2 / n1 > cfg.beta0:
            beta = {"paper": cfg.beta0 / n2, "capped": min(1.0, cfg.beta0 / n2),
                    "relative": cfg.beta0 * n1 / n2}[cfg.beta_mode]
        theta = self.theta + beta * step
        P = (self.P - np.outer(gain, p_phi)) / self.rho
        P = 0.5 * (P + P.T)
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(P))):
            self.P = np.eye(theta.size) * cfg.p0
            return
        if cfg.trace_max is not None and np.trace(P) > cfg.trace_max:
            P *= cfg.trace_max / np.trace(P)
        self.theta, self.P = theta, P

    def _choose_alpha(self, s: np.ndarray, c: float, b1: float, y_ref: float, lo: float,
                      hi: float) -> tuple[float, float]:
        cfg = self.cfg
        u_poly = np.polynomial.Polynomial(s)
        candidates = [lo, hi]
        candidates += _real_roots(u_poly.deriv().coef, lo, hi)
        for target in (cfg.u_min, cfg.u_max) + (((y_ref - c) / b1,) if b1 != 0 else ()):
            candidates += _real_roots((u_poly - target).coef, lo, hi)
        scale = abs(c) + abs(y_ref) + abs(b1) * max(abs(cfg.u_min), abs(cfg.u_max)) + 1e-300
        tol_r = 1e-12 * scale
        tol_u = 1e-12 * (1.0 + max(abs(cfg.u_min), abs(cfg.u_max)))
        best = None
        for alpha in candidates:
            u = float(u_poly(alpha))
            viol = max(cfg.u_min - u, u - cfg.u_max)
            viol = 0.0 if viol <= tol_u else viol
            r = abs(c + b1 * u - y_ref)
            if best is None:
                best = (alpha, u, viol, r)
                continue
            _, _, best_viol, best_r = best
            if viol < best_viol - tol_u:
                better = True
            elif viol > best_viol + tol_u:
                better = False
            elif r < best_r - tol_r:
                better = True
            elif r > best_r + tol_r:
                better = False
            elif cfg.tie_break == "max":
                better = alpha > best[0]
            else:
                better = abs(alpha - self.alpha) < abs(best[0] - self.alpha)
            if better:
                best = (alpha, u, viol, r)
        assert best is not None  # the candidates hold lo and hi at least
        return best[0], best[1]

    def step(self, y: float, y_ref: float = 0.0, u_applied: float | None = None) -> float:
        cfg = self.cfg
        na, nb = cfg.na, cfg.nb
        if not (np.isfinite(y) and np.isfinite(y_ref)
                and (u_applied is None or np.isfinite(u_applied))):
            return self.u
        self.u_past = np.r_[self.u if u_applied is None else u_applied, self.u_past[:-1]]
        if self.t > 0:
            self.rho = cfg.rho0 * self.rho + (1.0 - cfg.rho0) * cfg.rho_inf
        self._identify(y)
        e = y - y_ref
        X = np.r_[-self.uc_past, -e, -self.e_past]
        a, b = self.theta[:na], self.theta[na:]
        c = -a @ np.r_[y, self.y_past[: na - 1]] + b[1:] @ self.u_past[: nb - 1]
        if self.t < cfg.t_on:
            u, alpha = cfg.dither_amp * next(self._chips), 1.0
        else:
            M = _design_matrix(a, b)
            with np.errstate(all="ignore"):
                singular = not np.linalg.cond(M, 1) <= cfg.cond_max
            if singular:
                u = 0.0 if self.omega is None else float(X @ self.omega)
                u += cfg.dither_amp * next(self._chips)
                alpha = self.alpha
            else:
                M_inv = np.linalg.inv(M)
                lam = float(np.max(np.abs(np.roots(np.r_[1.0, a]))))
                limit = np.inf if lam == 0 else (1.0 - cfg.stab_margin) / lam
                lo, hi = max(cfg.alpha_min, -limit), min(cfg.alpha_max, limit)
                if lo > hi:
                    lo = hi = limit
                w = M_inv.T @ X
                s_i = w[:na] * a
                alpha, u = self._choose_alpha(np.r_[-s_i.sum(), s_i], c, b[0], y_ref, lo, hi)
                powers = alpha ** np.arange(1, na + 1)
                L = np.r_[(powers - 1.0) * a, np.zeros(nb - 1)]
                self.omega = M_inv @ L
        u = float(np.clip(u if np.isfinite(u) else 0.0, cfg.u_min, cfg.u_max))
        self.uc_past = np.r_[u, self.uc_past[:-1]][: nb - 1]
        self.e_past = np.r_[e, self.e_past[:-1]][: na - 1]
        self.y_past = np.r_[y, self.y_past[:-1]]
        self.u, self.alpha = u, alpha
        self.t += 1
        return u
