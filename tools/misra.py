"""MISRA C:2012 check of the controller C (``make misra``; docs/misra.md).

Runs cppcheck's MISRA addon over the hand-written library (embedded/rkctl_ctrl.c, once per
shipped model, whose generated header it includes) and over every shipped model's generated
controller step (generated/<model>/<model>_ctrl.c), findings in included headers counted with
their header. Each finding is classified by tools/misra_categories.txt (Mandatory, Required,
Advisory) and matched against the deviation records of docs/misra.md (rule, files, functions).
Prints a summary per rule; exits 1 when a Required or Mandatory finding has no deviation (a
Mandatory one cannot be deviated), or when cppcheck could not check a file.

    python tools/misra.py [--rule-texts FILE] [--out FILE] [--jobs N] [--model NAME ...]

``--rule-texts``: the user's copy of the MISRA rule texts (cppcheck's --rule-texts format, the
rules' Appendix A); the texts are MISRA's copyright and not shipped, the categories are.
Only the standard library: runs from any Python 3.10+.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CATEGORIES = ROOT / "tools" / "misra_categories.txt"
DEVIATIONS = ROOT / "docs" / "misra.md"
# One configuration (the file's own defaults: casadi_real = double) on an ILP32 target like the
# Cortex-M. The two ValueFlow limits keep cppcheck at ~40 s per generated file instead of ~110 s;
# on the shipped files they give the same findings as without (measured).
CPPCHECK = ["cppcheck", "--std=c99", "--language=c", "--platform=unix32", "--max-configs=1", "--quiet",
            "--valueflow-max-iterations=1", "--performance-valueflow-max-time=2",
            "--template={file}\t{line}\t{id}\t{message}"]
RULE_ID = re.compile(r"^misra-c2012-(\d+\.\d+)$")


@dataclass(frozen=True)
class Finding:
    file: str  # relative to the repository
    line: int
    rule: str  # "10.3", or cppcheck's own id for a finding that is not a MISRA rule
    function: str  # enclosing function, "" at file scope
    message: str


@dataclass(frozen=True)
class Deviation:
    ident: str
    rule: str
    files: tuple[str, ...]
    functions: tuple[str, ...]

    def covers(self, f: Finding) -> bool:
        return (f.rule == self.rule and any(fnmatch.fnmatch(f.file, g) for g in self.files)
                and any(fnmatch.fnmatch(f.function or "(file scope)", g) for g in self.functions))


def categories(path: Path = CATEGORIES) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            rule, cat = line.split()
            out[rule] = cat
    return out


def _cells(line: str) -> list[str]:
    return [c.strip().strip("`").strip() for c in line.strip().strip("|").split("|")]


def deviations(path: Path = DEVIATIONS) -> list[Deviation]:
    """The rows of docs/misra.md's deviation table: | D<n> | rule | category | files | functions | ... |."""
    out = []
    for line in path.read_text().splitlines():
        cells = _cells(line) if line.startswith("| D") else []
        if len(cells) >= 5 and re.fullmatch(r"D\d+", cells[0]):
            globs = [tuple(g.strip().strip("`") for g in c.split(",")) for c in (cells[3], cells[4])]
            out.append(Deviation(cells[0], cells[1].removeprefix("Rule ").strip(), globs[0], globs[1]))
    return out


_DEF = re.compile(r"^[A-Za-z_][\w \t\*]*?\b(\w+)\s*\(")
_PREFIXED = re.compile(r"\bRKCTL_PREFIX\((\w+)\)\s*\(")  # the library's functions: RKCTL_PREFIX(ctrl_init)(...)


def functions_by_line(text: str) -> list[str]:
    """For each line (index = line - 1) the function whose body holds it, "" at file scope."""
    names, depth, current, pending, skip = [], 0, "", "", False
    for line in text.splitlines():
        code = re.sub(r'"(\\.|[^"\\])*"|\'(\\.|[^\'\\])*\'|//.*$', "", line)
        if code.startswith("#"):
            skip = skip or code.startswith("#ifdef __cplusplus")
            skip = skip and not code.startswith("#endif")
            names.append(current)
            continue
        if skip:
            names.append(current)
            continue
        if depth == 0:
            m = _PREFIXED.search(code) or _DEF.match(code)
            pending = m.group(1) if m and not code.rstrip().endswith(";") else pending if code.strip() == "{" else ""
        opens, closes = code.count("{"), code.count("}")
        if depth == 0 and opens:
            current = pending
        names.append(current)
        depth = max(0, depth + opens - closes)
        if depth == 0:
            current = ""
    return names


