"""Sensor fault detection, isolation and accommodation.

References independent of rkctl.algebra.fdi: Page's two-sided CUSUM and the
innovation variance hᵀPh + R written out in numpy; the mean of the residuals
for the offset estimate. Then the closed-loop targets on the three-tank
(docs/faults.md) and no false alarm in the fault-free cases.
"""

from __future__ import annotations

import itertools
import math
import sys

import numpy as np
import pytest

from rkctl.algebra.fdi import BIAS, DROPOUT, GLOBAL, HEALTHY, MEMORY, STATES as STATES_, STUCK, initial_memory, memory_size, monitor_step
from rkctl.algebra.fdi import SETTINGS as FDI_SETTINGS
from rkctl.algebra.ops import FLOAT
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.settings import FDI_OFF, row
from rkctl.studies.fault_report import fault_response

M = len(MEMORY)
EPS = sys.float_info.epsilon
_BASE = {"k": 1.0, "h": 40.0, "flat": 10.0, "dropout": 3.0, "bias_samples": 30.0, "recover": 30.0, "quiet": 300.0, "startup": math.inf,
         "tau": math.inf, "k_large": 2.0, "h_large": math.inf, "gate": math.inf, "eps": EPS}


def _set(**kw: float) -> list[float]:
    """The monitor's settings vector, by name (the order is :data:`rkctl.algebra.fdi.SETTINGS`'s)."""
    return [float({**_BASE, **kw}[n]) for n in FDI_SETTINGS]


SET = _set()


def page_cusum(e, k, h):
    """Textbook two-sided CUSUM (Page 1954): the first index with max(g+, g-) > h, and the statistics."""
    gp = gn = 0.0
    hist = []
    for n, v in enumerate(e):
        gp, gn = max(0.0, gp + v - k), max(0.0, gn - v - k)
        hist.append((gp, gn))
        if max(gp, gn) > h:
            return n, hist
    return None, hist


def _run(z_seq, m_pred_seq, *, H=(1.0,), P=(0.0,), R=(1.0,), settings=SET, n=1, nm=1, lo=None, hi=None):
    mem = initial_memory(nm)
    lo, hi = lo or [-math.inf] * nm, hi or [math.inf] * nm
    out = []
    for z, mp in zip(z_seq, m_pred_seq):
        zu, mask, mem = monitor_step(FLOAT, mem, list(z), list(mp), list(H), list(P), list(R), lo, hi, settings, n, nm)
        out.append((zu, mask, list(mem)))
    return out


def test_innovation_variance_is_h_P_h_plus_R_with_a_full_P_and_H():
    """s_i = h_iᵀ P h_i + R_i (numpy) for a non-diagonal P and an H that is not I: e_i = ν_i / √s_i drives the CUSUM."""
    rng = np.random.default_rng(1)
    nx, nm = 3, 2
    A = rng.normal(size=(nx, nx))
    P = A @ A.T * 1e-3 + np.eye(nx) * 1e-4
    H = rng.normal(size=(nm, nx))
    R = np.array([2e-3, 5e-4])
    s = np.einsum("ij,jk,ik->i", H, P, H) + R
    nu = np.array([0.7, -0.3]) * np.sqrt(s)
    z, m_pred = list(nu + 0.5), [0.5, 0.5]
    _, _, mem = monitor_step(FLOAT, initial_memory(nm), z, m_pred, H.T.ravel().tolist(), P.ravel().tolist(), R.tolist(),
                             [-math.inf] * nm, [math.inf] * nm, _set(k=0.1), nx, nm)
    # one sample: g+ = max(0, e - k), g- = max(0, -e - k)
    np.testing.assert_allclose([mem[1], mem[2]], [0.7 - 0.1, 0.0], rtol=1e-12)
    np.testing.assert_allclose([mem[M + 1], mem[M + 2]], [0.0, 0.3 - 0.1], rtol=1e-12)


@pytest.mark.parametrize("shift", [0.0, 0.6, 2.0, -1.5])
def test_detection_is_pages_cusum(shift):
    """Alarm sample and statistics equal Page's CUSUM on e = (z − m)/√R, for noise with and without a shift."""
    rng = np.random.default_rng(4)
    R, k, h = 0.04, 0.5, 12.0
    e = rng.normal(size=400) + np.r_[np.zeros(100), np.full(300, shift)]
    z = 0.3 + e * math.sqrt(R)
    e_used = (z - 0.3) / math.sqrt(R)  # what the monitor sees, rounded as it rounds
    ref, hist = page_cusum(e_used, k, h)
    out = _run([[v] for v in z], [[0.3]] * len(z), R=(R,), settings=_set(k=k, h=h, flat=0.0))
    states = [o[2][0] for o in out]
    got = next((n for n, s in enumerate(states) if s == BIAS), None)
    assert got == ref
    stop = ref if ref is not None else len(z)
    for n in range(stop):  # before the alarm the memory holds Page's statistics
        assert (out[n][2][1], out[n][2][2]) == pytest.approx(hist[n], rel=1e-12, abs=1e-12)
    if shift == 0.0:
        assert ref is None  # 400 samples of N(0, 1) stay under h = 12
    elif abs(shift) >= 2.0:
        assert 100 <= ref <= 110


