"""Where a study's chunks of points run: on this machine's cores (a process pool), or as Ray
tasks on an existing Ray cluster. Both yield each chunk's rows as it finishes, in any order.

A task carries the configuration as read here (its mapping, the files it extends merged in)
and each point's overrides, not a built Experiment (its trajectory holds closures, which do
not pickle): a node needs scara-hil installed, not the configuration's files.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from ..config import ConfigError, load_experiment
from ..config.yaml_reader import ReadConfiguration
from .evaluate import run_chunk

Chunk = list[tuple[str, dict]]          # (point id, overrides)


def run_points(config: ReadConfiguration, chunk: Chunk, rig: str | None) -> list[dict]:
    """One task: build each point's experiment (a bad value fails that point) and run them."""
    built = []
    for point, overrides in chunk:
        try:
            built.append((point, overrides, load_experiment(config, overrides, figure_runs=False)))
        except ConfigError as exc:
            values = ", ".join(f"{key} = {value}" for key, value in overrides.items())
            built.append((point, overrides, f"ConfigError at {values}: {exc}"))
    return run_chunk(built, rig)


def chunks(points: Chunk, size: int) -> list[Chunk]:
    return [points[i:i + size] for i in range(0, len(points), size)]


def local(config: ReadConfiguration, work: list[Chunk], rig: str | None, workers: int | None = None) -> Iterator[list[dict]]:
    """On this machine's cores: one process per core, forked after the compiled kernels were
    loaded here, so that no worker compiles or loads them again."""
    workers = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
        pending = {pool.submit(run_points, config, chunk, rig) for chunk in work}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()


@contextlib.contextmanager
def ray_cluster(address: str) -> Iterator[int]:
    """Connected to the Ray cluster at `address` ("auto": the one this machine belongs to) for
    the block, once: its CPUs (how many points run at a time there)."""
    try:
        import ray
    except ModuleNotFoundError:
        raise SystemExit("scara-hil sweep --ray needs Ray: pip install 'scara-hil[study]'") from None
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    ray.init(address=address, log_to_driver=False, logging_level="warning")
    try:
        yield int(ray.cluster_resources().get("CPU", 1))
    finally:
        ray.shutdown()
        for sig, handler in handlers.items():       # ray.init's own are left behind by shutdown
            signal.signal(sig, handler)


def on_ray(config: ReadConfiguration, work: list[Chunk], rig: str | None) -> Iterator[list[dict]]:
    """As Ray tasks on the cluster connected to (inside ray_cluster)."""
    import ray
    task = ray.remote(num_cpus=1, max_retries=2)(run_points)
    shared = ray.put(config)            # sent to the cluster once, not with every task
    pending = [task.remote(shared, chunk, rig) for chunk in work]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])
