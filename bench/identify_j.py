"""Closed-loop J with the identified model against J with the true model (three-tank, TTS-A, RK-NARMA-L2).

Per seed: the true plant's five outflow coefficients are perturbed (±30 %),
a PRBS experiment (3 mm noise) is identified, and two models are generated
with ``rkctl codegen --parameters``: one with the identified values, one with
the true ones. Both run TTS-A (nominal case, fused C) against the same true
plant; J is the paper's index (eq. 45).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from bench.identify_cases import CASES, trial
from rkctl.identify.fit import fit
from rkctl.identify.problem import fit_model

__all__ = ["j_study"]


def _j(model_dir: Path, true: dict, cache: Path) -> dict:
    import rkctl
    from rkctl.runner import RunConfig, run_closed_loop

    k = rkctl.load(str(model_dir), cache_dir=cache)
    res = run_closed_loop(RunConfig(model=str(model_dir), controller="narma-l2", case="nominal", mode="fused"), kernels=k,
                          plant_params=true, cache_dir=cache)
    return {k: float(res.summary[k]) for k in ("J", "J_track", "J_du", "J_theta")}


def j_study(seeds: int) -> list[str]:
    """The table's lines: J identified / J true per seed, worst first."""
    from rkctl.codegen import generate

    case = CASES["tts-3mm"]
    plant = case.load()
    model = fit_model(plant, case.estimate)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for seed in range(seeds):
            t = trial(case, seed)
            r = fit(model, t.experiments, [case.sigma] * plant.nm, t.start, x0=[case.x0])
            true = dict(zip(case.estimate, t.true.tolist()))
            ident = dict(zip(case.estimate, r.theta.tolist()))
            J = {}
            for label, values in (("true", true), ("identified", ident)):
                out = generate(plant, d / f"{label}{seed}", parameters=values, parameters_source={"file": f"{label}.json"})
                J[label] = _j(out, true, d / "cache")
            rows.append((seed, J["identified"]["J"] / J["true"]["J"] - 1, J))
    rows.sort(key=lambda v: -abs(v[1]))
    worst = rows[0]
    within = sum(abs(v[1]) <= 0.05 for v in rows)
    med = float(np.median([abs(v[1]) for v in rows]))

    def ctrl(J):  # the index without its θ term: what the controller does to the plant
        return J["J_track"] + J["J_du"]

    c_diff = [ctrl(J["identified"]) / ctrl(J["true"]) - 1 for _, _, J in rows]
    wi, wt = worst[2]["identified"], worst[2]["true"]
    return [f"Closed-loop J (TTS-A, nominal case, RK-NARMA-L2) with the identified model against the true model, {seeds} seeds: "
            f"within 5 % in {within}/{seeds}; worst seed {worst[0]}: {worst[1]:+.2%} (J {wi['J']:.4f} against {wt['J']:.4f}; "
            f"J_theta {wi['J_theta']:.4f} against {wt['J_theta']:.4f}); median |difference| {med:.2%}. Without the θ term "
            f"(J_track + J_du) the largest difference is {max(c_diff, key=abs):+.2%}: the misses are the online estimator "
            "settling on the az13 that compensates the other coefficients' errors, not the true one.", "",
            "Per seed (J identified / J true − 1): " + ", ".join(f"{s}: {v:+.2%}" for s, v, _ in sorted(rows)) + ".", ""]