def test_bias_is_estimated_as_the_mean_residual_then_corrected():
    """An offset of 0.05 on a channel with σ = 0.01: excluded for bias_samples samples, then z − b̂ with b̂ = mean residual."""
    rng = np.random.default_rng(2)
    N, onset, nb = 200, 50, 30
    noise = 0.01 * rng.normal(size=N)
    z = 0.2 + noise + np.where(np.arange(N) >= onset, 0.05, 0.0)
    out = _run([[v] for v in z], [[0.2]] * N, R=(1e-4,), settings=_set(h=20.0, flat=0.0, bias_samples=float(nb)))
    st = [o[2][0] for o in out]
    n0 = st.index(BIAS)
    assert n0 == onset + 4  # a 5 sigma shift, k = 1, h = 20: (5 - 1) per sample passes h on the fifth
    b_ref = float(np.mean(z[n0:n0 + nb] - 0.2))
    for n in range(n0, n0 + nb - 1):
        assert out[n][1] == [0.0]  # excluded while the offset is estimated
    n1 = n0 + nb - 1
    assert out[n1][2][MEMORY.index("bias")] == pytest.approx(b_ref, rel=1e-12)
    assert abs(b_ref - 0.05) < 0.01
    assert out[n1][1] == [1.0] and out[n1][0][0] == pytest.approx(z[n1] - b_ref, rel=1e-14)
    assert all(s == BIAS for s in st[n0:])  # the offset stays


def test_stuck_dropout_and_recovery():
    """A reading frozen while the model moves is stuck after `flat` samples, NaNs a dropout after `dropout`; a stuck channel
    clears after `recover` good samples, a dropped-out one after `dropout`."""
    rng = np.random.default_rng(3)
    N = 300
    m_pred = [0.1 + (0.001 * min(max(n - 50, 0), 10) if n < 120 else 0.0) for n in range(N)]  # the model moves 1 mm/sample
    z = list(np.array(m_pred) + 0.001 * rng.normal(size=N))
    for n in range(50, 120):
        z[n] = z[49]  # frozen at its last value: from sample 54 on more than 3 σ from the model
    for n in range(200, 210):
        z[n] = math.nan
    out = _run([[v] for v in z], [[v] for v in m_pred], R=(1e-6,), settings=_set())
    st = [o[2][0] for o in out]
    assert st[49] == HEALTHY and st.index(STUCK) == 59  # 10 unchanged readings: 50..59
    assert all(o[1] == [0.0] for o in out[59:120])  # excluded while stuck
    assert st[148] == STUCK and st[149] == HEALTHY  # 30 changing, consistent readings clear it (120..149)
    assert st[201] == HEALTHY and st[202] == DROPOUT  # third missing value
    assert all(o[1] == [0.0] for o in out[202:212])
    assert st[211] == DROPOUT and st[212] == HEALTHY  # finite again from 210: `dropout` = 3 samples clear it


def test_a_reading_at_its_declared_bound_is_not_stuck():
    """An empty tank reads exactly 0 for ever, even while the model says otherwise: flat for a physical reason."""
    pred = [[0.01]] * 50 + [[0.31]] * 20  # 10 σ away from the readings
    out = _run([[0.0]] * 50 + [[0.3]] * 20, pred, R=(1e-6,), lo=[0.0], hi=[0.6], settings=_set(h=math.inf))
    states = [o[2][0] for o in out]
    assert states[:50] == [HEALTHY] * 50
    assert states[59] == HEALTHY and states[60] == STUCK  # the same 0.3 inside the range is: 51..60 unchanged


@pytest.mark.parametrize("eps", [EPS, 2.0**-23])
def test_a_steady_or_quantised_reading_that_follows_the_model_is_not_stuck(eps):
    """A plant at rest read exactly, or a level quantised to 1 mm (σ declared 1 mm): repeats, but no stuck sensor."""
    steady = _run([[0.3]] * 400, [[0.3]] * 400, R=(1e-8,), settings=_set(eps=eps))
    assert all(o[2][0] == HEALTHY and o[1] == [1.0] for o in steady)
    rng = np.random.default_rng(9)
    level = 0.3 + 0.0004 * np.sin(np.arange(400) / 40.0)  # moves by less than a quantum for tens of samples
    z = np.round((level + 0.0002 * rng.normal(size=400)) * 1000.0) / 1000.0
    quant = _run([[v] for v in z], [[v] for v in level], R=(1e-6,), settings=_set(eps=eps))
    assert max(sum(1 for _ in g) for _, g in itertools.groupby(z)) >= 10  # it does repeat for longer than `flat`
    assert all(o[2][0] == HEALTHY for o in quant)


