"""Where a command writes: never over an earlier result unless asked, never into a folder of
someone else's files, and an overwritten folder holds only the new result. A lab run is not to
be lost to a second command pointed at the same folder, nor a plot of it left beside the next."""
from __future__ import annotations

import shutil
from pathlib import Path

from ..analysis.summary import TRIAL_ROWS
from ..log import LogError

# What marks a folder as holding a run or a report.
RUN_MARKS = ("summary.json", TRIAL_ROWS, "report.md", "trial_*.mcap", "trial_*.mcap.part", "approach.mcap")
# Every kind of file scara-hil writes into a folder of its own (runs, reports, studies, CSV
# exports, the configuration copied beside a run): what --overwrite clears.
WRITTEN = ("*.mcap", "*.mcap.part", "*.json", "*.jsonl", "*.png", "*.md", "*.csv", "*.parquet", "*.yaml",
           "*.log")
# What --overwrite takes for an earlier result of ours: a run's marks, or what each other output
# writes first (experiment's report, compare's table, a CSV export's units, two runs compared).
# A file's name alone does not make it ours: a folder of the user's own YAML files is no result.
RESULT_MARKS = (*RUN_MARKS, "compare.json", "units.csv", "compare_rms_by_trial.png")


def held_by(folder: Path, marks: tuple[str, ...] = RUN_MARKS) -> list[str]:
    """The files in `folder` that belong to an earlier run (empty: nothing to lose)."""
    return sorted({p.name for mark in marks for p in folder.glob(mark)}) if folder.is_dir() else []


def _a_result(folder: Path) -> bool:
    """An earlier result of ours: its marks, or only folders that are (compare's, stopped before
    its table)."""
    if held_by(folder, RESULT_MARKS):
        return True
    entries = [folder / name for name in _entries(folder)]
    return bool(entries) and all(p.is_dir() and _a_result(p) for p in entries)


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) if folder.is_dir() else []


def foreign(folder: Path) -> list[str]:
    """What in `folder` scara-hil did not write (hidden files aside): a folder holding such files
    is somebody else's, and no command of ours writes into it."""
    return [name for name in _entries(folder) if not _ours(folder / name)]


def _ours(path: Path) -> bool:
    if path.is_dir():
        return all(_ours(p) for p in path.iterdir() if not p.name.startswith("."))
    return any(path.match(pattern) for pattern in WRITTEN)


def _listed(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def clear(folder: Path) -> None:
    """Remove an earlier result's files (and its report folders): the folder then holds only what
    the next command writes."""
    for path in folder.iterdir():
        if path.name.startswith("."):
            continue
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


def output_folder(chosen: Path | None, default: Path, overwrite: bool) -> Path:
    """The folder to write into, checked (and, with `overwrite`, cleared) before anything runs.
    A chosen folder that holds an earlier result is refused unless `overwrite`; the default
    folder, when taken, is replaced by the next free DEFAULT-2, DEFAULT-3, … beside it. A folder
    of files scara-hil did not write, or one that cannot be written, is refused."""
    folder = Path(chosen) if chosen is not None else Path(default)
    if chosen is None and not overwrite:
        n = 2
        while _entries(folder):
            folder, n = Path(f"{default}-{n}"), n + 1
    others = foreign(folder)
    if others:
        raise LogError(f"{folder} holds files scara-hil did not write ({_listed(others)}); give an empty or "
                       f"new folder")
    held = _entries(folder)
    if held and not overwrite:
        what = "a run" if held_by(folder) else "an earlier result"
        raise LogError(f"{folder} already holds {what} ({_listed(held)}); give another folder, or --overwrite "
                       f"to replace it")
    if held and not _a_result(folder):
        raise LogError(f"{folder} holds files that are not a scara-hil result ({_listed(held)}); --overwrite "
                       f"replaces only a folder scara-hil wrote: give an empty or new folder")
    missing = next((p for p in reversed([folder, *folder.parents]) if not p.exists()), None)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
        if held:
            clear(folder)
    except OSError as exc:
        raise LogError(f"cannot write in {folder}: {exc.strerror or exc}") from None
    finally:
        if missing is not None and missing.is_dir():     # made only to probe: a refused run leaves nothing
            shutil.rmtree(missing)
    return folder


def output_file(path: Path, overwrite: bool) -> Path:
    """A file to write, checked before anything runs: an existing file is kept unless
    `overwrite`, and its folder (made if missing, as an output folder is) must take files."""
    path = Path(path)
    if path.is_dir():
        raise LogError(f"{path} is a folder; give a file name")
    if path.exists() and not overwrite:
        raise LogError(f"{path} exists; give another name, or --overwrite to replace it")
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise LogError(f"cannot write in {folder}: {exc.strerror or exc}") from None
    return path


def study_folder(folder: Path) -> Path:
    """A study's folder: a rerun into it resumes the study, so only a run or files scara-hil did
    not write there are refused (the study would be mixed into them)."""
    folder = Path(folder)
    run = held_by(folder, tuple(mark for mark in RUN_MARKS if mark != "report.md"))     # a study has a report too
    if run:
        raise LogError(f"{folder} holds a run ({_listed(run)}), not a study; give the study its own --out")
    others = foreign(folder)
    if others:
        raise LogError(f"{folder} holds files scara-hil did not write ({_listed(others)}); give an empty or "
                       f"new folder")
    return folder
