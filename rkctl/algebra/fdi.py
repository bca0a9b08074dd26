"""Sensor fault detection, isolation and accommodation (FDI) on scalars, per measurement channel.

Written once on :class:`~rkctl.algebra.ops.Ops` scalars, like the EKF algebra:
:class:`rkctl.estimation.SensorMonitor` traces it into straight-line Python,
``codegen/fused_trace.py`` into the fused C step (and so the embedded library).
Nothing here is plant-specific: it sees the measurements, the EKF's predicted
measurements and the prior innovation variances.

It runs between the EKF prediction and the update of each sample, on the
*prior* innovation of channel i (before any channel's correction)::

    ν_i = m_i − b̂_i − h_i(x⁻),     s_i = h_iᵀ P⁻ h_i + R_i,     e_i = ν_i / √s_i

- **Detection** — a bank of two two-sided CUSUMs on e_i (Page 1954):
  g⁺ ← max(0, g⁺ + e − k), g⁻ ← max(0, g⁻ − e − k), alarm when max(g⁺, g⁻) > h,
  for small persistent shifts (k, h), and the same with (k_large, h_large)
  for large ones (found in a sample or two). k is the reference value (half
  the shift aimed at) and h the threshold, in innovation standard deviations.
- **Outlier gate** — a reading beyond ``gate`` innovation standard deviations
  is not used for that sample and enters the CUSUMs clipped to ±gate (a spike
  is not an offset); never two in a row, so a persistent shift is left to the
  CUSUMs.
- **Start-up** — after the start or a reset, a channel whose declared noise
  exceeds the filter's prior (R_i > h_iᵀP⁻h_i: x̂[0] from one noisy reading
  carries an error of about √R_i that P⁻ does not count) raises no CUSUM alarm
  and no model-based stuck verdict until the filter has worked that error off:
  each update removes the share g = h_iᵀP⁻h_i / s_i of the innovation from the
  channel's predicted reading, and the plant's own slowest stable mode (time
  constant ``tau`` samples, from the linearisation) shrinks what is left by
  1/(1 + 1/τ) ≥ e^(−1/τ) per sample, so the error left is √R_i·∏(1 − g)/(1 + 1/τ);
  the channel is judged once it is below ``startup`` innovation standard
  deviations (memory ``conv`` = 1 − that product, 0 at the start). The length
  follows the filter and the plant (P, Q, R, the poles and Ts), not a clock:
  on the three-tank (τ = 178 samples, g ≈ 0.001) about 290 samples (estimated),
  on a plant whose prior covers R (hᵀP⁻h ≥ R) none. Two multiplies per channel
  and sample. Dropout, the gate and the model-free
  stuck test stay on.
- **Isolation** — *dropout*: ``dropout`` consecutive missing (non-finite)
  values; *stuck*: ``flat`` consecutive samples with a bit-for-bit unchanged
  reading strictly inside its declared range, that either stands away from
  the model's prediction (|e| > 2 or a CUSUM alarm) or was as noisy as
  declared before it froze (a moving mean over ``bias_samples`` of
  (m[n] − m[n−1])²/2R at least 1/4: such a reading does not repeat by chance).
  A reading that repeats because the plant is at rest, or is exact or
  quantised, while it follows the model, is not stuck. *bias*: a CUSUM alarm
  on a reading that is neither.
- **Accommodation** — a stuck channel is excluded from the EKF update until
  it has read ``recover`` consecutive changing values that agree with the
  model (CUSUM quiet), a dropped-out one until ``dropout`` such values; on a bias alarm the channel is excluded while
  its offset b̂_i is estimated as the mean prior residual m_i − h_i(x⁻) over
  ``bias_samples`` samples (a separate-bias, two-stage estimate: the other
  channels and the model carry the state meanwhile); then it is used again as
  m_i − b̂_i. When, from the window's sixth sample on, the mean of the samples
  after the first three differs from theirs by more than
  √(b̄²/100 + 16 s (1/3 + 1/n₂)) (b̄ the mean so far), the residual grows: the
  model is drifting away, not the sensor (a process fault), and the offset is
  dismissed, the mismatch flag set (below); a drifting *sensor* is told from
  it only once its residual holds still. A new alarm on the
  corrected channel re-estimates b̂_i; an estimate within both the detectable
  shift 2k√s_i and two standard errors 2√(s_i/n) is no fault and clears it.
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
MEMORY = ("state", "g_pos", "g_neg", "flat", "z_last", "missing", "bias", "count", "acc", "ok", "count_first", "acc_first",
          "gl_pos", "gl_neg", "var", "var_start", "gated", "seen", "conv")

#: The settings block, in order: CUSUM reference k [σ], threshold h [σ] (inf: no
#: CUSUM), flat run for stuck [samples] (0: off), missing run for dropout
#: [samples], samples to estimate an offset, good samples to clear a fault, quiet
#: samples that clear the mismatch flag, the start-up's end [σ] (inf: none), the plant's slowest time
#: constant [samples] (inf: none), the large-shift
#: CUSUM's k and h [σ], the outlier gate [σ] (inf: off); then the working
#: precision's relative resolution ε (machine epsilon, set by the runtime or the C
#: library, not a tuning).
SETTINGS = ("k", "h", "flat", "dropout", "bias_samples", "recover", "quiet", "startup", "tau", "k_large", "h_large", "gate", "eps")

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
    k, h, n_flat, n_drop, n_bias, n_rec, n_quiet, start, tau, k_l, h_l, gate, eps = settings
    mismatch, quiet = memory[_M * nm], memory[_M * nm + 1]
    tune = (k, h, k_l, h_l, gate, n_bias, start, 1.0 / (1.0 + 1.0 / tau))
    ch = [_evidence(ops, memory[_M * i: _M * (i + 1)], m[i], m_pred[i], [H_cm[j * nm + i] for j in range(n)], P, R[i], tune, n)
          for i in range(nm)]  # pass 1: each channel's statistics and evidence
    # model mismatch, not a sensor: an alarm while another channel alarms or is being treated for an offset
    # (a process fault, e.g. a leak, upsets several channels in turn; a sensor fault only its own)
    n_alarm = sum((c[15] for c in ch), 0.0)
    n_treated = sum((c[11] for c in ch), 0.0)
    conflict = sum((c[15] * ((n_treated - c[11]) + (n_alarm - c[15])) for c in ch), 0.0) > 0.5
    quiet1 = ops.if_else(n_alarm > 0.5, 0.0, quiet + 1.0)
    mismatch1 = ops.if_else(conflict, 1.0, ops.if_else(quiet1 >= n_quiet, 0.0, mismatch))
    sensor_ok = mismatch1 < 0.5  # offsets are isolated only while the model agrees with the other channels
    # an outlier is one channel's: several channels beyond the gate on the same sample are the process moving
    # (a clog, a leak), and gating them would blind the update to it
    lone = sum((c[24] for c in ch), 0.0) < 1.5

    m_used, mask, out = [], [], []
    any_drift: Scalar = 0.0
    for i in range(nm):  # pass 2: each channel's state
        mi, keep, mem, drifted = _channel_state(ops, ch[i], m[i], lo[i], hi[i], (sensor_ok, sensor_ok * lone), k, n_flat, n_drop, n_bias, n_rec)
        m_used.append(mi)
        mask.append(keep)
        out += mem
        any_drift = any_drift + drifted
    out += [ops.if_else(any_drift, 1.0, mismatch1), quiet1]
    return m_used, mask, out


def _evidence(ops: Ops, mem: Sequence[Scalar], mi: Scalar, m_pred: Scalar, hv: Sequence[Scalar], P: Sequence[Scalar], Ri: Scalar,
              tune: Sequence[Scalar], n: int) -> tuple[Any, ...]:
    """One channel's memory, prior residual, innovation variance and CUSUM alarm (the first pass of :func:`monitor_step`)."""
    st, gp, gn, flat, z_last, miss, b, cnt, acc, ok, cnth, acch, glp, gln, var, var0, gated, seen, conv = mem
    k, h, k_l, h_l, gate, n_bias, start, decay = tune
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
    # start-up: a channel whose first reading is noisier than the filter's prior (R > hᵀP⁻h: x̂[0] carries an
    # error of about √R that P⁻ does not count, and the filter's own transient looks like an offset) raises no
    # alarm and isolates no stuck reading until that error is worked off to `start` σ: each update takes the
    # share g = hᵀP⁻h / s of the innovation into the prediction, and the plant's slowest mode shrinks what is
    # left by 1/(1 + 1/τ) per sample (≥ e^(−1/τ): never faster than the mode), so √R·(1 − conv) is left, with
    # conv = 1 − ∏ (1 − g)/(1 + 1/τ) (dropout still counts; a missing reading: only the plant's share)
    conv1 = 1.0 - (1.0 - conv) * decay * ops.if_else(fin, Ri / s, 1.0)
    warm = (1.0 - conv1) * (1.0 - conv1) * Ri <= start * start * s
    live = fin * ((warm + (Ri <= s - Ri)) > 0.5)
    # outlier gate: a reading beyond `gate` σ is not used, and enters the CUSUMs clipped to ±gate; never two in
    # a row (the next reading is used whatever it is, so a channel the estimate has lost is not gated for good:
    # a persistent shift is the CUSUMs' to judge)
    ec = ops.fmin(gate, ops.fmax(-gate, e))
    outlier = fin * ((e * e) > gate * gate) * (gated < 0.5)
    # a CUSUM bank: (k, h) for small persistent shifts, (k_large, h_large) for large ones, two-sided each
    gp1 = ops.if_else(live, ops.fmax(0.0, gp + ec - k), gp)
    gn1 = ops.if_else(live, ops.fmax(0.0, gn - ec - k), gn)
    glp1 = ops.if_else(live, ops.fmax(0.0, glp + ec - k_l), glp)
    gln1 = ops.if_else(live, ops.fmax(0.0, gln - ec - k_l), gln)
    alarm = (ops.fmax(gp1, gn1) > h) + (ops.fmax(glp1, gln1) > h_l) > 0.5
    # the reading away from the model: beyond 2 innovation standard deviations, or a CUSUM alarms
    away = live * (((e * e) > 4.0) + alarm > 0.5)
    # how noisy the reading itself has been, whatever the model says: a moving mean over n_bias samples of
    # (m[n] − m[n−1])² / 2R, about 1 for a reading with the declared noise, about 0 for an exact or quantised
    # reading of a plant at rest (a model-free measure: neither the filter's transient nor a model error enters)
    step = ops.if_else(seen, mi - z_last, 0.0)
    var1 = ops.if_else(fin * seen, var + (step * step / (2.0 * Ri) - var) / ops.fmax(n_bias, 1.0), var)
    seen1 = ops.if_else(fin, 1.0, seen)
    return (st, b, cnt, acc, ok, flat, z_last, miss, s, fin, raw, in_bias, corrected, gp1, gn1, alarm, cnth, acch, away,
            glp1, gln1, var1, var0, live, outlier, seen1, conv1)


