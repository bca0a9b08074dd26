"""rkctl.trim and rkctl.linearize against python-control on the three-tank written here as a NonlinearIOSystem.

The reference plant below is written from the paper's eq. (43)-(44) and Table 1
in NumPy, with the controller model's smoothed root d/(d² + ε²)^(1/4)
(docs/assumptions.md), independently of the plant file: python-control's
``find_eqpt`` trims it and its ``linearize`` differentiates it numerically;
the discrete reference is an RK4 step of it, also written here.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rkctl

ct = pytest.importorskip("control")
scipy_linalg = pytest.importorskip("scipy.linalg")

AZ = {"13": 0.52, "32": 0.55, "10": 0.26, "20": 0.28, "30": 0.45}
A_TANK, SN, G, EPS, TS = 0.0154, 5e-5, 9.81, 1e-3, 1.0


def _root(d: np.ndarray) -> np.ndarray:
    return d / (d * d + EPS * EPS) ** 0.25


def _ode(t, x, u, params):
    h1, h2, h3 = x
    c = SN * math.sqrt(2 * G)
    q13, q32 = AZ["13"] * c * _root(h1 - h3), AZ["32"] * c * _root(h3 - h2)
    q10, q20, q30 = AZ["10"] * c * _root(h1), AZ["20"] * c * _root(h2), AZ["30"] * c * _root(h3)
    return np.array([u[0] - q13 - q10, u[1] + q32 - q20, q13 - q32 - q30]) / A_TANK


def _rk4(t, x, u, params):
    k1 = _ode(t, x, u, params)
    k2 = _ode(t, x + TS / 2 * k1, u, params)
    k3 = _ode(t, x + TS / 2 * k2, u, params)
    k4 = _ode(t, x + TS * k3, u, params)
    return x + TS / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _out(t, x, u, params):
    return np.array([x[0], x[1]])


CONT = ct.nlsys(_ode, _out, inputs=2, outputs=2, states=3, name="tts_reference")
DISC = ct.nlsys(_rk4, _out, inputs=2, outputs=2, states=3, dt=TS, name="tts_reference_rk4")


def _close(a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.allclose(a, b, rtol=rtol, atol=rtol * float(np.max(np.abs(b)))), f"\n{a}\n!=\n{b}"


def test_trim_for_outputs_against_find_eqpt(kernels):
    op = rkctl.trim(kernels, y=[0.29, 0.14])
    xe, ue = ct.find_eqpt(CONT, [0.29, 0.14, 0.14], [7e-5, 2e-5], y0=[0.29, 0.14], iy=[0, 1])
    _close(op.x, xe, 1e-9)
    _close(op.u, ue, 1e-7)
    assert op.residual < 1e-15 and np.array_equal(op.y, [0.29, 0.14])
    op_u = rkctl.trim(kernels, u=op.u)  # holding those inputs gives the same levels back
    _close(op_u.x, op.x, 1e-9)


@pytest.mark.parametrize("where", ["steady state", "moving"])
def test_linearize_against_python_control(kernels, where):
    if where == "steady state":
        lin = rkctl.linearize(kernels, y=[0.29, 0.14])
        x, u = lin.point.x, lin.point.u
    else:  # any point, not a steady state: the tanks fill
        x, u = np.array([0.31, 0.12, 0.2]), np.array([6e-5, 3e-5])
        lin = rkctl.linearize(kernels, x, u)
        assert lin.point.residual > 1e-4
    # python-control differentiates numerically, by forward differences: their error is proportional to the step
    # (8e-5 of max |A| at its default 1e-6, where the smoothed root h3 - h2 = 3 mm bends hard), 1e-7 at a step of 1e-9
    ref_c = ct.linearize(CONT, x, u, eps=1e-9)
    ref_d = ct.linearize(DISC, x, u, eps=1e-9)
    for m in "ABCD":
        _close(getattr(lin.continuous, m), getattr(ref_c, m), 1e-6)
        _close(getattr(lin.discrete, m), getattr(ref_d, m), 1e-6)
    assert lin.discrete.dt == TS and lin.continuous.dt == 0
    for sys in (lin.continuous, lin.discrete):
        assert sys.state_labels == ["h1", "h2", "h3"] and sys.input_labels == ["u1", "u2"] and sys.output_labels == ["y1", "y2"]
    assert lin.units == {"h1": "m", "h2": "m", "h3": "m", "u1": "m^3/s", "u2": "m^3/s", "y1": "m", "y2": "m"}


def test_discrete_is_the_rk4_step_of_the_continuous_one_to_fourth_order(kernels):
    """At a steady state the RK4 step's Jacobian is the degree-4 Taylor polynomial of expm(A·Ts), exactly."""
    lin = rkctl.linearize(kernels, y=[0.29, 0.14])
    A, B = lin.continuous.A, lin.continuous.B
    Ad, Bd = lin.discrete.A, lin.discrete.B
    M = A * TS
    taylor_A = sum(np.linalg.matrix_power(M, k) / math.factorial(k) for k in range(5))
    taylor_B = TS * sum(np.linalg.matrix_power(M, k) / math.factorial(k + 1) for k in range(4)) @ B
    _close(Ad, taylor_A, 1e-12)
    _close(Bd, taylor_B, 1e-12)
    exact = ct.c2d(lin.continuous, TS, method="zoh")  # expm of the augmented matrix
    _close(exact.A, scipy_linalg.expm(M), 1e-13)
    # the error is RK4's: the first term left out, (A Ts)^5/5!, to within its own next term
    lead = np.linalg.matrix_power(M, 5) / 120
    nrm = np.linalg.norm(M, 2)
    err = np.linalg.norm(exact.A - Ad - lead, 2)
    assert err <= nrm**6 / 720 * math.exp(nrm)
    assert np.linalg.norm(exact.A - Ad, 2) > 0.5 * np.linalg.norm(lead, 2) > 0  # and not smaller: the order is 4, not more
    assert np.linalg.norm(exact.B - Bd, 2) <= TS * nrm**4 / 120 * math.exp(nrm) * np.linalg.norm(B, 2)


