"""``index.md``: every figure of a results folder with a caption saying what it shows.

The captions follow from the file names rkctl gives its figures (the
paper's numbering on its benchmark, ``<controller>_<case>_tracking.png``
elsewhere, a sweep's ``j_distribution.png``, ...); a PNG of another name is
listed under its name. ``rkctl reproduce`` and ``rkctl compare`` write the
index after their figures, ``rkctl plot`` after re-drawing them.
"""

from __future__ import annotations

import re
from pathlib import Path

from rkctl.atomic import write_text
from rkctl.control.registry import CONTROLLERS, label

__all__ = ["caption", "write_index"]

_CTRL = "(?P<ctrl>" + "|".join(re.escape(c) for c in sorted(CONTROLLERS, key=len, reverse=True)) + ")"
_TRACK = "outputs with their references, control inputs with their bounds, correction terms δu (and θ̂ when θ varies)"
_SHARE = "control task share of the correction's start (u* or u[n−1]) and of δu in each command [%]"
_TIMES = "computation time of each controller step, one panel per case [µs]"
_BANDS = "over the noise seeds, median and 10-90 % band: the index J up to each time, θ̂ and the state estimation error max |x − x̂|"
_SWEEP = {
    "j_distribution": "Sweep: index J of every run, one box per controller (and case)",
    "robustness_map": "Sweep: median J over the true-plant parameter error × case (noise level), per controller",
    "tuning_landscape": "Sweep: median J over the move penalty λ (as a multiple of the plant's) × horizon K, per controller",
    "tracking": f"The run: {_TRACK}",
    "share": f"The run: {_SHARE}",
}


def _who(ctrl: str, case: str | None = None) -> str:
    return label(ctrl) + (f", {case} case" if case else "")


def caption(name: str) -> str:
    """The caption of a figure file rkctl writes, from its name (the name itself for others).

    Parameters
    ----------
    name : str
        File name, e.g. ``fig04_narma-l2_nominal.png``.
    """
    stem = Path(name).stem
    m = re.fullmatch(r"fig(?P<n>\d\d)_" + _CTRL + r"(?:_(?P<rest>.+))?", stem)
    if m:
        n, ctrl, rest = int(m["n"]), m["ctrl"], m["rest"] or ""
        if rest == "times":
            return f"Fig. {n} (the paper's numbering): {_who(ctrl)}, {_TIMES}"
        if rest.endswith("_share"):
            return f"Fig. {n} (the paper's numbering): {_who(ctrl, rest[:-6])}, {_SHARE}"
        return f"Fig. {n} (the paper's numbering): {_who(ctrl, rest)}, {_TRACK}"
    m = re.fullmatch(_CTRL + r"(?:_(?P<rest>.+))?", stem)
    if m and m["rest"]:
        ctrl, rest = m["ctrl"], m["rest"]
        if rest == "times":
            return f"{_who(ctrl)}: {_TIMES}"
        for suffix, what in (("_share", _SHARE), ("_tracking", _TRACK), ("_bands", _BANDS)):
            if rest.endswith(suffix):
                return f"{_who(ctrl, rest[: -len(suffix)])}: {what}"
    m = re.fullmatch(r"compare_(?P<case>.+)", stem)
    if m:
        return f"Every controller on the {m['case']} case: outputs and inputs over time"
    return _SWEEP.get(stem, stem)


def write_index(folder: str | Path, title: str, intro: str, source: str | Path | None = None) -> Path:
    """Write ``folder/index.md``: every PNG in ``folder``, sorted by name, with its caption and the image.

    Parameters
    ----------
    folder : path
        The results folder.
    title : str
        The page's heading.
    intro : str
        One paragraph under it (who wrote the figures).
    source : path, optional
        The folder with the runs' files, when it is not ``folder``.
    """
    folder = Path(folder)
    figures = sorted(p.name for p in folder.glob("*.png"))
    where = "here" if source is None else f"in {source}"
    lines = [f"# {title}", "", f"{intro} {len(figures)} figures; `rkctl plot {source or folder}` redraws them from the CSV and JSON files {where}.", ""]
    for name in figures:
        text = caption(name)
        lines += [f"## {name}", "", text + ".", "", f"![{text}]({name})", ""]
    return write_text(folder / "index.md", "\n".join(lines))