def _start_up_end(R, p, tau, start):
    """The first sample (0-based) judged after the start, written out: x̂[0]'s error √R shrinks per sample by the
    update's share R/s (s = p + R) and by the plant's mode, 1/(1 + 1/τ); judged once √R·left <= start·√s."""
    s, left = p + R, 1.0
    for n in range(100000):
        left *= (R / s) / (1.0 + 1.0 / tau)
        if left * left * R <= start * start * s:
            return n, 1.0 - left
    return None, 1.0 - left


@pytest.mark.parametrize("p, tau, end", [(0.25e-4, 40.0, 5), (0.0, 40.0, 56), (0.25e-4, math.inf, 5), (0.0, 10.0, 14)])
def test_the_start_up_ends_when_the_initial_error_is_worked_off(p, tau, end):
    """R = 1e-4, a prior hPh = p < R: a constant 1 σ residual raises the CUSUM (k = 0.25) only from the sample the
    error left of x̂[0] falls under 0.25 σ: the filter's share (p = R/4: 1/5 per sample) and the plant's mode (τ samples)
    each shorten it; `conv` holds 1 − the error left."""
    R, N = 1e-4, 80
    n_end, conv = _start_up_end(R, p, tau, 0.25)
    # by hand, the bound √(0.0625 s/R) = 0.2795 (p = R/4) or 0.25 (p = 0): (0.8·40/41)^6 = 0.226 < 0.2795 < 0.290 = (0.8·40/41)^5;
    # (40/41)^57 = 0.245 < 0.25 < 0.251 = (40/41)^56; 0.8^6 = 0.262 < 0.2795 < 0.328 = 0.8^5; (10/11)^15 = 0.239 < 0.25 < 0.263
    assert n_end == end
    sd = math.sqrt(p + R)
    out = _run([[0.3 + sd]] * N, [[0.3]] * N, P=(p,), R=(R,), settings=_set(k=0.25, h=1e3, startup=0.25, tau=tau, flat=0.0))
    g = [o[2][1] for o in out]
    assert all(v == 0.0 for v in g[:n_end]) and g[n_end] == pytest.approx(0.75, rel=1e-12)
    assert g[n_end + 1] == pytest.approx(1.5, rel=1e-12)
    conv_n = [o[2][MEMORY.index("conv")] for o in out]
    assert conv_n[n_end] == pytest.approx(conv, rel=1e-12)


def test_no_alarm_from_the_start_up_transient():
    """x̂[0] from one reading 1 σ off, worked off by the plant's mode (τ = 40 samples): without the start-up the
    CUSUM (k = 0.25, h = 8) takes the transient for an offset; with it (ended at 0.25 σ, sample 56) none. A channel
    whose prior already covers R (hPh >= R: the filter counts x̂[0]'s error) has no start-up: a 1 σ offset raises
    its CUSUM from the first sample."""
    N, R, tau = 300, 1e-4, 40.0
    m_pred = [[0.2 - 0.01 * math.exp(-(n + 1) / tau)] for n in range(N)]
    z = [[0.2]] * N
    held = _run(z, m_pred, R=(R,), settings=_set(k=0.25, h=8.0, startup=0.25, tau=tau, flat=0.0))
    assert all(o[2][0] == HEALTHY for o in held) and all(o[2][1] == 0.0 for o in held)
    free = _run(z, m_pred, R=(R,), settings=_set(k=0.25, h=8.0, flat=0.0))
    assert BIAS in [o[2][0] for o in free]
    covered = _run([[0.2 + math.sqrt(2 * R)]] * 5, [[0.2]] * 5, P=(R,), R=(R,), settings=_set(k=0.25, h=10.0, startup=0.25, tau=tau))
    assert covered[0][2][1] == pytest.approx(0.75, rel=1e-12)


def test_the_large_shift_cusum_of_the_bank_is_pages_cusum_on_the_clipped_innovation():
    """k_large = 2, h_large = 3.56, gate = 5: Page's CUSUM on clip(e, ±5); an 8 σ step alarms on its second sample."""
    rng = np.random.default_rng(12)
    R = 1e-4
    e = rng.normal(size=300) + np.r_[np.zeros(200), np.full(100, 8.0)]
    z = 0.3 + e * math.sqrt(R)
    e_used = np.clip((z - 0.3) / math.sqrt(R), -5.0, 5.0)
    ref, hist = page_cusum(e_used, 2.0, 3.56)
    out = _run([[v] for v in z], [[0.3]] * len(z), R=(R,), settings=_set(h=math.inf, h_large=3.56, gate=5.0, flat=0.0))
    st = [o[2][0] for o in out]
    got = st.index(BIAS)
    assert got == ref and 200 <= ref <= 201
    gl = MEMORY.index("gl_pos")
    for n in range(ref):
        assert (out[n][2][gl], out[n][2][gl + 1]) == pytest.approx(hist[n], rel=1e-12, abs=1e-12)


