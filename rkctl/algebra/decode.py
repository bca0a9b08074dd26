"""What a sample's raw flags mean, decided once in Python (the C library decides it once in C, the same way).

The fused step and the object steps report raw 0/1 flags; these functions
turn them into what a user reads, for one sample or many at once (NumPy,
any leading shape):

- :func:`measurement_reasons`: why each measurement channel was used or not
  (:data:`MEAS_REASONS`, the codes of ``RKCTL_MEAS_*`` in ``embedded/rkctl_ctrl.h``);
- :func:`saturated`: an input at one of its bounds;
- :func:`task_share`: the share of the NARMA-L2 candidate u* in each command (Fig. 5);
- :func:`sensor_health`: the sensor FDI's state, corrected offset and use of
  each channel, from its memory (:mod:`rkctl.algebra.fdi`);
- :func:`status_fields`: the fused step's ``status`` vector split into its parts
  (layout :func:`rkctl.algebra.steps.status_names`).

``tests/test_decode.py`` runs the C library's decoders on the same random
inputs and asserts they agree.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rkctl.algebra.fdi import BIAS, DROPOUT, HEALTHY, MEMORY, STUCK

__all__ = ["MEAS_REASONS", "MEAS_OK", "MEAS_MISSING", "MEAS_RANGE", "MEAS_GATE", "MEAS_FDI", "measurement_reasons", "saturated",
           "task_share", "sensor_health", "status_fields"]

#: Why a channel was (not) used, by code: ``ok`` used; ``missing`` NaN/inf or masked out by the
#: application; ``range`` outside the plausible range; ``gate`` innovation beyond the gate;
#: ``fdi`` excluded by the sensor FDI (stuck, dropped out, or an offset being estimated).
MEAS_REASONS = ("ok", "missing", "range", "gate", "fdi")
MEAS_OK, MEAS_MISSING, MEAS_RANGE, MEAS_GATE, MEAS_FDI = range(5)

_M = len(MEMORY)
_STATE, _BIAS, _COUNT, _GATED = MEMORY.index("state"), MEMORY.index("bias"), MEMORY.index("count"), MEMORY.index("gated")


def measurement_reasons(flags: Any, mask: Any, used: Any, first: Any = False) -> np.ndarray:
    """The reason code (:data:`MEAS_REASONS`) per channel.

    In this order: not finite or masked out -> ``missing``; excluded by the
    sensor FDI -> ``fdi``; outside the plausible range -> ``range``; beyond the
    gate -> ``gate``; else ``ok``. At a first sample there is no update: ``ok``.

    Parameters
    ----------
    flags : array_like, shape (..., nm, 3)
        Per channel (finite, in range, in gate), 0/1.
    mask : array_like, shape (..., nm) or (nm,)
        The application's channel mask (1 use, 0 skip).
    used : array_like, shape (..., nm)
        The sensor FDI lets the update use the channel (:func:`sensor_health`).
    first : array_like of bool, shape (...), optional
        The first sample (no update).

    Returns
    -------
    ndarray of int, shape (..., nm)
    """
    f = np.asarray(flags, dtype=float) != 0
    fin, rng, gate = f[..., 0], f[..., 1], f[..., 2]
    ok_mask = np.asarray(mask, dtype=float) != 0
    use = np.asarray(used, dtype=bool)
    code = np.where(~(fin & ok_mask), MEAS_MISSING, np.where(~use, MEAS_FDI, np.where(~rng, MEAS_RANGE, np.where(~gate, MEAS_GATE, MEAS_OK))))
    return np.where(np.asarray(first, dtype=bool)[..., None], MEAS_OK, code).astype(np.int64)


def saturated(u: Any, lo: Any, hi: Any) -> np.ndarray:
    """True where an input is at (or beyond) one of its bounds.

    Parameters
    ----------
    u : array_like, shape (..., nu)
        Commands [input units].
    lo, hi : array_like, shape (nu,)
        Their bounds [input units].
    """
    uu = np.asarray(u, dtype=float)
    return (uu <= np.asarray(lo, dtype=float)) | (uu >= np.asarray(hi, dtype=float))


def task_share(ustar: Any, du: Any) -> np.ndarray:
    """Per input the share of u* in the command, 100·|u*|/(|u*| + |δu|) [%] (100 where both are 0; Fig. 5).

    Parameters
    ----------
    ustar : array_like, shape (..., nu)
        Where the correction started [input units].
    du : array_like, shape (..., nu)
        The correction [input units].
    """
    a, b = np.abs(np.asarray(ustar, float)), np.abs(np.asarray(du, float))
    den = a + b
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 100.0 * a / np.where(den > 0, den, 1.0), 100.0)


def sensor_health(memory: Any, bias_samples: float, nm: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each channel's FDI state code, corrected offset and use, from monitor memories.

    A channel is used when healthy, or biased with its offset estimated over
    ``bias_samples`` samples (then corrected by it), and its reading was not
    gated as an outlier; a stuck or dropped-out channel, or a biased one still
    being estimated, is not.

    Parameters
    ----------
    memory : array_like, shape (..., memory_size(nm))
        Monitor memories (:data:`rkctl.algebra.fdi.MEMORY` per channel, then the shared entries).
    bias_samples : float
        ``fdi_bias_samples`` [samples].
    nm : int
        Number of measurement channels.

    Returns
    -------
    codes : ndarray of int, shape (..., nm)
        :data:`rkctl.algebra.fdi.STATES` codes.
    offset : ndarray, shape (..., nm)
        The offset being corrected [measurement units] (0 where none; a non-finite one reads 0).
    used : ndarray of bool, shape (..., nm)
    """
    mem = np.asarray(memory, dtype=float)
    ch = mem[..., : _M * nm].reshape(*mem.shape[:-1], nm, _M)
    st = ch[..., _STATE]  # codes are small integers stored as reals: read as the C library reads them (NaN: the last)
    codes = np.where(st < 0.5, HEALTHY, np.where(st < 1.5, BIAS, np.where(st < 2.5, STUCK, DROPOUT))).astype(np.int64)
    corrected = (codes == BIAS) & (ch[..., _COUNT] >= bias_samples)
    b = ch[..., _BIAS]
    offset = np.where(corrected & np.isfinite(b), b, 0.0)
    return codes, offset, ((codes == HEALTHY) | corrected) & ~(ch[..., _GATED] > 0.5)


def status_fields(status: Any, nm: int, nth: int) -> dict[str, np.ndarray]:
    """The fused step's ``status`` split: ``ill_conditioned``, ``all_finite`` (...,), ``meas_flags`` (..., nm, 3), ``held`` (..., nth).

    Parameters
    ----------
    status : array_like, shape (..., 2 + 3 nm + nth)
        0/1 flags in the layout of :func:`rkctl.algebra.steps.status_names`.
    nm, nth : int
        Numbers of measurement channels and parameters.
    """
    s = np.asarray(status, dtype=float)
    return {"ill_conditioned": s[..., 0] != 0, "all_finite": s[..., 1] != 0,
            "meas_flags": s[..., 2: 2 + 3 * nm].reshape(*s.shape[:-1], nm, 3), "held": s[..., 2 + 3 * nm: 2 + 3 * nm + nth] != 0}
