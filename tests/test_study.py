"""The study helpers and the report generator, on small configurations."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rkctl.algebra.correction import objective
from rkctl.studies.report import TEMPLATE, ReportConfig, generate_report, render
from rkctl.runner import RunConfig, run_closed_loop
from rkctl.studies.grid import chattering, gn_mechanism, row_of, settling_error_before_preview, summarize_mechanism

STEPS = 150


def test_chattering_by_hand():
    u = np.array([[0.0, 1.0], [1.0, 1.0], [0.0, 1.0], [0.5, 2.0], [0.5, 2.0]])
    c = chattering(u, [2.0, 1.0])
    # |Δu1|/2 = 0.5 + 0.5 + 0.25 + 0 ; |Δu2|/1 = 0 + 0 + 1 + 0
    assert c["chatter"] == pytest.approx(2.25)
    assert c["reversals"] == 2  # u1: +, −, + (the last move 0 is ignored)


def test_settling_window_stops_before_the_preview():
    t = np.arange(200.0)
    r = np.where(t < 100, 1.0, 2.0)[:, None]
    y = r.copy()
    y[97:100] = 1.5  # moving 3 samples early toward the next reference
    assert settling_error_before_preview(t, r, y, [100.0], lead=0.0) == pytest.approx(0.5)
    assert settling_error_before_preview(t, r, y, [100.0], lead=3.0) == 0.0


def test_gn_mechanism_on_a_short_run(kernels):
    """Same state, two GN steps, exact optimum: both ends at or above F*, and much closer than the starts."""
    res = run_closed_loop(RunConfig(controller="narma-l2", case="nominal", steps=STEPS), kernels=kernels)
    m = gn_mechanism(res)
    k, sc, st = res.kernels, res.scenario, res.settings
    # recompute one sample's objectives independently from the recorded state
    n = 101
    up = [float(v) for v in res.data["u"][n - 1]]
    x, th, rp = list(res.data["x_hat"][n]), list(res.data["theta_hat"][n]), sc.preview(n, 1)
    pk = k.predict_call(1)
    un = [float(v) for v in res.data["u"][n]]  # the run's own command is the NARMA-L2 end point
    assert m.F_narma[n] == pytest.approx(objective(pk(*x, *un, *th), un, up, rp, st["lam"], 1, k.ny), rel=1e-12)
    scale = np.maximum(m.F_opt, 1e-30)
    assert np.all(m.F_narma >= m.F_opt - 1e-9 * scale - 1e-24)
    assert np.all(m.F_gpc >= m.F_opt - 1e-9 * scale - 1e-24)
    s = summarize_mechanism(m)
    assert s["end_gap_max"] < s["start_gap_max"]
    assert s["samples"] == STEPS


def test_render_refuses_unmeasured_placeholders():
    assert render("J = {{a}}, {x}", {"a": "1.0"}) == "J = 1.0, {x}"
    with pytest.raises(ValueError, match="no measured value for b"):
        render("{{a}} {{b}}", {"a": "1"})


@pytest.fixture(scope="module")
def tiny_report(kernels, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "reproduction.md"
    values = generate_report(kernels, out, cfg=ReportConfig(steps=STEPS, family_seeds=3, bound_seeds=2))
    return out, values


def _row(text: str, first_cell: str, after: str) -> list[str]:
    """Cells of the first table row starting with ``first_cell`` after the heading ``after``."""
    body = text[text.index(after):]
    for line in body.splitlines():
        if line.startswith(f"| {first_cell} |"):
            return [c.strip() for c in line.strip("|").split("|")]
    raise AssertionError(f"no row {first_cell!r} after {after!r}")


def test_report_numbers_come_from_the_run(kernels, tiny_report):
    out, values = tiny_report
    text = out.read_text()
    assert "{{" not in text and "}}" not in text
    # Table 2: J per controller equals an independent run of the same configuration
    for label, ctrl, col in (("RK-NARMA-L2", "narma-l2", 1), ("RK-GPC", "gpc", 1), ("PI (SIMC, decentralised)", "pi", 1)):
        cells = _row(text, label, "## 1. Table 2")
        ref = run_closed_loop(RunConfig(controller=ctrl, case="nominal", steps=STEPS, settings={"estimator": "paper"}), kernels=kernels).summary["J"]
        assert float(cells[col]) == pytest.approx(ref, abs=5e-5)
    # a study-grid row (noise, K = 2, λ x 10, 3 iterations) against its own independent run
    lam = [10 * v for v in kernels.manifest.settings["lam"]]
    body = text[text.index("### noise"):]
    line = next(l for l in body.splitlines() if re.match(r"\| 2 \| 10 \| 3 \|", l))
    cells = [c.strip() for c in line.strip("|").split("|")]
    for ctrl, col in (("narma-l2", 3), ("gpc", 4)):
        r = run_closed_loop(RunConfig(controller=ctrl, case="noise", steps=STEPS, settings={"estimator": "paper", "horizon": 2, "iterations": 3, "lam": lam}), kernels=kernels)
        assert float(cells[col]) == pytest.approx(r.summary["J"], abs=5e-5)
        assert float(cells[10].split("/")[col - 3]) == pytest.approx(row_of(r)["chatter"], abs=5e-4)
    # narrative values are the rendered ones
    assert f"(J_GPC − J_NARMA)/J_GPC, is {values['NvsG.nominal']} (nominal)" in text
    assert values["steps"] == str(STEPS)


def test_report_writes_its_figures(tiny_report):
    out, values = tiny_report
    for key, rel in values.items():
        if key.endswith("fig") or key.startswith("compare_fig"):
            assert (out.parent / rel).is_file(), rel
    assert TEMPLATE.is_file()
