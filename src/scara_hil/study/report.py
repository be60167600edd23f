"""A study's report: how the improvement over PD depends on each key (robustness curves), over
two keys at once (heatmaps), and where it is at TARGET_IMPROVEMENT on both joints.

Every figure is the last trial's, as the table's improvement columns are. A point may have been
at the target at some earlier trial and fallen below it since (the table's trials_to_100x): the
report counts those apart and says "at some trial" for them, never plain "reached"."""
from __future__ import annotations

from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np

from ..analysis.claims import TARGET_IMPROVEMENT

if TYPE_CHECKING:
    from ..analysis.drawing import Drawing

AT_TARGET = f"≥ {TARGET_IMPROVEMENT:g}×"


def write(folder: Path, rows: list[dict], keys: list[str], rig: str | None, drawing: Drawing) -> Path:
    """report.md, and its figures (study/figures.py) added to `drawing` (drawn by its caller)."""
    ok = [row for row in rows if row["status"] == "ok"]
    failed = [row for row in rows if row["status"] != "ok"]
    lines = [f"# Study: {len(rows)} points, {len(ok)} ran, {len(failed)} failed", "",
             f"Each point: the configured controller and PD simulated (rig model: {rig or 'the configuration’s'}); "
             f"improvement = PD's RMS error / the controller's, at the last trial. "
             f"“{AT_TARGET} at the last trial”: the points whose last trial is {AT_TARGET} on both joints. "
             f"“{AT_TARGET} at some trial”: the points where each joint was {AT_TARGET} at some trial (not "
             f"necessarily the same one, nor the last); “first trial {AT_TARGET}” is the later joint's first.", ""]
    for key in keys:
        values = key_values(ok, key)
        if len(values) < 2:
            continue
        path = folder / f"improvement_by_{_file(key)}.png"
        drawing.add("study.figures:robustness_curve", path, ok, key, values)
        lines += [f"## {key}", "", f"![improvement by {key}]({path.name})", "",
                  f"| value | points | {AT_TARGET} at the last trial | {AT_TARGET} at some trial | "
                  f"median improvement at the last trial, j1 | j2 | median first trial {AT_TARGET} |",
                  "|---|---|---|---|---|---|---|"]
        for value in values:
            group = [row for row in ok if row[f"set:{key}"] == value]
            trials = [row["trials_to_100x"] for row in group if _at_some_trial(row)]
            lines.append(f"| {label(value)} | {len(group)} | {sum(map(at_last_trial, group))} | {len(trials)} | "
                         f"{np.median([r['improvement_j1'] for r in group]):.0f}× | "
                         f"{np.median([r['improvement_j2'] for r in group]):.0f}× | "
                         f"{np.median(trials) if trials else '–'} |")
        lines += ["", _answer(ok, key, values), ""]
    axes = [k for k in keys if len(key_values(ok, k)) >= 2 and not k.endswith("seed")]     # seeds: repeats
    if len(axes) >= 2:
        x, y = axes[:2]
        path = folder / f"heatmap_{_file(x)}_{_file(y)}.png"
        drawing.add("study.figures:heatmap", path, ok, x, y)
        lines += [f"## {x} × {y}", "", f"![heatmap]({path.name})", ""]
    if failed:
        lines += ["## Failed points", ""] + [f"- {row['point']} ({_overrides(row)}): {row['error']}"
                                            for row in failed[:20]]
        if len(failed) > 20:
            lines.append(f"- … and {len(failed) - 20} more (points.csv, column error)")
    path = folder / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _answer(rows: list[dict], key: str, values: list) -> str:
    """Where every point of a value is at the target at the last trial: the question a robustness
    study asks; and where every point was at some trial only, said as such."""
    def every(at) -> list:
        return [v for v in values if all(at(r) for r in rows if r[f"set:{key}"] == v)]
    last, some = every(at_last_trial), every(_at_some_trial)
    numbers = all(is_number(v) for v in values)
    if not last:
        answer = f"At the last trial, at no value of {key} is every point {AT_TARGET} on both joints."
    else:
        answer = f"At the last trial, every point is {AT_TARGET} on both joints for {key} {_where(last)}"
        answer += f": smallest {min(last):g}, largest {max(last):g}." if numbers and len(last) > 1 else "."
    earlier = [v for v in some if v not in last]
    if earlier:
        answer += (f" For {key} {_where(earlier)}, each joint of every point was {AT_TARGET} at some trial, "
                   f"but not every point still is at the last trial.")
    return answer


def _where(chosen: list) -> str:
    if all(is_number(v) for v in chosen):
        return f"in {{{', '.join(f'{v:g}' for v in chosen)}}}"
    return f"= {', '.join(map(str, chosen))}"


def at_last_trial(row: dict) -> bool:
    return row["improvement_j1"] >= TARGET_IMPROVEMENT and row["improvement_j2"] >= TARGET_IMPROVEMENT


def _at_some_trial(row: dict) -> bool:
    return row["trials_to_100x"] is not None


def key_values(rows: list[dict], key: str) -> list:
    """The key's values: numbers in order, anything else (lists) in the study's order."""
    found = list(dict.fromkeys(row[f"set:{key}"] for row in rows if f"set:{key}" in row))
    return sorted(found) if all(is_number(v) for v in found) else found


def label(value) -> str:
    return f"{value:g}" if is_number(value) else str(value)


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _file(key: str) -> str:
    return key.replace(".", "_")


def _overrides(row: dict) -> str:
    return ", ".join(f"{k[4:]}={v}" for k, v in row.items() if k.startswith("set:"))