def test_a_spike_is_gated_for_its_sample_only():
    """Ten single-sample 10 σ spikes: each sample excluded, the channel stays healthy (the clipped spike does not reach h)."""
    rng = np.random.default_rng(13)
    N, R = 600, 1e-4
    z = 0.3 + math.sqrt(R) * rng.normal(size=N)
    spikes = list(range(100, 600, 50))
    z[spikes] += 10 * math.sqrt(R)
    out = _run([[v] for v in z], [[0.3]] * N, R=(R,), settings=_set(k=0.5, h=12.0, h_large=3.56, gate=5.0))
    assert all(o[2][0] == HEALTHY for o in out)
    assert [n for n, o in enumerate(out) if o[1] == [0.0]] == spikes
    plain = _run([[v] for v in z], [[0.3]] * N, R=(R,), settings=_set(k=0.5, h=12.0, h_large=3.56))
    assert BIAS in [o[2][0] for o in plain]  # without the gate the large-shift CUSUM takes each spike for an offset


def test_the_gate_excludes_one_reading_of_one_channel():
    """gate = 5 σ: a lone 8 σ reading is excluded for its sample; two in a row, the second is used (a persistent shift is
    the CUSUMs'); 8 σ on both channels on one sample is the process moving: neither is excluded."""
    N, R = 40, 1e-4
    z = np.c_[0.2 + _alternating(N, 0.001), 0.3 + _alternating(N, 0.001)]
    z[10, 0] += 0.08  # one channel, one sample
    z[20:22, 0] += 0.08  # one channel, two samples in a row
    z[30, :] += 0.08  # both channels, one sample
    out = _run(z.tolist(), [[0.2, 0.3]] * N, H=(1.0, 0.0, 0.0, 1.0), P=(0.0,) * 4, R=(R, R), n=2, nm=2,
               settings=_set(h=math.inf, gate=5.0, flat=0.0))
    used = [o[1] for o in out]
    assert [n for n in range(N) if used[n] != [1.0, 1.0]] == [10, 20]
    assert used[10] == used[20] == [0.0, 1.0] and used[21] == used[30] == [1.0, 1.0]
    assert out[10][2][MEMORY.index("gated")] == 1.0 and out[21][2][MEMORY.index("gated")] == 0.0


def test_a_noisy_reading_that_freezes_is_stuck_while_the_model_stands_still():
    """A channel as noisy as declared (mean e² ≈ 1) never repeats: 10 repeats are a frozen sensor even at rest."""
    rng = np.random.default_rng(14)
    N, R = 300, 1e-4
    z = list(0.3 + math.sqrt(R) * rng.normal(size=N))
    for n in range(150, N):
        z[n] = z[149]
    out = _run([[v] for v in z], [[0.3]] * N, R=(R,), settings=_set())
    st = [o[2][0] for o in out]
    assert st.index(STUCK) == 159 and HEALTHY not in st[159:]


def test_a_real_offset_is_not_cleared_by_the_noise_of_its_estimate():
    """A 0.4 σ offset, k = 0.25: within 2k√s = 0.5 σ, but an estimate over 30 samples has a standard error of
    0.18 σ, so 0.4 σ is a real offset (more than 2 standard errors): kept and corrected to the end."""
    N, sd = 600, 0.03
    z = 0.2 + np.where(np.arange(N) >= 100, 0.4 * sd, 0.0)
    out = _run([[v] for v in z], [[0.2]] * N, R=(sd**2,), settings=_set(k=0.25, h=18.8, flat=0.0))
    st = [o[2][0] for o in out]
    n0 = st.index(BIAS)
    assert 100 + 120 <= n0 <= 100 + 130  # (0.4 − 0.25) per sample passes 18.8 after 126 samples
    assert all(v == BIAS for v in st[n0:])  # isolated once, corrected to the end
    assert out[-1][2][MEMORY.index("bias")] == pytest.approx(0.4 * sd, rel=1e-9)
    assert out[-1][0][0] == pytest.approx(0.2, rel=1e-12)


