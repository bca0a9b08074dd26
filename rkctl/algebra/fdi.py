"""Sensor fault detection, isolation and accommodation (FDI) on scalars, per measurement channel.

Written once on :class:`~rkctl.algebra.ops.Ops` scalars, like the EKF algebra:
:class:`rkctl.estimation.SensorMonitor` traces it into straight-line Python,
``codegen/fused_trace.py`` into the fused C step (and so the embedded library).
Nothing here is plant-specific: it sees the measurements, the EKF's predicted
measurements and the prior innovation variances.

It runs between the EKF prediction and the update of each sample, on the
*prior* innovation of channel i (before any channel's correction)::

    ν_i = m_i − b̂_i − h_i(x⁻),     s_i = h_iᵀ P⁻ h_i + R_i,     e_i = ν_i / √s_i

- **Detection** — a two-sided CUSUM on e_i (Page 1954): g⁺ ← max(0, g⁺ + e − k),
  g⁻ ← max(0, g⁻ − e − k), alarm when max(g⁺, g⁻) > h. k is the reference
  value (half the smallest shift worth detecting) and h the threshold, both in
  innovation standard deviations.
- **Isolation** — *dropout*: ``dropout`` consecutive missing (non-finite)
  values; *stuck*: ``flat`` consecutive samples with a bit-for-bit unchanged
  reading strictly inside its declared range, on a channel whose declared
  noise √R is at least 10⁴ units in the last place of the working precision
  (a sensor with that much noise never repeats itself; a noise-free reading
  rounded to single precision may); *bias*: a CUSUM alarm on a reading that
  is neither.
- **Accommodation** — a stuck or dropped-out channel is excluded from the EKF
  update until it has read ``recover`` consecutive changing values that agree
  with the model (CUSUM quiet); on a bias alarm the channel is excluded while
  its offset b̂_i is estimated as the mean prior residual m_i − h_i(x⁻) over
  ``bias_samples`` samples (when, from the window's sixth sample on, the mean
  of the samples after the first three differs from theirs by more than
  √(b̄²/4 + 16 s (1/3 + 1/n₂)), b̄ the mean so far, the residual grows: the
  model is drifting away, not the sensor — see below) (a separate-bias, two-stage estimate: the other
  channels and the model carry the state meanwhile); then it is used again as
  m_i − b̂_i. A new alarm on the corrected channel re-estimates b̂_i; an offset
  within the detectable shift 2k√s_i is no fault and clears it.
- **Model mismatch is not a sensor fault** — a process fault (a leak, a
  clogged pipe, a weak pump) upsets one channel, then the others. An alarm
  while another channel alarms or is being treated for an offset sets the
  monitor's ``mismatch`` flag: offsets are dismissed (the channels are used
  as measured) and no new offset is isolated until no channel has alarmed for
  ``quiet`` samples. Stuck and dropout isolation stay on: they do not
  rest on the model.

Per channel the memory holds :data:`MEMORY`, then once :data:`GLOBAL` (floats,
so it is a plain vector in C, :func:`memory_size`); the state codes are :data:`STATES`.
"""

from __future__ import annotations

from typing import Any, Sequence

from rkctl.algebra.ops import Ops

__all__ = ["STATES", "MEMORY", "GLOBAL", "SETTINGS", "memory_size", "HEALTHY", "BIAS", "STUCK", "DROPOUT", "initial_memory", "monitor_step"]

Scalar = Any

#: Channel state codes (index = code).
STATES = ("healthy", "bias", "stuck", "dropout")
HEALTHY, BIAS, STUCK, DROPOUT = 0, 1, 2, 3

#: Memory entries per channel, in order.
MEMORY = ("state", "g_pos", "g_neg", "flat", "z_last", "missing", "bias", "count", "acc", "ok", "count_first", "acc_first")

