"""Where a command writes: never over an earlier run unless asked. A lab run is not to be lost
to a second command pointed at the same folder."""
from __future__ import annotations

import shutil
from pathlib import Path

from ..analysis.summary import TRIAL_ROWS
from ..log import LogError

# What marks a folder as holding a run or a report.
RUN_MARKS = ("summary.json", TRIAL_ROWS, "report.md", "trial_*.mcap", "trial_*.mcap.part", "approach.mcap")


def held_by(folder: Path) -> list[str]:
    """The files in `folder` that belong to an earlier run (empty: nothing to lose)."""
    return sorted({p.name for mark in RUN_MARKS for p in folder.glob(mark)}) if folder.is_dir() else []


def output_folder(chosen: Path | None, default: Path, overwrite: bool) -> Path:
    """The folder to write into, checked before anything runs. A chosen folder that holds a run is
    refused unless `overwrite`; the default folder, when taken, is replaced by the next free
    DEFAULT-2, DEFAULT-3, … beside it. A folder that cannot be written is refused too."""
    folder = Path(chosen) if chosen is not None else Path(default)
    if chosen is None and not overwrite:
        n = 2
        while held_by(folder):
            folder, n = Path(f"{default}-{n}"), n + 1
    held = held_by(folder)
    if held and not overwrite:
        shown = ", ".join(held[:3]) + (f" and {len(held) - 3} more" if len(held) > 3 else "")
        raise LogError(f"{folder} already holds a run ({shown}); give another --out, or --overwrite to replace it")
    missing = next((p for p in reversed([folder, *folder.parents]) if not p.exists()), None)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise LogError(f"cannot write in {folder}: {exc.strerror or exc}") from None
    finally:
        if missing is not None and missing.is_dir():     # made only to probe: a refused run leaves nothing
            shutil.rmtree(missing)
    return folder