def test_a_growing_residual_is_the_model_not_an_offset():
    """One channel only (nm = 1): a residual that ramps over the offset window is dismissed as a model mismatch."""
    rng = np.random.default_rng(6)
    N = 200
    z = 0.2 + 0.01 * rng.normal(size=N) + np.clip((np.arange(N) - 50) * 0.02, 0, None)  # 2 sigma per sample
    out = _run([[v] for v in z], [[0.2]] * N, R=(1e-4,), settings=_set(h=20.0))
    st = [o[2][0] for o in out]
    n0 = st.index(BIAS)
    n1 = next(n for n in range(n0, N) if st[n] == HEALTHY)
    assert n0 + 5 <= n1 < n0 + 29 and out[n1][2][M] == 1.0  # dismissed within the window, mismatch set
    assert BIAS not in st[n1:]
    step = 0.2 + 0.01 * rng.normal(size=N) + np.where(np.arange(N) >= 50, 0.05, 0.0)
    out = _run([[v] for v in step], [[0.2]] * N, R=(1e-4,), settings=_set(h=20.0))
    assert [o[2][0] for o in out][-1] == BIAS and out[-1][2][M] == 0.0  # a constant offset is kept


def test_a_model_mismatch_is_not_a_sensor_fault():
    """Two channels that drift away from the model one after the other: offsets dismissed, no new one isolated."""
    N = 300
    rng = np.random.default_rng(5)
    w = 0.01 * rng.normal(size=(N, 2))  # σ = 0.01 = √R
    ramp = np.clip((np.arange(N) - 50) * 0.002, 0, None)  # a process fault: both channels leave the model
    z = [[0.2 + ramp[n] + w[n, 0], 0.3 + (ramp[n - 20] if n >= 20 else 0.0) + w[n, 1]] for n in range(N)]
    out = _run(z, [[0.2, 0.3]] * N, H=(1.0, 0.0, 0.0, 1.0), P=(0.0, 0.0, 0.0, 0.0), R=(1e-4, 1e-4), n=2, nm=2)
    first = [o[2][0] for o in out].index(BIAS)  # the first channel alone looks like an offset at first
    mism = [o[2][2 * M] for o in out]
    n_m = mism.index(1.0)
    assert first < n_m < first + 40
    assert all(o[2][0] == HEALTHY and o[2][M] == HEALTHY for o in out[n_m:])  # dismissed, none isolated again
    assert all(o[1] == [1.0, 1.0] for o in out[n_m:])  # both used as measured
    assert len(initial_memory(2)) == memory_size(2) == 2 * M + 2
    # with the outlier gate and the large-shift CUSUM on: the same verdict, and no reading is gated against the
    # model once it is found wrong, though the readings end 50 σ from it
    gated = _run(z, [[0.2, 0.3]] * N, H=(1.0, 0.0, 0.0, 1.0), P=(0.0, 0.0, 0.0, 0.0), R=(1e-4, 1e-4), n=2, nm=2,
                 settings=_set(gate=5.0, h_large=3.56))
    n_g = [o[2][2 * M] for o in gated].index(1.0)
    assert first < n_g <= n_m  # found sooner: the large-shift CUSUM
    assert all(o[1] == [1.0, 1.0] and o[2][MEMORY.index("gated")] == 0.0 for o in gated[n_g:])
    assert abs(z[-1][0] - 0.2) > 50 * 0.01


# --------------------------------------------------------------------------- the rules at the rows' defaults, exact samples
def _defaults(**over):
    """The FDI settings block at the settings rows' defaults, in the order of rkctl.algebra.fdi.SETTINGS (ε: double),
    but for the start-up (off: these exact samples have no start-up transient; it has its own tests above)."""
    over = {"startup": math.inf, "tau": math.inf, **over}
    return [float(over.get(n, EPS if n == "eps" else row("fdi_" + n).default)) for n in FDI_SETTINGS]


#: Samples without any alarm after which the model-mismatch flag clears, at the defaults (docs: 10·fdi_recover = 300).
QUIET = 300


def _alternating(n, d):
    """±d, alternating: a reading that never repeats (never stuck) and whose mean over an even count is 0."""
    return d * (1.0 - 2.0 * (np.arange(n) % 2))


def bank_first_alarm(e, k, h, k_l, h_l, gate):
    """The first index where either CUSUM of the bank, Page's two-sided CUSUM with (k, h) and with (k_l, h_l), on the
    innovation clipped to ±gate, passes its threshold (None if never)."""
    e = np.clip(np.asarray(e, float), -gate, gate)
    a, b = page_cusum(e, k, h)[0], page_cusum(e, k_l, h_l)[0]
    return min(v for v in (a, b, math.inf) if v is not None)


