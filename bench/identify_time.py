"""Solve time of the three-tank fit (5 coefficients + h(0), 1200 samples, far starts): wall and CPU, medians over the seeds.

``python -m bench.identify_time [--seeds N]``. The data are made first; only
the fits are timed (one process; CPU time is the process's, not affected by
other load on the machine, wall time is).
"""

from __future__ import annotations

import argparse
import statistics
import time

from bench.identify_cases import CASES, trial
from rkctl.identify.fit import fit
from rkctl.identify.problem import fit_model


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.identify_time")
    ap.add_argument("--seeds", type=int, default=60)
    ap.add_argument("--case", default="tts-3mm")
    args = ap.parse_args(argv)
    case = CASES[args.case]
    plant = case.load()
    model = fit_model(plant, case.estimate)
    trials = [trial(case, s) for s in range(args.seeds)]
    wall, cpu, its = [], [], []
    for t in trials:
        w0, c0 = time.perf_counter(), time.process_time()
        r = fit(model, t.experiments, [case.sigma] * plant.nm, t.start, x0=[case.x0] * len(t.experiments))
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        its.append(r.iterations)
    print(f"{args.case}: {args.seeds} fits from far starts: median wall {statistics.median(wall) * 1e3:.0f} ms, "
          f"median CPU {statistics.median(cpu) * 1e3:.0f} ms (max {max(cpu) * 1e3:.0f}), median {statistics.median(its):.0f} iterations")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
