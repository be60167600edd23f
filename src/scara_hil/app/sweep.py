"""`scara-hil sweep`: a study over configuration keys, each point a full simulation of the
configured controller against PD; resumable, on all local cores or on a Ray cluster."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..analysis.drawing import Drawing, lent
from ..config import ConfigError, config_files, load_experiment
from ..config.bundled import bundled_config
from ..config.yaml_reader import load_yaml, read_configuration
from ..errors import UsageError
from ..study import executors, grid, report
from ..study.store import Results
from .output import study_folder

STUDY = "study.json"


@dataclass
class SweepResult:
    folder: Path
    points: int            # in the study
    run: int               # run this time (the rest were finished before)
    failed: int
    seconds: float
    workers: int
    where: str             # "local" or the Ray address
    tables: list[Path]
    report: Path

    @property
    def points_per_s(self) -> float:
        return self.run / self.seconds if self.seconds > 0 else float("nan")


def study_points(config: Path, grid_args: list[str], sample_args: list[str], samples: int, seed: int) -> list[dict]:
    """The study's points from the command line (GridError or ConfigError on bad input)."""
    base = load_yaml(config)
    values = {}
    for text in grid_args:
        key, spec = grid.parse_assignment(text)
        values[key] = grid.grid_values(key, spec, _configured(base, key))
    ranges = {}
    for text in sample_args:
        key, spec = grid.parse_assignment(text)
        ranges[key] = grid.sample_range(key, spec)
    if ranges and samples < 1:
        raise grid.GridError("--sample needs --samples N (N ≥ 1 draws)")
    points = grid.points(values, ranges, samples, seed)
    _check_keys(config, points[0])
    return points


def _check_keys(config: Path, point: dict) -> None:
    """A misspelt key, or a configuration refused whatever the point, is refused now; a value
    the configuration refuses is that point's failed row (the study goes on), as documented."""
    try:
        load_experiment(config, point, figure_runs=False)
    except ConfigError as exc:
        if "unknown key" in str(exc):
            raise
        load_experiment(config, figure_runs=False)      # refused without the point too: that is the error


def sweep(config: Path, points: list[dict], out: Path, *, rig: str | None = None, ray: str | None = None,
          workers: int | None = None, chunk: int | None = None, retry_failed: bool = False,
          progress: bool = True, drawing: Drawing | None = None) -> SweepResult:
    """Run the points not finished in `out` yet (retry_failed: nor failed), then write the table
    and the report (its figures in `drawing`'s workers: started early, they have imported
    matplotlib by then)."""
    results = Results(out)
    context = _study_context(config, rig)
    ids = [grid.point_id({"context": context, **p}) for p in points]
    todo = [(pid, p) for pid, p in zip(ids, points) if not results.done(pid, retry_failed)]
    (results.folder / STUDY).write_text(json.dumps({"config": str(config), "rig": rig, "points": points,
                                                    "context": context}, indent=1))
    where = ray or "local"
    with contextlib.ExitStack() as stack:
        if ray:
            workers = stack.enter_context(executors.ray_cluster(ray))
        workers = workers or _cpu_count()
        work = executors.chunks(todo, chunk or _chunk_size(len(todo), workers))
        read = read_configuration(config)
        run = executors.on_ray(read, work, rig) if ray else executors.local(read, work, rig, workers)
        bar = tqdm(total=len(todo), desc=f"sweep ({where}, {workers} workers)", unit="point",
                   disable=not progress, smoothing=0.1)
        started = time.perf_counter()
        failed = 0
        for rows in run:
            results.add(rows)
            failed += sum(row["status"] != "ok" for row in rows)
            bar.update(len(rows))
            bar.set_postfix(failed=failed)
        seconds = time.perf_counter() - started
        bar.close()
    rows = results.table(ids)
    with lent(drawing) as figures:
        written = report.write(results.folder, rows, list(points[0]), rig, figures)   # figures drawn meanwhile
        tables = results.write_table(rows)
        figures.draw()
    return SweepResult(results.folder, len(points), len(todo), failed, seconds, workers, where, tables, written)


def _configured(base, key: str):
    node = base._data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _study_context(config: Path, rig: str | None) -> str:
    """What besides its overrides makes a point's result: the configuration's files, the rig
    model. A resumed sweep skips a point only if these are the same."""
    digest = hashlib.sha1()
    for path in config_files(config):
        digest.update(path.read_bytes())
    digest.update(str(rig).encode())
    return digest.hexdigest()[:12]


def _chunk_size(points: int, workers: int) -> int:
    """About 4 chunks per worker (balance), at most 25 points each (a killed sweep loses at most
    a chunk per worker), at least 1."""
    return max(1, min(25, points // (4 * max(1, workers))))


def _cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _trials_grid(args) -> list[str]:
    """--trials N: the key `trials` at N for every point, as the other commands take it."""
    if args.trials is None:
        return []
    if args.trials < 1:
        raise UsageError(f"--trials must be at least 1, got {args.trials}")
    if any(g.partition("=")[0].strip() == "trials" for g in args.grid):
        raise UsageError("--trials and --grid trials=...: give one")
    return [f"trials={args.trials}"]


def command(args, drawing: Drawing) -> int:
    """`scara-hil sweep`."""
    config = args.config if args.config.is_file() else bundled_config(str(args.config)) or args.config
    points = study_points(config, args.grid + _trials_grid(args), args.sample, args.samples, args.seed)
    out = study_folder(args.out or Path("logs/sweep"))
    result = sweep(config, points, out, rig=args.rig_model, ray=args.ray, workers=args.workers, chunk=args.chunk,
                   retry_failed=args.retry_failed, progress=not args.no_progress, drawing=drawing)
    skipped = result.points - result.run
    pace = (f"on {result.where} with {result.workers} workers in {result.seconds:.1f} s "
            f"({result.points_per_s:.1f} points/s)" if result.run else "nothing left to run")
    print(f"sweep: {result.points} points ({skipped} finished before, {result.run} run, {result.failed} failed) "
          f"{pace} -> {', '.join(str(p) for p in result.tables)}, {result.report}")
    return 0