#: The settings block, in order: CUSUM reference k [σ], threshold h [σ] (inf: no
#: CUSUM), flat run for stuck [samples] (0: off), missing run for dropout
#: [samples], samples to estimate an offset, good samples to clear a fault; then the
#: working precision's relative resolution ε (machine epsilon, set by the runtime or
#: the C library, not a tuning).
SETTINGS = ("k", "h", "flat", "dropout", "bias_samples", "recover", "quiet", "eps")

_M = len(MEMORY)


#: Memory entries shared by the channels, after theirs: model mismatch flag, samples without any alarm.
GLOBAL = ("mismatch", "quiet")


def memory_size(nm: int) -> int:
    """Length of the monitor memory for ``nm`` channels."""
    return _M * nm + len(GLOBAL)


def initial_memory(nm: int) -> list[float]:
    """Memory of ``nm`` healthy channels with no history, no model mismatch."""
    return [0.0] * memory_size(nm)


def _is(state: Scalar, code: int) -> Scalar:
    """1 when ``state`` holds ``code`` (codes are small integers stored as floats)."""
    return (state >= code - 0.5) * (state <= code + 0.5)


def monitor_step(
    ops: Ops,
    memory: Sequence[Scalar],
    m: Sequence[Scalar],
    m_pred: Sequence[Scalar],
    H_cm: Sequence[Scalar],
    P: Sequence[Scalar],
    R: Sequence[Scalar],
    lo: Sequence[float],
    hi: Sequence[float],
    settings: Sequence[Scalar],
    n: int,
    nm: int,
) -> tuple[list[Scalar], list[Scalar], list[Scalar]]:
    """One sample of FDI for every channel: the measurements and mask the EKF update is to use.

    Parameters
    ----------
    ops : Ops
        Scalar back end.
    memory : sequence (memory_size(nm),)
        The monitor's memory after the last sample (:func:`initial_memory` at the start).
    m : sequence (nm,)
        Measurements m[n] [measurement units]; non-finite = missing.
    m_pred : sequence (nm,)
        Predicted measurements h(x⁻) [measurement units].
    H_cm : sequence (nm·n,)
        H = ∂h/∂x at x⁻, column-major [measurement unit / state unit].
    P : sequence (n·n,)
        Prior covariance P⁻ [state unit²].
    R : sequence (nm,)
        Measurement noise variances [measurement unit²].
    lo, hi : sequence of float (nm,)
        Declared bounds of the measurements [measurement units]: a reading at
        a bound (an empty tank) is never taken for a stuck sensor.
    settings : sequence (len(SETTINGS),)
        The values of :data:`SETTINGS` (the last, ε, is the working precision's machine epsilon).
    n, nm : int
        Numbers of states and measurements.

    Returns
    -------
    m_used : list (nm,)
        m_i − b̂_i where an offset is being corrected, else m_i [measurement units].
    mask : list (nm,)
        1 to use the channel in the update, 0 to exclude it.
    memory : list
        The new memory (its ``state`` entries: :data:`STATES` codes).
    """
    k, h, n_flat, n_drop, n_bias, n_rec, n_quiet, eps = settings
    mismatch, quiet = memory[_M * nm], memory[_M * nm + 1]
    ch = [_evidence(ops, memory[_M * i: _M * (i + 1)], m[i], m_pred[i], [H_cm[j * nm + i] for j in range(n)], P, R[i], k, h, n_bias, n)
          for i in range(nm)]  # pass 1: each channel's statistics and evidence
    # model mismatch, not a sensor: an alarm while another channel alarms or is being treated for an offset
    # (a process fault, e.g. a leak, upsets several channels in turn; a sensor fault only its own)
    n_alarm = sum((c[15] for c in ch), 0.0)
    n_treated = sum((c[11] for c in ch), 0.0)
    conflict = sum((c[15] * ((n_treated - c[11]) + (n_alarm - c[15])) for c in ch), 0.0) > 0.5
    quiet1 = ops.if_else(n_alarm > 0.5, 0.0, quiet + 1.0)
    mismatch1 = ops.if_else(conflict, 1.0, ops.if_else(quiet1 >= n_quiet, 0.0, mismatch))
    sensor_ok = mismatch1 < 0.5  # offsets are isolated only while the model agrees with the other channels

    m_used, mask, out = [], [], []
    any_drift: Scalar = 0.0
    for i in range(nm):  # pass 2: each channel's state
        mi, keep, mem, drifted = _channel_state(ops, ch[i], m[i], lo[i], hi[i], R[i], sensor_ok, k, n_flat, n_drop, n_bias, n_rec, eps)
        m_used.append(mi)
        mask.append(keep)
        out += mem
        any_drift = any_drift + drifted
    out += [ops.if_else(any_drift, 1.0, mismatch1), quiet1]
    return m_used, mask, out