@pytest.mark.parametrize("k", [0.3, 0.15])
@pytest.mark.parametrize("inside", [True, False])
def test_an_offset_within_the_detectable_shift_is_cleared(k, inside):
    """An offset estimated within both the detectable shift 2k√s and two standard errors of its own estimate, 2√(s/n)
    (n = fdi_bias_samples), is no fault: the channel is healthy again the sample the estimate completes; 0.5 % above the
    smaller of the two, it is kept and corrected. s = hPh + R = 2·0.25·2 + 1.25. k = 0.3: the standard error binds
    (2√(1/30) = 0.365 < 0.6); k = 0.15: the detectable shift (0.3 < 0.365)."""
    H, P, R = 2.0, 0.25, 1.25
    s = H * P * H + R
    nb = int(row("fdi_bias_samples").default)
    thr = min(2.0 * k * math.sqrt(s), 2.0 * math.sqrt(s / nb))
    assert (thr < 2.0 * k * math.sqrt(s)) == (k == 0.3)
    b = thr * (0.995 if inside else 1.005)
    N, onset = 1000, 20
    z = _alternating(N, 0.05) + np.where(np.arange(N) >= onset, b, 0.0)
    n0, _ = page_cusum(z / math.sqrt(s), k, 40.0)
    assert n0 == bank_first_alarm(z / math.sqrt(s), k, 40.0, 2.0, 3.56, 5.0)  # the large-shift CUSUM does not see it
    st_ = _defaults(k=k)
    out = _run([[v] for v in z], [[0.0]] * N, H=(H,), P=(P,), R=(R,), settings=st_)
    st = [o[2][0] for o in out]
    assert st.index(BIAS) == n0 and all(v == BIAS for v in st[n0:n0 + nb - 1])
    assert all(o[1] == [0.0] for o in out[n0:n0 + nb - 1])  # excluded while the offset is estimated
    done = n0 + nb - 1
    b_hat = float(np.mean(z[n0:n0 + nb]))
    assert b_hat == pytest.approx(b, rel=1e-12)
    if inside:
        assert st[done] == HEALTHY and out[done][1] == [1.0] and out[done][0] == [z[done]]  # used as measured
    else:
        assert st[done] == BIAS and out[done][1] == [1.0] and out[done][0][0] == pytest.approx(z[done] - b_hat, rel=1e-12)


def test_the_mismatch_flag_clears_after_the_quiet_period_at_the_defaults():
    """Both channels alarm on the same sample (a process fault): the mismatch flag is set there; it clears exactly QUIET
    samples after the last alarm of any channel, and an alarm of one channel meanwhile starts the quiet period again.
    No offset is isolated while it is set. Shifts of 1.5 σ: the small-shift CUSUM's (k = 1, h = 40), under the large-shift
    CUSUM's reference (2 σ) and the gate (5 σ)."""
    N = 700
    z = np.c_[0.2 + _alternating(N, 0.01), 0.3 + _alternating(N, 0.01)]
    a0, _ = page_cusum(np.r_[np.zeros(10), np.full(200, 1.5)] + _alternating(210, 0.01), 1.0, 40.0)
    z[10:a0 + 1] += 1.5  # both, until they alarm (+0.5 per sample: about 80 samples)
    a1, _ = page_cusum((z[:, 1] - 0.3)[:a0 + 1], 1.0, 40.0)
    assert a1 == a0 == bank_first_alarm((z[:, 0] - 0.2)[:a0 + 1], 1.0, 40.0, 2.0, 3.56, 5.0)
    late, _ = page_cusum(np.r_[np.full(200, 1.5)] + _alternating(200, 0.01), 1.0, 40.0)
    z[200:200 + late + 1, 0] += 1.5  # later one channel alone, until it alarms
    out = _run(z.tolist(), [[0.2, 0.3]] * N, H=(1.0, 0.0, 0.0, 1.0), P=(0.0,) * 4, R=(1.0, 1.0), settings=_defaults(), n=2, nm=2)
    flag = [o[2][2 * M + GLOBAL.index("mismatch")] for o in out]
    assert flag[a0 - 1] == 0.0 and flag[a0] == 1.0
    last = 200 + late  # the single channel's alarm (page_cusum from its restart after a0)
    assert page_cusum((z[a0 + 1:, 0] - 0.2), 1.0, 40.0)[0] + a0 + 1 == last
    assert all(v == 1.0 for v in flag[a0:last + QUIET]), flag.index(0.0, a0)
    assert all(v == 0.0 for v in flag[last + QUIET:])
    assert all(o[2][0] == HEALTHY and o[2][M] == HEALTHY for o in out)  # dismissed as the model's, never a sensor's
    # without the second alarm the flag clears QUIET samples after the first
    z2 = z.copy()
    z2[200:200 + late + 1, 0] -= 1.5
    out2 = _run(z2.tolist(), [[0.2, 0.3]] * N, H=(1.0, 0.0, 0.0, 1.0), P=(0.0,) * 4, R=(1.0, 1.0), settings=_defaults(), n=2, nm=2)
    flag2 = [o[2][2 * M + GLOBAL.index("mismatch")] for o in out2]
    assert flag2[a0 + QUIET - 1] == 1.0 and flag2[a0 + QUIET] == 0.0