def test_trim_and_linearize_reject_bad_points(kernels):
    with pytest.raises(ValueError, match=r"u: expected 2 values \[m\^3/s, m\^3/s\]"):
        rkctl.trim(kernels, u=[1e-5])
    with pytest.raises(ValueError, match="exactly one"):
        rkctl.trim(kernels)
    with pytest.raises(ValueError, match=r"input u1 = .* outside its bounds"):
        rkctl.trim(kernels, y=[0.1, 0.5])  # tank 2 above tank 1: pump 1 would have to run backwards
    with pytest.raises(ValueError, match="x: a state"):
        rkctl.linearize(kernels, x=[0.3, 0.1, 0.2])
    with pytest.raises(ValueError, match="theta: every value must be finite"):
        rkctl.linearize(kernels, theta=[math.nan])


def test_cli_linearize_writes_what_the_api_returns(tmp_path, kernels, capsys):
    from rkctl.cli import main

    out = tmp_path / "lin.json"
    assert main(["linearize", "--y", "0.29,0.14", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "poles:" in printed and "h3 = 0.142979 m" in printed
    doc = json.loads(out.read_text())
    lin = rkctl.linearize(kernels, y=[0.29, 0.14])
    assert np.array_equal(doc["continuous"]["A"], lin.continuous.A) and np.array_equal(doc["discrete"]["B"], lin.discrete.B)
    assert doc["discrete"]["dt"] == 1.0 and doc["states"] == ["h1", "h2", "h3"] and doc["units"]["u1"] == "m^3/s"
    assert main(["linearize", "--u", "1"]) == 2
    assert capsys.readouterr().err.strip() == "rkctl: error: --u: expected 2 values [m^3/s, m^3/s], got 1"
