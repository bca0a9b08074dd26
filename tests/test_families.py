"""Tables 2-3 as families (rkctl.studies.families): the statistics on hand-made sets, the table, one small batch family."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from rkctl.runner import RunConfig, run_closed_loop
from rkctl.studies.families import family_note, family_stats, family_table, run_family, share_above, spread


def _runs(case, ctrl, pairs):
    """Fake batch runs: (J, worst error [m]) per seed."""
    return [SimpleNamespace(config=SimpleNamespace(seed=i, case=case, controller=ctrl),
                            summary={"J": J, "worst_error_after_settle": w}) for i, (J, w) in enumerate(pairs)]


def test_spread_by_hand():
    s = spread([5.0, 1.0, 4.0, 2.0, 3.0])
    # sorted 1 2 3 4 5: positions 0..4; q1 at 1 → 2, q3 at 3 → 4, p90 at 3.6 → 4 + 0.6·1
    assert (s["median"], s["q1"], s["q3"], s["worst"], s["n"], s["same"]) == (3.0, 2.0, 4.0, 5.0, 5, False)
    assert s["p90"] == pytest.approx(4.6)
    assert spread([0.1, 0.1])["same"] is True
    assert share_above([0.001, 0.006, 0.005, 0.02], 0.005) == 0.5  # strictly above: 5 mm itself is not
    with pytest.raises(ValueError):
        spread([])


def test_family_table_on_a_hand_made_set():
    fam = {("narma-l2", "noise"): _runs("noise", "narma-l2", [(2.0, 0.004), (3.0, 0.010), (4.0, 0.006), (5.0, 0.002)]),
           ("narma-l2", "nominal"): _runs("nominal", "narma-l2", [(1.5, 0.001)] * 4)}
    seed0 = {k: v[0].summary for k, v in fam.items()}
    text = family_table(fam, seed0, ["nominal", "noise"], ["narma-l2"], paper={"noise": (9.5,)})
    nominal, noise = text.splitlines()[2:4]
    # J over 2 3 4 5: median 3.5, q1 2.75, q3 4.25, p90 4.7; worst over 2 4 6 10 mm: median 5, q1 3.5, q3 7, p90 8.8; 2 of 4 above 5 mm
    assert noise == ("| noise | RK-NARMA-L2 | 9.5 | 2.0000 | 3.5000 [2.7500, 4.2500] | 4.7000 | 4.00 | 5.00 [3.50, 7.00] | 8.80 | 50 % |")
    assert nominal.startswith("| nominal (deterministic) | RK-NARMA-L2 | - | 1.5000 | 1.5000 [1.5000, 1.5000] |")
    assert family_stats(fam[("narma-l2", "noise")])["share_above"] == 0.5
    plain = family_table(fam, seed0, ["noise"], ["narma-l2"])  # another plant: no paper column
    assert "paper" not in plain and plain.splitlines()[2].startswith("| noise | RK-NARMA-L2 | 2.0000 | 3.5000 [2.7500, 4.2500] |")
    note = family_note(fam, ["nominal", "noise"], ["narma-l2"])
    assert "over 4 measurement-noise seeds (0-3)" in note and "The nominal case has no random input" in note


def test_a_small_family_runs_each_seed_as_rkctl_run(kernels):
    fam = run_family(kernels, [0, 3], ["noise"], ["gpc"], steps=80)
    runs = fam[("gpc", "noise")]
    assert [r.config.seed for r in runs] == [0, 3]
    one = run_closed_loop(RunConfig(controller="gpc", case="noise", steps=80, seed=3), kernels=kernels)
    assert runs[1].summary["J"] == one.summary["J"]  # bit for bit
    assert runs[0].summary["J"] != runs[1].summary["J"]
