"""Mutation check of the tests: known-wrong rules of the loop that the suite must reject.

The EKF, the sensor FDI, the safe command, the Gauss-Newton correction,
NARMA-L2's candidate, the parameter estimator (rkctl/algebra/, traced into the
objects and the fused C), the C library's settings checks (codegen/params_c.py)
and the metrics (rkctl/metrics/).

Each mutant is a textual patch (old -> new) of the package sources. For each,
this script copies the repository (tracked and untracked-but-not-ignored
files) to a temporary folder, applies the patch there, regenerates the
kernels there (the compiled objects and the fused step are traced from the
patched algebra), runs the relevant tests in that copy, and reports whether they failed (the mutant is
*killed*) or passed (it *survived*). The working tree is never modified.

    python tools/mutation.py            # all mutants (make mutation)
    python tools/mutation.py -k gate    # those whose name contains "gate"
    python tools/mutation.py --list

Exit status: 0 if every mutant is killed; 1 if any survives; 2 if the check
itself is broken (a patch no longer matches the sources exactly once, or the
unmutated tests fail in the copy).

A patch names only the text it changes, not the file: the text is looked up
in rkctl/ and codegen/, so a function that moves (e.g. the EKF algebra to
rkctl/algebra/) keeps its mutants; a patch whose text is gone or ambiguous
is reported as stale (exit 2) rather than silently testing nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SOURCES = ("rkctl", "codegen")
#: the tests that own the EKF; every mutant must be killed by these
TESTS = ("tests/test_ekf_update.py", "tests/test_estimation.py")


@dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    patches: tuple[tuple[str, str], ...]  # (old, new), each old unique in the sources
    tests: tuple[str, ...] = TESTS
    regenerate: bool = True  # False: pure Python outside the traced algebra and the generator (the metrics)


#: pytest arguments of the mutants of each area (the unmutated copy must pass each first)
FDI = ("tests/test_fdi.py", "-k", "not three_tank and not no_false_alarm")
RULES = ("tests/test_algebra_rules.py", "tests/test_objective.py", "tests/test_estimation.py")
C_CHECKS = ("tests/test_settings_rows.py",)
METRICS = ("tests/test_metrics_reference.py",)
KEYS = ("tests/test_sweep.py", "tests/test_study_keys.py", "-k", "key or cached")


def _m(name: str, what: str, old: str, new: str, tests: tuple[str, ...], regenerate: bool = True) -> Mutant:
    return Mutant(name, what, ((old, new),), tests, regenerate)


MUTANTS = (
    Mutant(
        "no-later-channel-correction",
        "sequential update: channel i's innovation ignores the correction by channels < i (ν = z_i − m_i)",
        (("pred = pred + h[r] * (x[r] - x_prior[r])", "pred = pred"),),
    ),
    Mutant(
        "prior-P-for-every-channel",
        "sequential update: every channel's P h and s use the prior P, not P after channels < i",
        (
            ("x_prior = list(x)", "x_prior = list(x)\n    P_prior = list(P)"),
            ("b = _times(P, h, n)", "b = _times(P_prior, h, n)"),  # b = P h (and so s) from the prior P
        ),
    ),
    Mutant(
        "gate-on-R",
        "Mahalanobis gate compares ν² with gate²·R_i instead of gate²·s",
        (("nu * nu <= gate2 * s", "nu * nu <= gate2 * R[i]"),),
    ),
    Mutant(
        "gate-without-R",
        "Mahalanobis gate compares ν² with gate²·(h P hᵀ), R_i left out",
        (("nu * nu <= gate2 * s", "nu * nu <= gate2 * (s - R[i])"),),
    ),
    Mutant(
        "joseph-sign",
        "Joseph update P − K bᵀ − b Kᵀ − s K Kᵀ (sign of the last term flipped)",
        (("- b[r] * K[c] + s * K[r] * K[c]", "- b[r] * K[c] - s * K[r] * K[c]"),),
    ),
    Mutant(
        "gain-over-R",
        "gain K = P h / R_i instead of P h / s",
        (("ws = w / s", "ws = w / R[i]"),),
    ),
    Mutant(
        "innovation-sign",
        "innovation ν = h(x) − z",
        (("nu = zi - pred", "nu = pred - zi"),),
    ),
    Mutant(
        "mask-ignored",
        "a channel masked with 0 is used anyway",
        (("w = mask[i] * finite * in_range * in_gate", "w = finite * in_range * in_gate"),),
    ),
    Mutant(
        "dropped-Q",
        "prediction P⁻ = A P Aᵀ (Q dropped)",
        (("s = s + Q[i * n + j]", "s = s"),),
    ),
    Mutant(
        "A-transposed",
        "prediction P⁻ = Aᵀ P Aᵀ + Q (the left factor transposed)",
        (
            ("s = A_cm[i] * P[j]", "s = A_cm[i * n] * P[j]"),
            ("s = s + A_cm[k * n + i] * P[k * n + j]", "s = s + A_cm[i * n + k] * P[k * n + j]"),
        ),
    ),
    Mutant(
        "H-at-prior-state",
        "generated ekf_predict: H = ∂h/∂x at x̂[n−1] instead of at x⁻ = F(x̂, u, θ)",
        (("Hn = ca.substitute(H, x, xe)", "Hn = H"),),
    ),
    # sensor FDI (rkctl/algebra/fdi.py), killed by tests/test_fdi.py
    Mutant(
        "fdi-cusum-sign",
        "FDI: the upper CUSUM accumulates −e (g⁺ ← max(0, g⁺ − e − k))",
        (("ops.fmax(0.0, gp + ec - k)", "ops.fmax(0.0, gp - ec - k)"),),
        tests=("tests/test_fdi.py",),
    ),
    Mutant(
        "fdi-s-without-P",
        "FDI: innovation variance s = R_i, the h P hᵀ term dropped",
        (("        s = s + hv[r] * pr", "        s = s + 0.0 * hv[r] * pr"),),
        tests=("tests/test_fdi.py",),
    ),
    Mutant(
        "fdi-bias-not-corrected",
        "FDI: a biased channel is used again uncorrected (z instead of z − b̂)",
        (("m_used = mi - ops.if_else(now_bias * (cnt2 >= n_bias), b2, 0.0)", "m_used = mi"),),
        tests=("tests/test_fdi.py",),
    ),
    Mutant(
        "fdi-no-mismatch",
        "FDI: an alarm while another channel is treated is still taken for a sensor fault",
        (("    sensor_ok = mismatch1 < 0.5", "    sensor_ok = True"),),
        tests=("tests/test_fdi.py",),
    ),
    # -- sensor FDI rules at the defaults (rkctl/algebra/fdi.py; tests/test_fdi.py, exact samples)
    _m("fdi-clear-threshold", "FDI: an offset is cleared within 2.05·k·√s instead of 2·k·√s",
       "b1 * b1 <= 4.0 * k * k * s", "b1 * b1 <= 4.2 * k * k * s", FDI),
    _m("fdi-clear-k-not-squared", "FDI: the clearing threshold uses k instead of k²", "b1 * b1 <= 4.0 * k * k * s", "b1 * b1 <= 4.0 * k * s", FDI),
    _m("fdi-quiet-period", "FDI: the mismatch flag clears one quiet sample early (fdi_quiet - 1)",
       "quiet1 >= n_quiet", "quiet1 >= n_quiet - 1.0", FDI),
    _m("fdi-quiet-not-restarted", "FDI: an alarm does not restart the quiet period",
       "ops.if_else(n_alarm > 0.5, 0.0, quiet + 1.0)", "quiet + 1.0", FDI),
    _m("fdi-first-window", "FDI: the growing-residual rule's first window is 4 samples, not 3",
       "half = take * (cnt1 <= 3.0)", "half = take * (cnt1 <= 4.0)", FDI),
    _m("fdi-drift-not-dismissed", "FDI: a growing residual is not dismissed as the model's",
       "dismissed = in_bias * (1 - sensor_ok) + drifted", "dismissed = in_bias * (1 - sensor_ok)", FDI),
    _m("fdi-cusum-kept-while-lost", "FDI: the CUSUM memory is kept while a channel is stuck or dropped out",
       "reset_g = entered + alarm * (1 - healthy) + (1 - good) * lost + alarm * (1 - sensor_ok)",
       "reset_g = entered + alarm * (1 - healthy) + alarm * (1 - sensor_ok)", FDI),
    _m("fdi-stuck-count", "FDI: stuck after flat + 1 unchanged readings", "(flat1 >= n_flat) * fin", "(flat1 > n_flat) * fin", FDI),
    _m("fdi-dropout-count", "FDI: dropout after dropout + 1 missing values", "drop_now = miss1 >= n_drop", "drop_now = miss1 > n_drop", FDI),
    _m("fdi-recover-count", "FDI: a stuck channel clears after recover + 1 good samples",
       "_is(st, STUCK) * (ok1 >= n_rec)", "_is(st, STUCK) * (ok1 > n_rec)", FDI),
    _m("fdi-dropout-recover", "FDI: a dropped-out channel clears after recover, not dropout, good samples",
       "_is(st, DROPOUT) * (ok1 >= n_drop)", "_is(st, DROPOUT) * (ok1 >= n_rec)", FDI),
    _m("fdi-bias-window", "FDI: the offset is estimated over bias_samples + 1 samples",
       "done = estimating * (cnt1 >= n_bias)", "done = estimating * (cnt1 > n_bias)", FDI),
    _m("fdi-bias-mean", "FDI: the offset is the residual sum over bias_samples + 1",
       "acc1 / ops.fmax(n_bias, 1.0)", "acc1 / ops.fmax(n_bias + 1.0, 1.0)", FDI),
    _m("fdi-stuck-repeat-alone", "FDI: a repeat alone is stuck (neither away from the model nor noisy before needed)",
       "fin * ((live * away + (var01 >= 0.25)) > 0.5)", "fin", FDI),
    _m("fdi-stuck-not-noisy-before", "FDI: a reading frozen at rest is stuck only away from the model (the noise test dropped)",
       "fin * ((live * away + (var01 >= 0.25)) > 0.5)", "fin * live * away", FDI),
    _m("fdi-clear-stderr-dropped", "FDI: an offset within 2k√s is cleared even beyond two standard errors 2√(s/n)",
       " * (b1 * b1 * ops.fmax(n_bias, 1.0) <= 4.0 * s)", "", FDI),
    _m("fdi-drift-half", "FDI: a residual grows beyond 50 % of its mean, not 10 %", "0.01 * bm * bm", "0.25 * bm * bm", FDI),
    _m("fdi-startup-flipped", "FDI: the start-up ends while x̂[0]'s error is still above fdi_startup σ",
       "(1.0 - conv1) * (1.0 - conv1) * Ri <= start * start * s", "(1.0 - conv1) * (1.0 - conv1) * Ri >= start * start * s", FDI),
    _m("fdi-startup-no-plant-mode", "FDI: the start-up ignores the plant's own mode (fdi_tau)",
       "(1.0 - conv) * decay * ops.if_else", "(1.0 - conv) * ops.if_else", FDI),
    _m("fdi-startup-no-update-share", "FDI: the start-up ignores the update's share hᵀP⁻h/s",
       "decay * ops.if_else(fin, Ri / s, 1.0)", "decay", FDI),
    _m("fdi-gate-not-lone", "FDI: a reading is gated even when another channel is beyond the gate on the same sample",
       "(sensor_ok, sensor_ok * lone)", "(sensor_ok, sensor_ok)", FDI),
    _m("fdi-gate-twice", "FDI: the gate excludes two readings in a row", "* (gated < 0.5)", "* (gated < 1.5)", FDI),
    _m("fdi-stuck-at-bound", "FDI: a reading at its declared lower bound can be stuck", "(mi > lo) * (mi < hi)", "(mi >= lo) * (mi < hi)", FDI),
    # -- the safe command, the correction, NARMA-L2's candidate, the estimator, the EKF's range (tests/test_algebra_rules.py ...)
    _m("safe-fallback-lower-bound", "safe command: a non-finite command falls back to the lower bound, not clip(u[n−1])",
       "ops.if_else(fin, u[j], ops.fmin(ops.fmax(u_prev[j], lo[j]), hi[j]))", "ops.if_else(fin, u[j], lo[j] + 0.0 * u_prev[j])", RULES),
    _m("safe-fallback-unclipped", "safe command: the fallback u[n−1] is not clipped to the bounds",
       "ops.if_else(fin, u[j], ops.fmin(ops.fmax(u_prev[j], lo[j]), hi[j]))", "ops.if_else(fin, u[j], u_prev[j])", RULES),
    _m("clip-upper-only", "clip: only the upper bound is applied",
       "return [ops.fmin(ops.fmax(u[j], lo[j]), hi[j]) for j in range(len(u))]", "return [ops.fmin(u[j], hi[j]) for j in range(len(u))]", RULES),
    _m("gn-move-penalty-sign", "Gauss-Newton: the move penalty pulls away from u[n−1]",
       "g[j] = g[j] - lam[j] * (u[j] - u_prev[j])", "g[j] = g[j] + lam[j] * (u[j] - u_prev[j])", RULES),
    _m("gn-no-lambda", "Gauss-Newton: λ left out of the normal equations", "M[j * nu + j] = M[j * nu + j] + lam[j]", "M[j * nu + j] = M[j * nu + j]", RULES),
    _m("rate-limit-lower-ignored", "correction: the rate limit does not narrow the lower bound",
       "lo = [ops.fmax(lo[j], u_prev[j] - du_max[j]) for j in range(nu)]", "lo = [lo[j] for j in range(nu)]", RULES),
    _m("rate-limit-upper-ignored", "correction: the rate limit does not narrow the upper bound",
       "hi = [ops.fmin(hi[j], u_prev[j] + du_max[j]) for j in range(nu)]", "hi = [hi[j] for j in range(nu)]", RULES),
    _m("gn-total-last-step", "correction: Σδu is the last step only", "total = [total[j] + du[j] for j in range(nu)]", "total = list(du)", RULES),
    _m("narma-residual-sign", "NARMA-L2: b = f − r instead of r − f", "b = [r_next[i] - f[i] for i in range(ny)]", "b = [f[i] - r_next[i] for i in range(ny)]", RULES),
    _m("narma-about-zero", "NARMA-L2: the step is added to 0, not to the Taylor point u0",
       "return clip(ops, [u0[j] + step[j] for j in range(nu)], lo, hi), ok", "return clip(ops, [step[j] for j in range(nu)], lo, hi), ok", RULES),
    _m("est-error-sign", "estimator: e = F − x̂ instead of x̂ − F", "e = [x_hat[i] - x_pred[i] for i in range(n)]", "e = [x_pred[i] - x_hat[i] for i in range(n)]", RULES),
    _m("est-no-mu", "estimator: the step size μ left out", "ops.fmin(ops.fmax(theta[j] + mu * step[j], lo[j]), hi[j])",
       "ops.fmin(ops.fmax(theta[j] + step[j], lo[j]), hi[j])", RULES),
    _m("est-no-delta", "estimator: the regularisation δ left out", "M[j * nth + j] = ops.if_else(held[j], 1.0, M[j * nth + j] + delta)",
       "M[j * nth + j] = ops.if_else(held[j], 1.0, M[j * nth + j])", RULES),
    _m("est-never-held", "estimator: no parameter is ever held", "held = [M[j * nth + j] < hold_tol for j in range(nth)]",
       "held = [M[j * nth + j] < 0.0 * hold_tol for j in range(nth)]", RULES),
    _m("est-held-coupled", "estimator: a held parameter stays coupled to the others", "M[j * nth + k] = keep * (1 - held[k]) * M[j * nth + k]",
       "M[j * nth + k] = M[j * nth + k]", RULES),
    _m("est-nonfinite-clipped", "estimator: a non-finite step is clipped instead of leaving θ̂",
       "out = [ops.if_else(ops.is_finite(step[j]), ", "out = [ops.if_else(True, ", RULES),
    _m("ekf-range-exclusive", "EKF: a value at its plausible range's upper end is rejected",
       "in_range = (zi >= lo[i]) * (zi <= hi[i])", "in_range = (zi >= lo[i]) * (zi < hi[i])", RULES),
    # -- the C library's settings checks (codegen/params_c.py, written into <model>_ctrl.c; tests/test_settings_rows.py)
    _m("c-pos-allows-zero", "C check: a variance/weight of 0 accepted", '"pos": f"isfinite({v}) && {v} > 0"', '"pos": f"isfinite({v}) && {v} >= 0"', C_CHECKS),
    _m("c-pos-allows-negative", "C check: a negative variance/weight (R < 0) accepted at init", '"pos": f"isfinite({v}) && {v} > 0"',
       '"pos": f"isfinite({v}) && {v} != 0"', C_CHECKS),
    _m("c-pos-allows-inf", "C check: an infinite variance/weight accepted", '"pos": f"isfinite({v}) && {v} > 0"', '"pos": f"{v} > 0"', C_CHECKS),
    _m("c-nonneg-allows-negative", "C check: delta, hold_tol, fdi_k may be slightly negative",
       '"nonneg": f"isfinite({v}) && {v} >= 0"', '"nonneg": f"isfinite({v}) && {v} >= -1e-300"', C_CHECKS),
    _m("c-unit-open", "C check: mu = 1 refused", '"unit": f"{v} > 0 && {v} <= 1"', '"unit": f"{v} > 0 && {v} < 1"', C_CHECKS),
    _m("c-gate-allows-inf", "C check: an infinite gate accepted", '"gate": f"{v} == 0 || (isfinite({v}) && {v} > 0)"', '"gate": f"{v} == 0 || {v} > 0"', C_CHECKS),
    _m("c-rate-allows-zero", "C check: a rate limit / CUSUM threshold of 0 accepted", '"rate": f"{v} > 0"', '"rate": f"{v} >= 0"', C_CHECKS),
    _m("c-count-whole", "C check: a fractional count accepted", "return (casadi_real)(long)v == v;", "return 1;", C_CHECKS),
    _m("c-count-max", "C check: counts up to 1e10 accepted", "v <= (casadi_real)1e9", "v <= (casadi_real)1e10", C_CHECKS),
    _m("c-within-nan", "C check: theta0/u_init need not be finite", '"within": f"isfinite({v}) && params->{f}{idx} <= {v}', '"within": f"params->{f}{idx} <= {v}', C_CHECKS),
    # (u_lo's own check is "finite" and comes first, so the isfinite(u_lo) of u_hi's pair check is redundant: no mutant there)
    _m("c-bounds-order", "C check: u_hi below u_lo accepted", '"finite_ge": f"isfinite({v}) && isfinite(params->{f}{idx}) && params->{f}{idx} <= {v}"',
       '"finite_ge": f"isfinite({v}) && isfinite(params->{f}{idx})"', C_CHECKS),
    _m("c-cov-symmetry-loose", "C check: Q/P0 symmetric to 1e-6 instead of 1e-12", "> (casadi_real)1e-12 * ref) return 0;", "> (casadi_real)1e-6 * ref) return 0;", C_CHECKS),
    _m("c-cov-semidefinite", "C check: a zero pivot (semidefinite Q/P0) accepted", "if (!(s > 0)) return 0;", "if (!(s >= 0)) return 0;", C_CHECKS),
    _m("c-cov-finite", "C check: non-finite Q/P0 entries not refused first", "if (!isfinite(a[i])) return 0;", "if (0) return 0;", C_CHECKS),
    # -- the metrics (rkctl/metrics/; tests/test_metrics_reference.py, hand-worked)
    _m("metric-settle-early", "settling time one sample early (the last sample outside the band)",
       "ts = float(tw[outside[-1] + 1] - t[i])", "ts = float(tw[outside[-1]] - t[i])", METRICS, False),
    _m("metric-lead-K-minus-1", "the summary's preview lead (K − 1)·Ts instead of K·Ts",
       "lead = float(settings.horizon) * k.Ts", "lead = float(settings.horizon - 1) * k.Ts", METRICS, False),
    _m("metric-known-mask-early", "J over known samples: the mask starts at n = start − 1", "rows[:start] = False", "rows[:start - 1] = False", METRICS, False),
    _m("metric-known-mask-late", "J over known samples: the mask starts at n = start + 1", "rows[:start] = False", "rows[:start + 1] = False", METRICS, False),
    _m("metric-window-no-lead", "per-output windows not cut by the preview lead", "win = (t >= t[i]) & (t < end_t)", "win = (t >= t[i]) & (t < end_t + lead)", METRICS, False),
    _m("metric-tracking-no-lead", "tracking_after_steps: windows not cut by the lead", "b = b - lead", "b = b", METRICS, False),
    _m("metric-tracking-settle", "tracking_after_steps: the settle allowance left out", "win = (t >= a + settle) & (t < b)", "win = (t >= a) & (t < b)", METRICS, False),
    # -- the sweep's chunk key (rkctl/studies/; tests/test_sweep.py, tests/test_study_keys.py)
    _m("key-ignores-settings", "chunk key: a point's settings (the sweep's fixed tuning) left out of its canonical form",
       'cfg["settings"] = {k: plain(v) for k, v in sorted(dict(self.config.settings).items())}', 'cfg["settings"] = {}', KEYS, False),
    _m("key-ignores-reference-content", "chunk key: a reference file by its path only, not its content",
       ', "reference_files": [_file_hash(p.config.reference_file) for p in points]}', '}', KEYS, False),
    Mutant(
        "h-at-prior-state",
        "generated ekf_predict: predicted measurement h(x̂[n−1]) instead of h(x⁻)",
        (("mn = plant.h(xe, u)", "mn = plant.h(x, u)"),),
    ),
)


# ------------------------------------------------------------------ machinery
def source_files(root: Path) -> list[Path]:
    return sorted(p for d in SOURCES for p in (root / d).rglob("*.py") if "__pycache__" not in p.parts)


def locate(root: Path, old: str) -> tuple[Path | None, str]:
    """The one source file containing ``old`` exactly once, or (None, why)."""
    hits = [(p, p.read_text().count(old)) for p in source_files(root)]
    hits = [(p, c) for p, c in hits if c]
    if len(hits) == 1 and hits[0][1] == 1:
        return hits[0][0], ""
    if not hits:
        return None, f"not found: {old!r}"
    return None, f"ambiguous ({', '.join(f'{p.relative_to(root)} x{c}' for p, c in hits)}): {old!r}"


def check_patches(mutants: tuple[Mutant, ...]) -> list[str]:
    errors = []
    for m in mutants:
        for old, _ in m.patches:
            path, why = locate(REPO, old)
            if path is None:
                errors.append(f"{m.name}: stale patch, {why}")
    return errors


def repo_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                         capture_output=True, check=True).stdout.decode()
    return [f for f in out.split("\0") if f and (REPO / f).is_file()]


def make_copy(dest: Path) -> None:
    for f in repo_files():
        target = dest / f
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / f, target)
    # pyproject maps rkctl.codegen to codegen/; with an editable install elsewhere the
    # copy would import that generator, so make the copy's own codegen/ the package.
    (dest / "rkctl" / "codegen").symlink_to(Path("..") / "codegen", target_is_directory=True)


def apply(dest: Path, m: Mutant) -> list[str]:
    changed = []
    for old, new in m.patches:
        path, why = locate(dest, old)
        if path is None:
            raise RuntimeError(f"{m.name}: {why}")
        path.write_text(path.read_text().replace(old, new))
        changed.append(str(path.relative_to(dest)))
    return sorted(set(changed))


def env_for(dest: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "RKCTL_"))}
    env.update(PYTHONPATH=str(dest), PYTHONDONTWRITEBYTECODE="1", RKCTL_CACHE_DIR=str(dest / ".cache"))
    return env


def check_imports(dest: Path) -> None:
    code = "import rkctl, rkctl.codegen; print(rkctl.__file__); print(rkctl.codegen.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=dest, env=env_for(dest), capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"the copy does not import: {out.stderr.strip()}")
    for line in out.stdout.split():
        if not Path(line).resolve().is_relative_to(dest.resolve()):
            raise RuntimeError(f"the copy imports {line}, outside the copy")


def run_tests(dest: Path, tests: tuple[str, ...]) -> tuple[bool, list[str], float]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf", *tests],
                          cwd=dest, env=env_for(dest), capture_output=True, text=True)
    failed = sorted({re.sub(r"\s+-\s.*$", "", ln[len("FAILED "):]) for ln in proc.stdout.splitlines() if ln.startswith(("FAILED ", "ERROR "))})
    if proc.returncode and not failed:
        failed = [f"pytest exit {proc.returncode}: {proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr.strip()[-300:]}"]
    return proc.returncode == 0, failed, time.perf_counter() - t0


def regenerate(dest: Path) -> str | None:
    """``make codegen`` in the copy: the generated C (compiled objects, fused step) is traced from the
    algebra a mutant patches, so a mutant must reach it. Returns why generation failed, or None."""
    proc = subprocess.run([sys.executable, "-m", "rkctl.codegen", "--out", "generated"], cwd=dest, env=env_for(dest),
                          capture_output=True, text=True)
    return None if proc.returncode == 0 else f"codegen failed: {(proc.stderr.strip() or proc.stdout.strip())[-300:]}"


def run_one(m: Mutant | None, tests_override: tuple[str, ...] | None) -> dict:
    with tempfile.TemporaryDirectory(prefix="rkctl-mutant-") as tmp:
        dest = Path(tmp)
        make_copy(dest)
        check_imports(dest)
        files = apply(dest, m) if m is not None else []
        tests = tests_override or (m.tests if m is not None else TESTS)
        why = regenerate(dest) if m is None or m.regenerate else None
        if why is not None:  # a mutant that breaks the generator is rejected before any test
            return {"mutant": m, "files": files, "passed": False, "failed": [why], "seconds": 0.0}
        passed, failed, dt = run_tests(dest, tests)
    return {"mutant": m, "files": files, "passed": passed, "failed": failed, "seconds": dt}


def killed_by(failed: list[str]) -> str:
    """'test_file.py::test_a (3), test_b (1)': failing tests per function, parametrisations counted."""
    count: dict[str, int] = {}
    for f in failed:
        key = re.sub(r"\[.*\]$", "", f.removeprefix("tests/"))
        count[key] = count.get(key, 0) + 1
    return ", ".join(f"{k} ({n})" if n > 1 else k for k, n in count.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", dest="select", help="only mutants whose name contains this")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--jobs", type=int, default=min(4, os.cpu_count() or 1), help="mutants run in parallel (default: %(default)s)")
    ap.add_argument("--tests", nargs="+", help=f"tests to run instead of each mutant's own (default: {' '.join(TESTS)})")
    args = ap.parse_args(argv)

    mutants = tuple(m for m in MUTANTS if not args.select or args.select in m.name)
    if args.list:
        for m in mutants:
            print(f"{m.name:30s} {m.what}")
        return 0
    if not mutants:
        print(f"mutation: no mutant matches {args.select!r}", file=sys.stderr)
        return 2
    errors = check_patches(mutants)
    if errors:
        print("mutation: the check is out of date with the sources:\n  " + "\n  ".join(errors), file=sys.stderr)
        return 2
    tests = tuple(args.tests) if args.tests else None

    t0 = time.perf_counter()
    sets = [tests] if tests else list(dict.fromkeys(m.tests for m in mutants))
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        bases = list(pool.map(lambda ts: run_one(None, ts), sets))
    for ts, base in zip(sets, bases):
        if not base.get("passed"):
            print(f"mutation: the unmutated tests ({' '.join(ts)}) fail in the copy, nothing to check:\n  " + "\n  ".join(base["failed"]),
                  file=sys.stderr)
            return 2
        print(f"unmutated: {' '.join(ts)} pass ({base['seconds']:.1f} s)")
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        results = list(pool.map(lambda m: run_one(m, tests), mutants))

    w = max(len(m.name) for m in mutants)
    print(f"\n{'mutant':{w}s}  result    killed by")
    survived = 0
    for r in results:
        m = r["mutant"]
        if r["passed"]:
            survived += 1
            verdict, by = "SURVIVED", f"({', '.join(r['files'])}: {m.what})"
        else:
            verdict = "killed"
            by = killed_by(r["failed"])
        print(f"{m.name:{w}s}  {verdict:8s}  {by}")
    print(f"\n{len(results) - survived}/{len(results)} killed, {survived} survived ({time.perf_counter() - t0:.0f} s)")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