def _evidence(ops: Ops, mem: Sequence[Scalar], mi: Scalar, m_pred: Scalar, hv: Sequence[Scalar], P: Sequence[Scalar], Ri: Scalar,
              k: Scalar, h: Scalar, n_bias: Scalar, n: int) -> tuple[Any, ...]:
    """One channel's memory, prior residual, innovation variance and CUSUM alarm (the first pass of :func:`monitor_step`)."""
    st, gp, gn, flat, z_last, miss, b, cnt, acc, ok, cnth, acch = mem
    s = Ri
    for r in range(n):
        pr = P[r * n] * hv[0]
        for c in range(1, n):
            pr = pr + P[r * n + c] * hv[c]
        s = s + hv[r] * pr
    sd = ops.sqrt(s)
    fin = ops.is_finite(mi)
    zs = ops.if_else(fin, mi, m_pred)
    raw = zs - m_pred  # prior residual [measurement unit]
    in_bias = _is(st, BIAS)
    corrected = in_bias * (cnt >= n_bias)  # an estimated offset is being corrected
    e = (raw - ops.if_else(corrected, b, 0.0)) / sd
    gp1 = ops.if_else(fin, ops.fmax(0.0, gp + e - k), gp)
    gn1 = ops.if_else(fin, ops.fmax(0.0, gn - e - k), gn)
    alarm = ops.fmax(gp1, gn1) > h
    return st, b, cnt, acc, ok, flat, z_last, miss, s, fin, raw, in_bias, corrected, gp1, gn1, alarm, cnth, acch


