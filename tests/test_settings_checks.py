"""rkctl.settings.checks by hand: what each check accepts (and normalises to) and its one-line refusal.

Every expected value and message below is written from the checks' documented
rules (docs/settings.md); none comes from the checks themselves.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import rkctl.settings.checks as ck

INF, NAN = math.inf, math.nan


def _s(name, unit="m", lo=0.0, hi=1.0):
    return SimpleNamespace(name=name, unit=unit, lo=lo, hi=hi)


STATES = [_s("h1", lo=0.0, hi=0.5), _s("h2", lo=0.0, hi=2.0)]
INPUTS = [_s("u1", "m^3/s", 0.0, 1e-4), _s("u2", "m^3/s", 0.0, 2e-4)]
THETA = [_s("a", "-", 0.1, 0.9), _s("b", "-", 0.0, 5.0)]


def test_units_spans_and_plausible_ranges():
    assert ck.common_unit(STATES, "state") == "m" and ck.common_unit([_s("a", "m"), _s("b", "s")], "state") == "state units"
    lo, hi = ck.plausible_range(STATES, 0.25)
    assert lo == [-0.125, -0.5] and hi == [0.625, 2.5]
    lo, hi = ck.plausible_range([_s("x", lo=-INF, hi=INF), _s("y", lo=1.0, hi=INF)], 0.5)
    assert lo == [-INF, 1.0] and hi == [INF, INF]  # unbounded: unchanged
    assert ck.plausible_range(STATES, 0.0) == ([0.0, 0.0], [0.5, 2.0])


def test_covariances_by_hand():
    assert ck.as_covariance(2.0, 2, "Q", "m^2") == [2.0, 0.0, 0.0, 2.0]
    assert ck.as_covariance([1.0, 3.0], 2, "Q", "m^2") == [1.0, 0.0, 0.0, 3.0]
    assert ck.as_covariance([1.0, 0.5, 0.5, 2.0], 2, "Q", "m^2") == [1.0, 0.5, 0.5, 2.0]
    assert ck.as_covariance([[1.0, 0.5], [0.5 * (1 + 1e-13), 2.0]], 2, "Q", "m^2")[1] == pytest.approx(0.5)  # within 1e-12: symmetrised
    for bad, msg in [("x", r"^Q: expected a scalar, \(2,\) variances or an \(2, 2\) matrix \[m\^2\], got 'x'$"),
                     ([1.0, 2.0, 3.0], r"^Q: expected a scalar, \(2,\) variances or an \(2, 2\) matrix \[m\^2\], got shape \(3,\)$"),
                     ([1.0, NAN], r"^Q: entries must be finite \[m\^2\]$"),
                     ([[1.0, 0.5], [0.6, 2.0]], r"^Q: covariance must be symmetric \[m\^2\]$"),
                     ([[1.0, 2.0], [2.0, 1.0]], r"^Q: covariance must be positive definite \[m\^2\], smallest eigenvalue -1$"),
                     (0.0, r"^Q: covariance must be positive definite \[m\^2\], smallest eigenvalue 0$")]:
        with pytest.raises(ValueError, match=msg):
            ck.as_covariance(bad, 2, "Q", "m^2")


def test_measurement_variances_by_hand():
    assert ck.as_diagonal(0.5, 3, "R", "m^2") == [0.5, 0.5, 0.5]
    assert ck.as_diagonal([1.0, 2.0], 2, "R", "m^2") == [1.0, 2.0]
    assert ck.as_diagonal(np.diag([1.0, 2.0]), 2, "R", "m^2") == [1.0, 2.0]
    for bad, msg in [("x", r"^R: expected a scalar, \(2,\) variances or a diagonal \(2, 2\) matrix \[m\^2\], got 'x'$"),
                     (np.ones((3, 3)), r"^R: expected \(2, 2\) \[m\^2\], got shape \(3, 3\)$"),
                     ([[1.0, 0.1], [0.1, 1.0]], r"^R: must be diagonal \[m\^2\] \(channels are updated one at a time\)$"),
                     ([1.0, 2.0, 3.0], r"^R: expected a scalar, \(2,\) variances or a diagonal \(2, 2\) matrix \[m\^2\], got shape \(3,\)$"),
                     ([1.0, -1.0], r"^R: variances must be finite and > 0 \[m\^2\], got \[1.0, -1.0\]$"),
                     ([0.0, 1.0], r"^R: variances must be finite and > 0"), ([INF, 1.0], r"^R: variances must be finite and > 0")]:
        with pytest.raises(ValueError, match=msg):
            ck.as_diagonal(bad, 2, "R", "m^2")


def test_variance_scales_by_hand():
    """Standard deviations from 1e-12 to 1e3 times the declared range (1 where unbounded) are safe; beyond, refused."""
    ch = [_s("m1", lo=0.0, hi=2.0)]
    lo, hi = (1e-12 * 2.0) ** 2, (1e3 * 2.0) ** 2
    ck.check_variance_scale([lo], ch)
    ck.check_variance_scale([hi], ch)
    with pytest.raises(ValueError, match=r"^R\[m1\]: variance 4e\+06 \[m\^2\] outside the numerically safe range \[4e-24, 4e\+06\] "
                                         r"\(standard deviations 1e-12 to 1000 times the channel range\)$"):
        ck.check_variance_scale([hi * 1.001], ch)
    with pytest.raises(ValueError, match=r"^R\[m1\]: variance"):
        ck.check_variance_scale([lo * 0.999], ch)
    ck.check_variance_scale([1e6], [_s("m2", lo=-INF, hi=INF)])  # unbounded: 1 in its unit, up to 1e6
    with pytest.raises(ValueError, match=r"^R\[m2\]"):
        ck.check_variance_scale([1.01e6], [_s("m2", lo=0.0, hi=0.0)])  # an empty range counts as 1
    # a covariance: its eigenvalues against the smallest and largest state range
    ck.check_covariance_scale([(1e-12 * 0.5) ** 2, 0.0, 0.0, (1e3 * 2.0) ** 2], STATES, "P0", "m^2")
    with pytest.raises(ValueError, match=r"^P0: variance .* \(standard deviations 1e-12 to 1000 times the state range\)$"):
        ck.check_covariance_scale([(1e-12 * 0.5) ** 2 * 0.99, 0.0, 0.0, 1.0], STATES, "P0", "m^2")
    with pytest.raises(ValueError, match=r"^P0: variance inf"):
        ck.check_covariance_scale([INF, 0.0, 0.0, 1.0], STATES, "P0", "m^2")


def test_penalties_horizon_iterations_and_the_taylor_point():
    assert ck.as_penalty(2.0, 2, INPUTS) == [2.0, 2.0] and ck.as_penalty([1, 3], 2, INPUTS) == [1.0, 3.0]
    for bad, msg in [("x", r"^lam: expected a number or 2 numbers, one per input \[\(output unit/m\^3/s\)\^2\], got 'x'$"),
                     ([1.0, 2.0, 3.0], r"^lam: expected a scalar or 2 move penalties, one per input \[\(output unit/m\^3/s\)\^2\], got shape \(3,\)$"),
                     ([1.0, 0.0], r"^lam: move penalty for u2 must be > 0 and finite \[\(output unit/m\^3/s\)\^2\], got 0.0$"),
                     ([INF, 1.0], r"^lam: move penalty for u1 must be > 0 and finite")]:
        with pytest.raises(ValueError, match=msg):
            ck.as_penalty(bad, 2, INPUTS)
    with pytest.raises(ValueError, match=r"^lam: expected a number or 1 numbers, one per input \[\(output unit/input unit\)\^2\]"):
        ck.as_penalty("x", 1, [])
    assert ck.check_horizon_any(1) == 1 and ck.check_horizon_any(np.int64(7)) == 7
    for bad in (0, True, 2.0, "3"):
        with pytest.raises(ValueError, match=r"^horizon: prediction horizon K must be an integer >= 1 \[samples\], got"):
            ck.check_horizon_any(bad)
    assert ck.check_iterations(1) == 1 and ck.check_iterations(ck.MAX_ITERATIONS) == 100 and ck.MAX_ITERATIONS == 100
    for bad in (0, 101, True, 1.0):
        with pytest.raises(ValueError, match=r"^iterations: Gauss-Newton iterations per sample must be an integer in 1..100 \[-\] "
                                             r"\(each one is unrolled into the traced step\), got"):
            ck.check_iterations(bad)
    assert ck.check_expand_about("zero") == "zero" and ck.check_expand_about("previous") == "previous"
    with pytest.raises(ValueError, match=r"^expand_about: expected 'zero' or 'previous', got 'Zero'$"):
        ck.check_expand_about("Zero")


def test_gate_fdi_levels_and_counts():
    assert ck.check_gate_sigma(None) is None and ck.check_gate_sigma(3) == 3.0 and ck.check_gate_sigma(np.float64(1e-300)) == 1e-300
    for bad in (0, -1.0, INF, NAN, True, "3"):
        with pytest.raises(ValueError, match=r"^gate_sigma: must be a finite number > 0 \[innovation standard deviations\] or None, got"):
            ck.check_gate_sigma(bad)
    assert ck.check_fdi_sigma(0, "fdi_k", allow_inf=False) == 0.0 and ck.check_fdi_sigma(INF, "fdi_h", allow_inf=True) == INF
    assert ck.check_fdi_sigma(np.float64(2.5), "fdi_h", allow_inf=True) == 2.5
    for bad in (-1e-300, INF, NAN, True, None):
        with pytest.raises(ValueError, match=r"^fdi_k: must be a finite number >= 0 \[innovation standard deviations\], got"):
            ck.check_fdi_sigma(bad, "fdi_k", allow_inf=False)
    for bad in (0, -1.0, NAN, -INF, False):
        with pytest.raises(ValueError, match=r"^fdi_h: must be a number > 0 \(inf: no CUSUM\) \[innovation standard deviations\], got"):
            ck.check_fdi_sigma(bad, "fdi_h", allow_inf=True)
    assert ck.check_fdi_samples(0, "fdi_flat", minimum=0) == 0 and ck.check_fdi_samples(30.0, "n", minimum=1) == 30
    assert ck.check_fdi_samples(np.int64(10**9), "n", minimum=1) == 10**9
    for bad in (-1, 0.5, True, "3", 10**9 + 1, INF, NAN):
        with pytest.raises(ValueError, match=r"^fdi_flat: must be a whole number of samples >= 0, got"):
            ck.check_fdi_samples(bad, "fdi_flat", minimum=0)
    with pytest.raises(ValueError, match=r"^fdi_dropout: must be a whole number of samples >= 1, got 0$"):
        ck.check_fdi_samples(0, "fdi_dropout", minimum=1)


def test_margins_steps_and_nonnegative_numbers():
    assert ck.check_range_margin(0) == 0.0 and ck.check_range_margin(np.float64(0.25)) == 0.25
    for bad in (-0.1, INF, NAN, True, "1"):
        with pytest.raises(ValueError, match=r"^range_margin: must be finite and >= 0 \[fraction of the range\], got"):
            ck.check_range_margin(bad)
    assert ck.check_step_size(1) == 1.0 and ck.check_step_size(1e-300) == 1e-300 and type(ck.check_step_size(1)) is float
    for bad in (0, 1.0000000000000002, -0.5, True, NAN, "0.5"):
        with pytest.raises(ValueError, match=r"^mu: step size must be in \(0, 1\] \[-\], got"):
            ck.check_step_size(bad)
    assert ck.check_nonnegative(0, "delta", "u", "regularisation") == 0.0
    with pytest.raises(ValueError, match=r"^delta: regularisation must be finite and >= 0 \[u\], got -1$"):
        ck.check_nonnegative(-1, "delta", "u", "regularisation")
    with pytest.raises(ValueError, match=r"^hold_tol: must be finite and >= 0 \[u\], got inf$"):
        ck.check_nonnegative(INF, "hold_tol", "u", "")
    for bad in (True, NAN, "1"):
        with pytest.raises(ValueError, match=r"^x: must be finite and >= 0"):
            ck.check_nonnegative(bad, "x", "u", "")


def test_parameter_bounds_initial_values_and_states():
    assert ck.check_theta_bounds([0.1, 0.0], [0.9, INF], THETA, "theta_lo") == ([0.1, 0.0], [0.9, INF])
    assert ck.check_theta_bounds([0.5, 1.0], [0.5, 1.0], THETA, "theta_hi") == ([0.5, 1.0], [0.5, 1.0])  # equal: allowed
    for lo, hi, msg in [([0.1, 2.0], [0.9, 1.0], r"^theta_lo, theta_hi: for b theta_lo = 2.0 must be <= theta_hi = 1.0 \[-\]$"),
                        ([NAN, 0.0], [0.9, 1.0], r"^theta_lo, theta_hi: for a theta_lo = nan must be <= theta_hi = 0.9 \[-\]$"),
                        ([0.1, 0.0], [0.9, NAN], r"^theta_lo, theta_hi: for b theta_lo = 0.0 must be <= theta_hi = nan")]:
        with pytest.raises(ValueError, match=msg):
            ck.check_theta_bounds(lo, hi, THETA, "theta_lo")
    assert ck.check_theta0([0.1, 5.0], THETA, [0.1, 0.0], [0.9, 5.0]) == [0.1, 5.0]  # at the bounds: allowed
    with pytest.raises(ValueError, match=r"^theta0: a = 0.95 \[-\] lies outside its bounds \[0.1, 0.9\]$"):
        ck.check_theta0([0.95, 1.0], THETA, [0.1, 0.0], [0.9, 5.0])
    with pytest.raises(ValueError, match=r"^theta0: b = -0.1 \[-\] lies outside its bounds \[0.0, 5.0\]$"):
        ck.check_theta0([0.5, -0.1], THETA, [0.1, 0.0], [0.9, 5.0])
    assert ck.check_initial_estimate([-0.125, 2.5], STATES, 0.25) == [-0.125, 2.5]  # the plausible range's ends
    with pytest.raises(ValueError, match=r"^x0: h2 = 2.6 \[m\] lies outside its plausible range \[-0.5, 2.5\] "
                                         r"\(declared bounds widened by range_margin\)$"):
        ck.check_initial_estimate([0.1, 2.6], STATES, 0.25)
    with pytest.raises(ValueError, match=r"^x0: h1 = -0.2"):
        ck.check_initial_estimate([-0.2, 1.0], STATES, 0.25)


def test_output_scales_and_rate_limits():
    assert ck.default_output_scales([_s("y1", "m"), _s("y2", "m")]) == [1.0, 1.0]  # one unit: the paper's objective
    assert ck.default_output_scales([_s("y1", "m", 0.0, 0.5), _s("y2", "bar", 1.0, 3.0)]) == [0.5, 2.0]  # mixed: their ranges
    d = ck.default_output_scales([_s("y1", "m", 0.0, INF), _s("y2", "bar", 1.0, 1.0)])
    assert math.isnan(d[0]) and math.isnan(d[1])
    assert ck.default_output_scales([]) == []
    outs = [_s("y1", "m"), _s("y2", "bar")]
    assert ck.check_output_scales(2, outs) == [2.0, 2.0] and ck.check_output_scales([1, 3], outs) == [1.0, 3.0]
    with pytest.raises(ValueError, match=r"^y_scale: expected 2 output scales, one per output \(y1 \[m\], y2 \[bar\]\), got \[1, 2, 3\]$"):
        ck.check_output_scales([1, 2, 3], outs)
    with pytest.raises(ValueError, match=r"^y_scale: scale of output y2 must be finite and > 0 \[bar\], got 0.0$"):
        ck.check_output_scales([1, 0], outs)
    with pytest.raises(ValueError, match=r"^y_scale: scale of output y1 must be finite and > 0 \[m\], got nan \(outputs in different units are "
                                         r"scaled by their declared ranges: declare finite bounds or y_scale\)$"):
        ck.check_output_scales([NAN, 1], outs)
    assert ck.check_rate_limits(None, INPUTS) == [INF, INF] and ck.check_rate_limits([None, 1e-6], INPUTS) == [INF, 1e-6]
    assert ck.check_rate_limits(2e-6, INPUTS) == [2e-6, 2e-6] and ck.check_rate_limits((1e-6, INF), INPUTS) == [1e-6, INF]
    with pytest.raises(ValueError, match=r"^du_max: expected 2 rate limits, one per input, got \[1, 2, 3\]$"):
        ck.check_rate_limits([1, 2, 3], INPUTS)
    for bad in ([0.0, 1.0], [1.0, NAN], [-INF, 1.0]):
        with pytest.raises(ValueError, match=r"^du_max: rate limit of input u\d must be > 0 \(inf: none\) \[m\^3/s per sample\], got"):
            ck.check_rate_limits(bad, INPUTS)


def test_baseline_settings():
    assert ck.check_pi_tau_c(None) is None and ck.check_pi_tau_c(20.0) == 20.0 and ck.check_pi_tau_c([10.0, 20.0]) == [10.0, 20.0]
    for bad in (0.0, [10.0, -1.0], NAN, True, INF):
        with pytest.raises(ValueError, match=r"^pi_tau_c: closed-loop time constant\(s\) must be finite and > 0 \[s\], got"):
            ck.check_pi_tau_c(bad)
    assert ck.check_nmpc_tol(None) is None and ck.check_nmpc_tol(1e-8) == 1e-8 and type(ck.check_nmpc_tol(1)) is float
    for bad in (0, -1e-8, INF, True, "1e-8"):
        with pytest.raises(ValueError, match=r"^nmpc_tol: IPOPT tolerance must be finite and > 0 \[-\], got"):
            ck.check_nmpc_tol(bad)


# ------------------------------------------------------------------ edges of the checks, by hand
def test_check_edges_by_hand():
    sig = lambda name, unit, lo=0.0, hi=1.0: SimpleNamespace(name=name, unit=unit, lo=lo, hi=hi)  # noqa: E731
    assert ck.common_unit([sig("h1", "m")], "state") == "m"  # one signal: its unit
    assert ck.common_unit([sig("h1", "m"), sig("T", "K")], "state") == "state units"
    # one output, or outputs in one unit: no weighting; mixed units: the declared ranges, NaN where none is finite
    assert ck.default_output_scales([sig("y", "m", 0.0, 0.6)]) == [1.0]
    got = ck.default_output_scales([sig("y", "m", 0.0, 0.6), sig("T", "K", -1.5e308, 1.5e308), sig("p", "bar", 1.0, 1.0)])
    assert got[0] == 0.6 and math.isnan(got[1]) and math.isnan(got[2])  # a span past the largest float is not finite
    # the PI's time constant: any positive value (0.5 s too), refused with the one-line message when not a number
    assert ck.check_pi_tau_c(0.5) == 0.5 and ck.check_pi_tau_c([0.5, 2.0]) == [0.5, 2.0]
    for bad in ([1.0, None], 0.0, -1.0, True):
        with pytest.raises(ValueError, match=r"^pi_tau_c: closed-loop time constant\(s\) must be finite and > 0 \[s\], got "):
            ck.check_pi_tau_c(bad)
    # x̂[0]: messages name x0 and the states
    states = [sig("h1", "m", 0.0, 0.6), sig("h2", "m", 0.0, 0.6), sig("h3", "m", 0.0, 0.6)]
    with pytest.raises(ValueError, match=r"^x0: expected shape \(3,\) \(h1, h2, h3 \[m\]\), got shape \(1,\)$"):
        ck.check_initial_estimate([1.0], states, 0.1)
    with pytest.raises(ValueError, match=r"^x0: non-finite value nan in h2 \[m\]$"):
        ck.check_initial_estimate([0.1, math.nan, 0.2], states, 0.1)