def _drift_sample(res, s, first=3):
    """The growing-residual rule of the docstring, written out: the first window sample j (1-based) from which the mean
    of samples first+1..j differs from the mean of the first ``first`` by more than √(b̄²/100 + 16 s (1/first + 1/n₂)),
    b̄ the mean of samples 1..j, n₂ = j − first >= 3 (from the sixth sample on for first = 3); None if never."""
    res = np.asarray(res, float)
    for j in range(first + 3, len(res) + 1):
        a, b2 = res[:first], res[first:j]
        bm = float(np.mean(res[:j]))
        if (np.mean(b2) - np.mean(a)) ** 2 > bm * bm / 100 + 16 * s * (1 / first + 1 / len(b2)):
            return j
    return None


@pytest.mark.parametrize("offset, jump, j_ref", [(6.0, 10.0, 6), (100.0, 12.0, 6), (100.0, 8.0, None)])
def test_the_growing_residual_rule_compares_the_first_three_samples_with_the_rest(offset, jump, j_ref):
    """An offset whose residual jumps after the window's third sample: dismissed as the model's (healthy, mismatch flag
    set) on the sample the rule written out here says (the sixth); with a first window of two or four samples the rule
    would fire on another sample. 100 σ + 12 σ (12 % of it) is a growth; 100 σ + 8 σ (8 %, < 10 %) is not: kept."""
    N = 120
    z = _alternating(N, 0.01)
    z[10:] += offset
    n0 = bank_first_alarm(z, 1.0, 40.0, 2.0, 3.56, 5.0)  # clipped to 5 σ: the large-shift CUSUM's +3 twice
    assert n0 == 11
    z[n0 + 3:] += jump
    window = z[n0:n0 + int(row("fdi_bias_samples").default)]
    j = _drift_sample(window, 1.0)
    assert j == j_ref
    out = _run([[v] for v in z], [[0.0]] * N, settings=_defaults())
    st = [o[2][0] for o in out]
    assert st.index(BIAS) == n0
    if j is None:  # a constant offset after all: kept through the window
        assert all(v == BIAS for v in st[n0:n0 + 40])
        return
    if offset == 6.0:  # the first three samples, not two or four
        assert {_drift_sample(window, 1.0, 2), _drift_sample(window, 1.0, 4)} == {5, 7}
    assert st[n0:n0 + j - 1] == [BIAS] * (j - 1) and st[n0 + j - 1] == HEALTHY
    assert out[n0 + j - 2][2][M + GLOBAL.index("mismatch")] == 0.0 and out[n0 + j - 1][2][M + GLOBAL.index("mismatch")] == 1.0
    # a constant offset (no jump) is kept through the window
    z2 = _alternating(N, 0.01)
    z2[10:] += offset
    assert _drift_sample(z2[n0:n0 + 30], 1.0) is None
    out2 = _run([[v] for v in z2], [[0.0]] * N, settings=_defaults())
    assert all(o[2][0] == BIAS for o in out2[n0:n0 + 40])


def test_a_stuck_channel_keeps_no_cusum_memory():
    """A channel frozen 3 sigma away from the model for 60 samples accumulates no CUSUM evidence while it is excluded
    (the large-shift CUSUM off: its alarms, +1 per sample past 3.56, would restart the small one every fourth sample
    and hide what is kept):
    readings 1.5 sigma off afterwards (no alarm within 30 samples from zero: +0.5 per sample) clear it after exactly
    fdi_recover = 30 samples, as from a fresh start."""
    rng = np.random.default_rng(3)
    N = 200
    z = list(0.1 + 0.001 * rng.normal(size=N))
    for n in range(50, 120):
        z[n] = 0.1 + 0.003  # frozen, 3 sigma off
    for n in range(120, N):
        z[n] = 0.1 + 0.0015 + 0.0002 * (1 - 2 * (n % 2))  # changing, 1.5 ± 0.2 sigma off
    out = _run([[v] for v in z], [[0.1]] * N, R=(1e-6,), settings=_defaults(h_large=math.inf))
    st = [o[2][0] for o in out]
    assert st[59] == HEALTHY and st[60] == STUCK  # 10 unchanged readings: 51..60
    n_rec = int(row("fdi_recover").default)
    assert st[120 + n_rec - 2] == STUCK and st[120 + n_rec - 1] == HEALTHY
    assert all(o[1] == [0.0] for o in out[60:120 + n_rec - 1]) and out[120 + n_rec - 1][1] == [1.0]


# --------------------------------------------------------------------------- the three-tank targets
def _truth_recovery(res, t_fault):
    d = res.data
    return fault_response(d["t"], d["r"], d["y"], t_fault, res.scenario.changes, tol=5e-3, settle=res.scenario.settle_window_s)