PARTS = ("library", "generated")


def units(models: list[str], parts: tuple[str, ...] = PARTS) -> list[tuple[str, list[str]]]:
    """(source, extra cppcheck arguments) for the library once per model and each model's controller step."""
    out = []
    for m in models:
        gen = ROOT / "generated" / m
        if "library" in parts:
            out.append(("embedded/rkctl_ctrl.c", [f"-I{gen}", f"-I{ROOT / 'embedded'}", f'-DRKCTL_MODEL_HEADER="{m}_ctrl.h"']))
        if "generated" in parts:
            out.append((f"generated/{m}/{m}_ctrl.c", [f"-I{gen}"]))
    return out


def _run(source: str, extra: list[str], addon: str, work: Path) -> tuple[list[tuple[str, int, str, str]], str]:
    """cppcheck on a copy of ``source`` in its own directory ``work`` (the addon writes its file list next to
    the source: two runs in one directory would race); headers come from the repository through -I."""
    work.mkdir(parents=True)
    shutil.copyfile(ROOT / source, work / Path(source).name)  # an absolute source stays itself
    proc = subprocess.run([*CPPCHECK, f"--addon={addon}", *extra, Path(source).name], cwd=work, capture_output=True, text=True)
    rows, other = [], []
    for line in proc.stderr.splitlines():
        parts = line.split("\t")
        if len(parts) == 4 and parts[1].isdigit():
            rows.append((source if parts[0] == Path(source).name else parts[0], int(parts[1]), parts[2], parts[3]))
        elif line.strip():
            other.append(line)
    if proc.returncode != 0:
        other.append(f"cppcheck exited {proc.returncode}")
    return rows, "\n".join(other)


def run_units(todo: list[tuple[str, list[str]]], rule_texts: Path | None = None, jobs: int = 2) -> list[tuple[str, list, str]]:
    """cppcheck's raw output per unit of ``todo`` (:func:`units`): (source, [(file, line, id, message)], anything else it printed)."""
    with tempfile.TemporaryDirectory() as tmp:
        addon = "misra"
        if rule_texts is not None:
            addon = str(Path(tmp, "misra.json"))
            Path(addon).write_text(json.dumps({"script": "misra.py", "args": [f"--rule-texts={rule_texts.resolve()}"]}))
        with ThreadPoolExecutor(jobs) as pool:
            results = list(pool.map(lambda iu: (iu[1][0], *_run(iu[1][0], iu[1][1], addon, Path(tmp, f"u{iu[0]}"))),
                                    enumerate(todo)))
    return results


def collect(results: list[tuple[str, list, str]]) -> tuple[list[Finding], list[str]]:
    """Every distinct finding over the units, and the problems that mean a file was not (fully) checked."""
    texts: dict[str, list[str]] = {}
    found: dict[tuple[str, int, str], Finding] = {}
    problems = []
    for source, rows, other in results:
        if other:
            problems.append(f"{source}: {other}")
        for file, line, ident, message in rows:
            path = Path(file) if Path(file).is_absolute() else ROOT / file
            rel = file if not path.is_file() else str(path.resolve().relative_to(ROOT)) if path.resolve().is_relative_to(ROOT) \
                else str(path.resolve())  # cppcheck's "nofile": no place
            if rel not in texts:
                texts[rel] = functions_by_line(path.read_text()) if path.is_file() else []
            m = RULE_ID.match(ident)
            if m is None:  # not a MISRA finding: cppcheck's own notes, or a file it could not check
                if ident not in ("missingIncludeSystem", "checkersReport", "toomanyconfigs"):  # one configuration on purpose
                    problems.append(f"{rel}:{line}: {ident}: {message}")
                continue
            fn = texts[rel][line - 1] if 0 < line <= len(texts[rel]) else ""
            key = (rel, line, m.group(1))
            found.setdefault(key, Finding(rel, line, key[2], fn, message))
    return sorted(found.values(), key=lambda f: (f.file, f.line, f.rule)), problems