def _channel_state(ops: Ops, c: tuple[Any, ...], mi: Scalar, lo: float, hi: float, Ri: Scalar, sensor_ok: Scalar, k: Scalar,
                   n_flat: Scalar, n_drop: Scalar, n_bias: Scalar, n_rec: Scalar, eps: Scalar) -> tuple[Scalar, Scalar, list[Scalar], Scalar]:
    """One channel's new state, memory, measurement for the update and use (the second pass of :func:`monitor_step`)."""
    st, b, cnt, acc, ok, flat, z_last, miss, s, fin, raw, in_bias, corrected, gp1, gn1, alarm, cnth, acch = c
    # unchanged, bit for bit, and strictly inside the declared range (a level pinned at a bound, e.g. an
    # empty tank, is flat for a physical reason)
    same = fin * (mi <= z_last) * (mi >= z_last) * (mi > lo) * (mi < hi)
    flat1 = ops.if_else(same, flat + 1.0, 0.0)
    zl1 = ops.if_else(fin, mi, z_last)
    miss1 = ops.if_else(fin, 0.0, miss + 1.0)
    # a repeat is evidence only where the declared noise dwarfs the working precision (√R ≥ 10⁴ ulp):
    # a noisy value then never repeats, while a noise-free one rounded to float may
    noisy = Ri >= 1e8 * (eps * zl1) * (eps * zl1)
    stuck_now = (n_flat > 0.5) * (flat1 >= n_flat) * noisy
    drop_now = miss1 >= n_drop
    healthy = _is(st, HEALTHY)
    lost = _is(st, STUCK) + _is(st, DROPOUT)  # excluded until it reads well again

    # recovery of a stuck or dropped-out channel: changing, finite, CUSUM quiet
    good = fin * (flat1 < 0.5) * (alarm < 0.5)
    ok1 = ops.if_else(good, ok + 1.0, 0.0)
    recovered = lost * (ok1 >= n_rec)

    # bias: estimate (excluded) -> correct; an alarm while correcting re-estimates
    estimating = in_bias * (1 - corrected)
    restart = corrected * alarm
    take = estimating * fin
    acc1 = ops.if_else(take, acc + raw, ops.if_else(restart, 0.0, acc))
    cnt1 = ops.if_else(take, cnt + 1.0, ops.if_else(restart, 0.0, cnt))
    half = take * (cnt1 <= 3.0)  # one of the window's first three samples
    acch1 = ops.if_else(half, acch + raw, ops.if_else(restart, 0.0, acch))
    cnth1 = ops.if_else(half, cnth + 1.0, ops.if_else(restart, 0.0, cnth))
    done = estimating * (cnt1 >= n_bias)
    b1 = ops.if_else(done, acc1 / ops.fmax(n_bias, 1.0), b)
    cleared = done * (b1 * b1 <= 4.0 * k * k * s)  # within the detectable shift: no fault
    # an offset is constant; a residual that grows over the window is the model drifting away (a process
    # fault): from the sixth sample on, the mean of the samples after the first three against theirs
    second = cnt1 - cnth1
    ready = estimating * (second >= 3.0)
    d = (acc1 - acch1) / ops.fmax(second, 1.0) - acch1 / ops.fmax(cnth1, 1.0)
    bm = acc1 / ops.fmax(cnt1, 1.0)
    drifted = ready * (d * d > 0.25 * bm * bm + 16.0 * s * (1.0 / ops.fmax(cnth1, 1.0) + 1.0 / ops.fmax(second, 1.0)))
    dismissed = in_bias * (1 - sensor_ok) + drifted  # it was the model, not this sensor

    new_bias = healthy * alarm * sensor_ok
    st1 = ops.if_else(drop_now, float(DROPOUT), ops.if_else(stuck_now, float(STUCK), ops.if_else(
        new_bias, float(BIAS), ops.if_else(recovered + cleared + dismissed, float(HEALTHY), st))))
    now_healthy = _is(st1, HEALTHY)
    now_bias = _is(st1, BIAS)
    entered = (st1 < st - 0.5) + (st1 > st + 0.5)  # a new state: counters start again
    reset_g = entered + alarm * (1 - healthy) + (1 - good) * lost + alarm * (1 - sensor_ok)
    gp2 = ops.if_else(reset_g, 0.0, gp1)
    gn2 = ops.if_else(reset_g, 0.0, gn1)
    fresh_bias = new_bias * now_bias  # the alarm sample is the first of the estimate
    acc2 = ops.if_else(fresh_bias, raw, ops.if_else(now_bias, acc1, 0.0))
    cnt2 = ops.if_else(fresh_bias, 1.0 * fin, ops.if_else(now_bias, cnt1, 0.0))
    acch2 = ops.if_else(fresh_bias, raw, ops.if_else(now_bias, acch1, 0.0))  # the first three: as acc2, cnt2
    cnth2 = ops.if_else(fresh_bias, 1.0 * fin, ops.if_else(now_bias, cnth1, 0.0))
    b2 = ops.if_else(now_bias, b1, 0.0)
    ok2 = ops.if_else(entered, 0.0, ok1)
    use = now_healthy + now_bias * (cnt2 >= n_bias)
    m_used = mi - ops.if_else(now_bias * (cnt2 >= n_bias), b2, 0.0)
    return m_used, ops.if_else(use, 1.0, 0.0), [st1, gp2, gn2, flat1, zl1, miss1, b2, cnt2, acc2, ok2, cnth2, acch2], drifted
