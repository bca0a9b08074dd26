"""The unbiased mutation run: mutmut over the pure-Python modules, each with the tests that cover it.

mutmut (the ``mutation`` extra) generates every mutant its operators give for
a function (comparison, arithmetic and boolean operators, numbers, strings,
arguments, return values, ...), not ones chosen by someone who knows the
tests, and runs for each only the tests that reach that function. Each group
below runs in its own copy of the repository under ``build/mutmut/<group>``
(kept: a re-run only tests what changed), with the tests that cover its
modules, so that a group finishes in minutes on two shared cores.

    python tools/mutmut_run.py                  # every group (make mutation-unbiased)
    python tools/mutmut_run.py -g metrics atomic
    python tools/mutmut_run.py --list           # the groups, their modules and tests
    python tools/mutmut_run.py --doc docs/testing.md   # also write the score table there

The score of a module is killed / (mutants − equivalent); a mutant that no
test reaches counts as surviving. ``tools/mutmut_equivalent.txt`` lists the
survivors that are equivalent (no test can tell them from the original: the
same behaviour), one per line with its reason; an entry that no longer names
a surviving mutant is reported as stale. Exit status 1 when a module scores
below ``--target`` (90 %), 2 when mutmut itself fails.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EQUIVALENT = REPO / "tools" / "mutmut_equivalent.txt"
ALSO_COPY = ["codegen", "generated", "embedded", "examples", "docs"]  # docs: the settings table test reads docs/settings.md
BEGIN, END = "<!-- mutmut-scores -->", "<!-- /mutmut-scores -->"


@dataclass(frozen=True)
class Group:
    name: str
    modules: tuple[str, ...]  # files to mutate (globs of mutmut's only_mutate)
    tests: tuple[str, ...]  # the tests that cover them (pytest arguments)
    skip: tuple[str, ...] = ()  # top-level functions of its modules not mutated (other tests' subject)


GROUPS = (
    Group("atomic", ("rkctl/atomic.py",), ("tests/test_atomic.py", "tests/test_outputs.py::test_atomic_path_leaves_no_file_on_error",
                                           "tests/test_outputs.py::test_atomic_path_keeps_the_old_file_on_interrupt")),
    Group("metrics", ("rkctl/metrics/index.py", "rkctl/metrics/tracking.py", "rkctl/metrics/summary.py"),
          ("tests/test_metrics_reference.py",)),
    Group("settings", ("rkctl/settings/checks.py", "rkctl/settings/table.py", "rkctl/settings/resolved.py", "rkctl/settings/targets.py",
                       "rkctl/settings/signals.py", "rkctl/settings/consumers.py"),
          ("tests/test_settings_rows.py", "tests/test_settings_checks.py")),
    Group("scenario", ("rkctl/sim/scenario.py",), ("tests/test_scenario_faults.py",)),
    Group("faults", ("rkctl/sim/faults.py",), ("tests/test_scenario_faults.py",)),
    # the study keys and summaries; the running of chunks (in-process and on Dask) is tests/test_sweep.py's, not mutated here
    Group("study", ("rkctl/studies/sweep_grid.py", "rkctl/studies/sweep_table.py", "rkctl/studies/sweep.py"),
          ("tests/test_study_keys.py", "tests/test_sweep.py::test_the_chunk_key_changes_with_each_field_that_changes_a_result_alone",
           "tests/test_sweep.py::test_the_chunk_key_changes_with_each_axis_and_the_fixed_tuning_of_a_grid"),
          ("run_chunk", "_run_distributed")),
)


def _unmutated(text: str, skip: tuple[str, ...]) -> str:
    """``text`` with each top-level function named in ``skip`` between mutmut's ``no mutate start``/``end`` pragmas.

    (mutmut's do_not_mutate_patterns only spare the lines they match, not a whole function.)
    """
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    spans = sorted(((min([n.lineno] + [d.lineno for d in n.decorator_list]), n.end_lineno) for n in tree.body
                    if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name in skip), reverse=True)
    for first, last in spans:
        lines[last:last] = ["# pragma: no mutate end\n"]
        lines[first - 1:first - 1] = ["# pragma: no mutate start\n"]
    return "".join(lines)


def _copy(dest: Path, g: Group | None = None) -> None:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO, capture_output=True,
                         check=True).stdout.decode()
    keep = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()} if dest.exists() else set()
    for f in (f for f in out.split("\0") if f and (REPO / f).is_file()):
        target = dest / f
        data = (REPO / f).read_bytes()
        if g is not None and g.skip and f in g.modules:
            data = _unmutated(data.decode(), g.skip).encode()
        if f in keep and target.read_bytes() == data:
            continue  # unchanged: mutmut keeps its results for it
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / f, target)
        target.write_bytes(data)


def _config(g: Group) -> str:
    def arr(xs: list[str] | tuple[str, ...]) -> str:
        return "[" + ", ".join(f'"{x}"' for x in xs) + "]"
    return ("\n[tool.mutmut]\n"
            f"source_paths = {arr(['rkctl'])}\n"
            f"only_mutate = {arr(g.modules)}\n"
            f"also_copy = {arr(ALSO_COPY)}\n"
            f"pytest_add_cli_args_test_selection = {arr(g.tests)}\n"
            f"pytest_add_cli_args = {arr(['-p', 'no:cacheprovider', '-q', '-x'])}\n")


def run_group(g: Group, jobs: int, fresh_only: bool = False) -> tuple[dict[str, str], float]:
    """Run mutmut for one group; returns (mutant name -> status, seconds).

    ``fresh_only``: no mutmut run; the survivors of the last one (and the mutants it left with no test) against
    the tests as they are now, each in a fresh process (after tests were added for them: mutmut itself would
    re-test every function those test files reach).
    """
    dest = REPO / "build" / "mutmut" / g.name
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "RKCTL_"))}
    # one library cache for the group (the tests' too: a mutant of these modules does not change the C it is keyed by)
    env.update(RKCTL_CACHE_DIR=str(dest / ".cache"), RKCTL_TEST_CACHE_DIR=str(dest / ".cache"), PYTHONDONTWRITEBYTECODE="1")
    mutmut = str(Path(sys.executable).parent / "mutmut")
    t0 = time.perf_counter()
    if fresh_only:
        for sub in (dest, dest / "mutants"):
            shutil.copytree(REPO / "tests", sub / "tests", dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__"))
    else:
        _copy(dest, g)
        base = (REPO / "pyproject.toml").read_text()
        (dest / "pyproject.toml").write_text(base + _config(g))
        proc = subprocess.run([mutmut, "run", "--max-children", str(jobs)], cwd=dest, env=env, capture_output=True, text=True)
        (dest / "mutmut-run.log").write_text(proc.stdout + proc.stderr)
        if proc.returncode:
            raise RuntimeError(f"mutmut run failed for {g.name} (log: {dest / 'mutmut-run.log'}): {(proc.stderr or proc.stdout)[-600:]}")
    res = subprocess.run([mutmut, "results", "--all", "true"], cwd=dest, env=env, capture_output=True, text=True, check=True).stdout
    status = dict(re.findall(r"^\s*(\S+): (.+?)\s*$", res, re.M))
    alive = ("no tests", "survived") if fresh_only else ("no tests",)
    equiv = equivalents()
    status.update(run_fresh(g, dest, env, [n for n, st in status.items() if st in alive and n not in equiv], jobs))
    return status, time.perf_counter() - t0


def run_fresh(g: Group, dest: Path, env: dict[str, str], names: list[str], jobs: int) -> dict[str, str]:
    """The mutants mutmut attributes no test to, each against all the group's tests in a fresh process.

    mutmut runs a mutant in a child forked from a process that has imported the
    modules already, and attributes to a function only the tests that call it;
    code that runs at import (the settings table's rows, checked and laid out
    when ``rkctl.settings`` is imported) is then never tested. A fresh
    interpreter with ``MUTANT_UNDER_TEST`` set imports the mutant. A mutant no
    test reaches at all survives here too. Results are kept in
    ``fresh-results.json`` beside mutmut's: a killed mutant is run again only
    when its module's mutated source changed, a survivor on every run.
    """
    import hashlib
    from concurrent.futures import ThreadPoolExecutor

    store = dest / "fresh-results.json"
    done = json.loads(store.read_text()) if store.exists() else {}

    def source_hash(name: str) -> str:
        return hashlib.sha256((dest / "mutants" / (module_of(name).replace(".", "/") + ".py")).read_bytes()).hexdigest()

    def one(name: str) -> tuple[str, str]:
        h = source_hash(name)
        if done.get(name, {}).get("source") == h and done[name]["status"] != "survived":
            return name, done[name]["status"]
        try:
            rc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *g.tests], cwd=dest / "mutants",
                                env={**env, "MUTANT_UNDER_TEST": name}, capture_output=True, timeout=600).returncode
            st = "survived" if rc == 0 else "killed"
        except subprocess.TimeoutExpired:
            st = "timeout"
        with lock:  # saved as it goes: a run stopped part-way keeps what it tested
            done[name] = {"source": h, "status": st}
            store.write_text(json.dumps(done, indent=1, sort_keys=True) + "\n")
        return name, st

    lock = threading.Lock()
    with ThreadPoolExecutor(max(1, jobs)) as pool:
        return dict(pool.map(one, names))


def module_of(mutant: str) -> str:
    """``rkctl.atomic.x_write_text__mutmut_3`` -> ``rkctl.atomic``."""
    return re.split(r"\.x_|\.xǁ", mutant, maxsplit=1)[0]


def equivalents() -> dict[str, str]:
    out = {}
    for line in EQUIVALENT.read_text().splitlines() if EQUIVALENT.exists() else []:
        line = line.strip()
        if line and not line.startswith("#"):
            name, _, why = line.partition(" ")
            out[name] = why.strip()
    return out


def scores(status: dict[str, str], equiv: dict[str, str]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for name, st in status.items():
        row = out.setdefault(module_of(name), {"mutants": 0, "killed": 0, "equivalent": 0, "survived": 0})
        row["mutants"] += 1
        if st in ("killed", "timeout", "segfault"):
            row["killed"] += 1
        elif name in equiv:
            row["equivalent"] += 1
        else:
            row["survived"] += 1
    return out


def table(rows: dict[str, dict[str, int]], times: dict[str, float], groups: dict[str, str]) -> str:
    lines = ["| module | group | mutants | killed | equivalent | survived | score | run time of the group |", "|---|---|---|---|---|---|---|---|"]
    for mod in sorted(rows):
        r = rows[mod]
        den = r["mutants"] - r["equivalent"]
        lines.append(f"| `{mod}` | {groups[mod]} | {r['mutants']} | {r['killed']} | {r['equivalent']} | {r['survived']} | "
                     f"{100.0 * r['killed'] / den if den else 100.0:.1f} % | {times[groups[mod]]:.0f} s |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-g", "--groups", nargs="+", help="only these groups")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--jobs", type=int, default=2, help="mutants tested in parallel (default 2)")
    ap.add_argument("--target", type=float, default=90.0, help="minimum score per module [%%] (default 90)")
    ap.add_argument("--doc", help="write the score table into this markdown file, between the mutmut-scores markers")
    ap.add_argument("--fresh-only", action="store_true",
                    help="no mutmut run: re-test the last run's survivors against the current tests, each in a fresh process")
    args = ap.parse_args(argv)
    groups = [g for g in GROUPS if not args.groups or g.name in args.groups]
    if args.list:
        for g in groups:
            print(f"{g.name:9s} {' '.join(g.modules)}\n{'':9s} tests: {' '.join(g.tests)}")
        return 0
    equiv = equivalents()
    status: dict[str, str] = {}
    times: dict[str, float] = {}
    owner: dict[str, str] = {}
    for g in groups:
        try:
            st, dt = run_group(g, args.jobs, args.fresh_only)
        except RuntimeError as exc:
            print(f"mutmut_run: {exc}", file=sys.stderr)
            return 2
        status.update(st)
        times[g.name] = dt
        for name in st:
            owner[module_of(name)] = g.name
        print(f"{g.name}: {len(st)} mutants in {dt:.0f} s", flush=True)
    rows = scores(status, equiv)
    text = table(rows, times, owner)
    total = sum(times.values())
    print(text)
    print(f"\ntotal run time {total:.0f} s ({total / 60:.1f} min), {len(status)} mutants")
    ran = {module_of(n) for n in status}
    stale = [n for n in equiv if module_of(n) in ran and status.get(n) != "survived"]
    if stale:
        print("stale entries of tools/mutmut_equivalent.txt (no longer surviving mutants):\n  " + "\n  ".join(stale))
    left = sorted(n for n, st in status.items() if st not in ("killed", "timeout", "segfault") and n not in equiv)
    if left:
        print(f"survivors not listed as equivalent ({len(left)}):\n  " + "\n  ".join(f"{n}: {status[n]}" for n in left))
    if args.doc:
        doc = Path(args.doc)
        body = doc.read_text()
        block = f"{BEGIN}\n{text}\n\nTotal run time {total / 60:.1f} min ({len(status)} mutants, `--jobs {args.jobs}`).\n{END}"
        body = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, body, flags=re.S) if BEGIN in body else body + "\n" + block + "\n"
        doc.write_text(body)
    low = [m for m, r in rows.items() if r["mutants"] > r["equivalent"] and 100.0 * r["killed"] / (r["mutants"] - r["equivalent"]) < args.target]
    if low:
        print(f"below {args.target:g} %: {', '.join(sorted(low))}")
    return 1 if low else 0


if __name__ == "__main__":
    sys.exit(main())