def _rule_key(rule: str) -> tuple:
    return tuple(int(x) for x in rule.split(".")) if re.fullmatch(r"\d+\.\d+", rule) else (999, 0)


def summarize(findings: list[Finding], cats: dict[str, str], devs: list[Deviation]) -> tuple[str, list[Finding]]:
    """The per-rule table (markdown) and the findings that fail the check."""
    by_rule: dict[str, list[Finding]] = defaultdict(list)
    for f in findings:
        by_rule[f.rule].append(f)
    failing, used = [], Counter()
    lines = ["| rule | category | findings | deviated | undeviated | files (findings) | deviation |", "|---|---|---|---|---|---|---|"]
    for rule in sorted(by_rule, key=_rule_key):
        cat = cats.get(rule, "Required")
        fs = by_rule[rule]
        dev_of = {f: next((d for d in devs if d.covers(f)), None) if cat != "Mandatory" else None for f in fs}
        ids = sorted({d.ident for d in dev_of.values() if d}, key=lambda s: int(s[1:]))
        used.update(ids)
        undeviated = [f for f in fs if dev_of[f] is None]
        if cat in ("Required", "Mandatory"):
            failing += undeviated
        files = ", ".join(f"{k} ({v})" for k, v in sorted(Counter(f.file for f in fs).items()))
        lines.append(f"| {rule} | {cat} | {len(fs)} | {len(fs) - len(undeviated)} | {len(undeviated)} | {files} | {', '.join(ids) or '-'} |")
    n_req = sum(1 for f in findings if cats.get(f.rule, "Required") != "Advisory")
    lines += ["", f"{len(findings)} findings ({n_req} of Required/Mandatory rules), {len(failing)} undeviated Required/Mandatory."]
    unused = [d.ident for d in devs if d.ident not in used]
    if unused:
        lines.append(f"Deviation records with no finding (no longer needed?): {', '.join(unused)}.")
    return "\n".join(lines), failing


def shipped_models() -> list[str]:
    return sorted(p.parent.name for p in (ROOT / "generated").glob("*/manifest.json") if (p.parent / f"{p.parent.name}_ctrl.c").exists())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rule-texts", type=Path, help="MISRA rule texts, cppcheck's --rule-texts format (yours; not shipped)")
    ap.add_argument("--out", type=Path, help="also write the summary (markdown) here")
    ap.add_argument("--jobs", type=int, default=2, help="cppcheck processes at once [count]")
    ap.add_argument("--model", action="append", help="only this shipped model (repeatable); default: every one in generated/")
    ap.add_argument("--part", choices=PARTS, action="append", help="only the library or only the generated C (default: both)")
    a = ap.parse_args(argv)
    if shutil.which("cppcheck") is None:
        print("misra: cppcheck not found (make embedded-deps installs it)", file=sys.stderr)
        return 2
    if a.rule_texts is not None and not a.rule_texts.is_file():
        print(f"misra: --rule-texts: no such file {a.rule_texts}", file=sys.stderr)
        return 2
    if a.jobs < 1:
        print(f"misra: --jobs must be >= 1 [count], got {a.jobs}", file=sys.stderr)
        return 2
    models = a.model or shipped_models()
    findings, problems = collect(run_units(units(models, tuple(a.part or PARTS)), a.rule_texts, a.jobs))
    table, failing = summarize(findings, categories(), deviations())
    text = f"MISRA C:2012 (cppcheck MISRA addon), {' and '.join(a.part or PARTS)} of models {', '.join(models)}\n\n{table}\n"
    for f in failing:
        text += f"UNDEVIATED {f.file}:{f.line}: Rule {f.rule} ({f.function or 'file scope'}): {f.message}\n"
    for p in problems:
        text += f"NOT CHECKED {p}\n"
    print(text, end="")
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    return 1 if failing or problems else 0


if __name__ == "__main__":
    sys.exit(main())
