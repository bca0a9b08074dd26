"""One experiment as the fit sees it: inputs and measurements per sample, and the buffers of its chunked calls.

The time convention is rkctl's (docs/assumptions.md): sample n is at
t_n = t_0 + n·Ts, m[n] is measured at t_n (with the command u[n−1] held over the
last sample), and u[n] is held over [t_n, t_n + Ts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rkctl.identify.problem import FitModel

__all__ = ["Experiment", "Chunks"]


@dataclass(frozen=True)
class Experiment:
    """Inputs and measurements of one experiment.

    Attributes
    ----------
    name : str
        Where it came from (a file name), for reports.
    t : ndarray (N,)
        Sample times [s], uniformly spaced by the plant's Ts.
    u : ndarray (N, nu)
        Applied inputs u[n] [input units].
    m : ndarray (N, nm)
        Measurements m[n] [measurement units]; NaN: missing.
    u_before : ndarray (nu,)
        u[−1], held before the first sample [input units] (default: u[0]).
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    m: np.ndarray
    u_before: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        u, m, t = np.asarray(self.u, float), np.asarray(self.m, float), np.asarray(self.t, float)
        if u.ndim != 2 or m.ndim != 2 or t.ndim != 1 or not len(t) == len(u) == len(m):
            raise ValueError(f"{self.name}: t (N,), u (N, nu) and m (N, nm) must have one row per sample, "
                             f"got {t.shape}, {u.shape}, {m.shape}")
        if len(t) < 3:
            raise ValueError(f"{self.name}: {len(t)} samples; a fit needs at least 3")
        if not np.all(np.isfinite(u)):
            n = int(np.argwhere(~np.isfinite(u))[0, 0])
            raise ValueError(f"{self.name}: input at sample {n} (t = {t[n]:g} s) is not finite; inputs must be known at every sample")
        ub = np.asarray(self.u_before, float) if np.size(self.u_before) else u[0].copy()
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "m", m)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "u_before", ub)

    @property
    def N(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def u_prev(self) -> np.ndarray:
        """u[n−1] per sample (u[−1] = :attr:`u_before`), shape (N, nu) [input units]."""
        return np.vstack([self.u_before[None, :], self.u[:-1]])

    def observed(self) -> int:
        """Number of measured values (not NaN)."""
        return int(np.isfinite(self.m).sum())


class Chunks:
    """The padded, contiguous arrays of one experiment for the chunked compiled calls.

    Arrays are sample-major, so each (rows x samples) argument is the
    column-major block CasADi expects and every chunk is a contiguous slice.

    Parameters
    ----------
    model : FitModel
        The compiled fit functions.
    experiment : Experiment
        The data.
    sigma : ndarray (nm,)
        Noise standard deviation per measurement channel [measurement units].
    """

    def __init__(self, model: FitModel, experiment: Experiment, sigma: np.ndarray):
        c = model.chunk
        N = experiment.N
        self.N, self.n_chunks, self.c = N, math.ceil(N / c), c
        T = self.n_chunks * c
        nx, nu, nm, ncol = model.nx, model.nu, model.nm, model.ncol
        self.U = np.zeros((T, nu))
        self.Up = np.zeros((T, nu))
        self.U[:N], self.Up[:N] = experiment.u, experiment.u_prev
        self.U[N:], self.Up[N:] = experiment.u[-1], experiment.u[-1]
        ok = np.isfinite(experiment.m)
        self.Md = np.zeros((T, nm))
        self.Md[:N] = np.where(ok, experiment.m, 0.0)
        self.W = np.zeros((T, nm))
        self.W[:N] = np.where(ok, 1.0 / np.asarray(sigma, float), 0.0)
        self.S = np.zeros((T + 1, nx))
        self.M0 = np.zeros((ncol, nx))
        self.Mend = np.zeros((ncol, nx))
        self.Ms = np.zeros((T, ncol, nx))
        self.D = np.zeros((T, nx))
        self.rows = np.zeros((T, ncol, nm))
        self.R = np.zeros((T, nm))
        self.Xn = np.zeros((T, nx))
        self.Mm = np.zeros((T, nm))
        self._lin = model.functions["lin"].buffer()
        self._eval = model.functions["eval"].buffer()
        self._sim = model.functions["sim"].buffer()
        self._meas = model.functions["meas"].buffer()

    def linearize(self, z: np.ndarray, S: np.ndarray | None = None) -> None:
        """Run the condensing recursion over all chunks at nodes ``S`` (default :attr:`S`) and scaled parameters ``z``."""
        S = self.S if S is None else S
        nx = S.shape[1]
        buf, run = self._lin
        self.M0[:] = 0.0
        self.M0[:nx, :] = np.eye(nx)
        zz = np.ascontiguousarray(z, float)
        buf.set_arg(3, memoryview(zz))
        for k in range(self.n_chunks):
            a, b = k * self.c, (k + 1) * self.c
            for i, arr in enumerate((self.M0, S[a:b + 1], self.U[a:b])):
                buf.set_arg(i, memoryview(arr))
            for i, arr in enumerate((self.Up[a:b], self.Md[a:b], self.W[a:b]), start=4):
                buf.set_arg(i, memoryview(arr))
            for i, arr in enumerate((self.Mend, self.Ms[a:b], self.D[a:b], self.rows[a:b], self.R[a:b])):
                buf.set_res(i, memoryview(arr))
            run()
            self.M0[:] = self.Mend

    def evaluate(self, z: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Defects (N−1, nx) [state units] and weighted residuals (N, nm) [-] at nodes ``S`` and ``z``."""
        buf, run = self._eval
        zz = np.ascontiguousarray(z, float)
        buf.set_arg(2, memoryview(zz))
        for k in range(self.n_chunks):
            a, b = k * self.c, (k + 1) * self.c
            buf.set_arg(0, memoryview(S[a:b + 1]))
            for i, arr in ((1, self.U[a:b]), (3, self.Up[a:b]), (4, self.Md[a:b]), (5, self.W[a:b])):
                buf.set_arg(i, memoryview(arr))
            buf.set_res(0, memoryview(self.D[a:b]))
            buf.set_res(1, memoryview(self.R[a:b]))
            run()
        return self.D[: self.N - 1], self.R[: self.N]

    def simulate(self, z: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Free simulation from ``x0`` [state units]: states (N, nx) and measurements h(x, u[n−1]) (N, nm)."""
        buf, run = self._sim
        zz = np.ascontiguousarray(z, float)
        x = np.ascontiguousarray(x0, float).copy()
        buf.set_arg(2, memoryview(zz))
        X = np.empty((self.N, len(x)))
        for k in range(self.n_chunks):
            a, b = k * self.c, (k + 1) * self.c
            buf.set_arg(0, memoryview(x))
            buf.set_arg(1, memoryview(self.U[a:b]))
            buf.set_arg(3, memoryview(self.Up[a:b]))
            buf.set_res(0, memoryview(self.Xn[a:b]))
            buf.set_res(1, memoryview(self.Mm[a:b]))
            run()
            X[a:min(b, self.N)] = np.vstack([x[None, :], self.Xn[a:b - 1]])[: min(b, self.N) - a]
            x = self.Xn[b - 1].copy()
        return X, self.Mm[: self.N].copy()

    def measure(self, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """h(s[n], u[n−1]) (N, nm) [measurement units] and ∂h/∂x (N, nm, nx) at the nodes ``S``."""
        buf, run = self._meas
        nx, nm = S.shape[1], self.Md.shape[1]
        h = np.zeros((self.n_chunks * self.c, nm))
        H = np.zeros((self.n_chunks * self.c, nx, nm))
        for k in range(self.n_chunks):
            a, b = k * self.c, (k + 1) * self.c
            buf.set_arg(0, memoryview(S[a:b + 1]))
            buf.set_arg(1, memoryview(self.Up[a:b]))
            buf.set_res(0, memoryview(h[a:b]))
            buf.set_res(1, memoryview(H[a:b]))
            run()
        return h[: self.N], H[: self.N].transpose(0, 2, 1)