def _channel_state(ops: Ops, c: tuple[Any, ...], mi: Scalar, lo: float, hi: float, ok: tuple[Scalar, Scalar], k: Scalar,
                   n_flat: Scalar, n_drop: Scalar, n_bias: Scalar, n_rec: Scalar) -> tuple[Scalar, Scalar, list[Scalar], Scalar]:
    """One channel's new state, memory, measurement for the update and use (the second pass of :func:`monitor_step`);
    ``ok``: the model agrees (no mismatch); that and no other channel beyond the gate."""
    sensor_ok, gate_ok = ok
    (st, b, cnt, acc, ok, flat, z_last, miss, s, fin, raw, in_bias, corrected, gp1, gn1, alarm, cnth, acch, away,
     glp1, gln1, var1, var0, live, outlier, seen1, conv1) = c
    # unchanged, bit for bit, and strictly inside the declared range (a level pinned at a bound, e.g. an
    # empty tank, is flat for a physical reason)
    same = fin * (mi <= z_last) * (mi >= z_last) * (mi > lo) * (mi < hi)
    flat1 = ops.if_else(same, flat + 1.0, 0.0)
    zl1 = ops.if_else(fin, mi, z_last)
    miss1 = ops.if_else(fin, 0.0, miss + 1.0)
    # frozen = the reading stops following the model while the model moves, or stops being noisy: a repeat
    # alone is no evidence (a plant at rest, a noise-free or quantised reading repeats); unchanged for n_flat
    # samples *and* either away from the model's prediction (|e| > 2, or a CUSUM alarms; not in the start-up
    # period) or, before the run began, as noisy as declared (mean (Δm)²/2R ≥ 1/4 when the run began: such a
    # reading does not repeat by chance; this one needs no model, so it holds in the start-up period too)
    var01 = ops.if_else(flat1 > 1.5, var0, var1)  # the noise level when the run began
    stuck_now = (n_flat > 0.5) * (flat1 >= n_flat) * fin * ((live * away + (var01 >= 0.25)) > 0.5)
    drop_now = miss1 >= n_drop
    healthy = _is(st, HEALTHY)
    lost = _is(st, STUCK) + _is(st, DROPOUT)  # excluded until it reads well again

    # recovery of a stuck or dropped-out channel: changing, finite, CUSUM quiet
    good = fin * (flat1 < 0.5) * (alarm < 0.5)
    ok1 = ops.if_else(good, ok + 1.0, 0.0)
    # (a stuck one after n_rec; a dropped-out one after n_drop: a value that comes back is not suspect as a frozen one)
    recovered = _is(st, STUCK) * (ok1 >= n_rec) + _is(st, DROPOUT) * (ok1 >= n_drop)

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
    # no fault: within the detectable shift 2k√s *and* within two standard errors of the window's mean,
    # 2√(s/n) (a real offset of 2k√s or more is not cleared by the noise of its own estimate)
    cleared = done * (b1 * b1 <= 4.0 * k * k * s) * (b1 * b1 * ops.fmax(n_bias, 1.0) <= 4.0 * s)
    # an offset is constant; a residual that grows over the window is the model drifting away (a process
    # fault, e.g. a leak the other channels cannot show while this one is excluded): from the sixth sample on,
    # the mean of the samples after the first three against theirs, beyond 10 % of the mean and 4 standard
    # errors. Dismissed, the mismatch flag set. (Keeping the channel excluded instead, as a drifting sensor
    # would want, cost the declared process faults up to 90x in J: docs/faults.md)
    second = cnt1 - cnth1
    ready = estimating * (second >= 3.0)
    d = (acc1 - acch1) / ops.fmax(second, 1.0) - acch1 / ops.fmax(cnth1, 1.0)
    bm = acc1 / ops.fmax(cnt1, 1.0)
    drifted = ready * (d * d > 0.01 * bm * bm + 16.0 * s * (1.0 / ops.fmax(cnth1, 1.0) + 1.0 / ops.fmax(second, 1.0)))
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
    glp2 = ops.if_else(reset_g, 0.0, glp1)
    gln2 = ops.if_else(reset_g, 0.0, gln1)
    fresh_bias = new_bias * now_bias  # the alarm sample is the first of the estimate
    keep_w = now_bias * (1 - drifted)  # the window goes on
    acc2 = ops.if_else(fresh_bias, raw, ops.if_else(keep_w, acc1, 0.0))
    cnt2 = ops.if_else(fresh_bias, 1.0 * fin, ops.if_else(keep_w, cnt1, 0.0))
    acch2 = ops.if_else(fresh_bias, raw, ops.if_else(keep_w, acch1, 0.0))  # the first three: as acc2, cnt2
    cnth2 = ops.if_else(fresh_bias, 1.0 * fin, ops.if_else(keep_w, cnth1, 0.0))
    b2 = ops.if_else(now_bias, b1, 0.0)
    ok2 = ops.if_else(entered, 0.0, ok1)
    gated1 = outlier * gate_ok  # not against a model found wrong (mismatch), nor with others beyond the gate too
    use = (now_healthy + now_bias * (cnt2 >= n_bias)) * (1 - gated1)
    m_used = mi - ops.if_else(now_bias * (cnt2 >= n_bias), b2, 0.0)
    return m_used, ops.if_else(use, 1.0, 0.0), [st1, gp2, gn2, flat1, zl1, miss1, b2, cnt2, acc2, ok2, cnth2, acch2,
                                                glp2, gln2, var1, var01, gated1, seen1, conv1], drifted