@pytest.mark.parametrize("fault", ["bias_h2", "stuck_h2"])
@pytest.mark.parametrize("case", ["nominal", "noise"])
def test_three_tank_sensor_faults_are_detected_and_accommodated(case, fault):
    """Detection, true levels back within 5 mm within 120 s, J within 1.5x of the fault-free run (docs/faults.md).

    The faults start at 150 s. In the noise case that is inside the FDI's start-up (R = 9e-4 exceeds hᵀP⁻h: the
    filter's own transient is not judged until x̂[0]'s error is worked off to fdi_startup = 0.15 σ, about 290 samples
    with the update's share and the plant's τ = 178 s), where only a model-free test acts: the frozen reading, noisy
    before, is stuck within 60 s; the 2 cm offset (0.67 σ), partly absorbed by the filter meanwhile, waits for the
    start-up's end and is then found by the CUSUM (k = 0.25, h = 40) within 350 s of its onset (measured 304 s), and
    the levels are back within 5 mm 120 s after its detection (measured 111 s).
    """
    paper = {"estimator": "paper"}  # docs/faults.md's numbers: the paper's estimator
    base = run_closed_loop(RunConfig(case=case, mode="fused", settings=paper))
    res = run_closed_loop(RunConfig(case=case, fault=fault, mode="fused", settings=paper))
    off = run_closed_loop(RunConfig(case=case, fault=fault, mode="fused", settings={**paper, **FDI_OFF}))
    t_f = res.summary["fault"]["time"]
    ev = res.summary["sensor_faults"]
    assert [e["channel"] for e in ev] == ["m2"] and ev[0]["state"] == fault.split("_")[0]
    delay = ev[0]["detected_s"] - t_f
    resp = _truth_recovery(res, t_f)
    if (case, fault) == ("noise", "bias_h2"):
        assert 0 <= delay <= 350, ev
        assert resp["recovery_s"] is not None and resp["recovery_s"] <= delay + 120, resp
    else:
        assert 0 <= delay <= 60, delay
        assert resp["never_left"] or (resp["recovery_s"] is not None and resp["recovery_s"] <= 120), resp
    assert res.summary["J"] <= 1.5 * base.summary["J"]
    assert off.summary["J"] > res.summary["J"]  # the FDI is what makes the difference
    assert off.summary["sensor_faults"] == []


@pytest.mark.parametrize("controller", ["narma-l2", "gpc"])
@pytest.mark.parametrize("case", ["nominal", "noise", "param"])
def test_no_false_alarm_without_a_fault(case, controller):
    res = run_closed_loop(RunConfig(case=case, controller=controller, mode="fused"))
    assert res.summary["sensor_faults"] == []
    assert not res.data["sensor_state"].any()


def test_object_and_fused_modes_agree_on_the_fdi(tmp_path):
    """The monitor traced into Python and into the fused C: same states, offsets and commands, sample by sample."""
    a = run_closed_loop(RunConfig(case="nominal", fault="bias_h2", steps=400))
    b = run_closed_loop(RunConfig(case="nominal", fault="bias_h2", steps=400, mode="fused"))
    for key in ("sensor_state", "sensor_bias", "u", "x_hat"):
        np.testing.assert_array_equal(a.data[key], b.data[key], err_msg=key)
    assert a.summary["sensor_faults"] == b.summary["sensor_faults"] != []


def test_sensor_events_by_hand():
    """Episodes from per-sample state codes: kinds in order, detection and clearing times, still open at the end."""
    from rkctl.estimation.fdi import sensor_events

    codes = np.zeros((10, 2))
    codes[2:4, 0], codes[4:6, 0], codes[8:, 1] = BIAS, STUCK, DROPOUT
    codes[7, 0] = BIAS  # a second episode, one sample long
    ev = sensor_events(np.arange(10.0) * 2.0, codes, ["a", "b"])
    assert [(e["channel"], e["states"], e["detected_s"], e["cleared_s"]) for e in ev] == [
        ("a", ["bias", "stuck"], 4.0, 12.0), ("a", ["bias"], 14.0, 16.0), ("b", ["dropout"], 16.0, None)]
    assert sensor_events(np.arange(5.0), np.zeros((5, 3)), ["x", "y", "z"]) == []


def test_one_sample_and_many_samples_read_the_memory_alike():
    """ChannelHealth (one sample, the objects' diagnostics) reads a memory as a run's records do (rkctl.algebra.decode)."""
    from rkctl.algebra.decode import sensor_health
    from rkctl.estimation.fdi import ChannelHealth

    rng = np.random.default_rng(8)
    nm = 3
    rows = rng.normal(size=(200, memory_size(nm)))
    for i in range(nm):
        rows[:, M * i] = rng.integers(0, 4, 200)  # state codes
        rows[:, M * i + MEMORY.index("count")] = rng.integers(0, 40, 200)
    rows[5, MEMORY.index("bias")] = math.nan
    codes, offset, used = sensor_health(rows, 30, nm)
    for n, row in enumerate(rows):
        h = ChannelHealth.of_memory(row.tolist(), 30, nm)
        assert [STATES_.index(c.state) for c in h] == codes[n].tolist()
        assert [c.used for c in h] == used[n].tolist() and [c.bias for c in h] == offset[n].tolist()
