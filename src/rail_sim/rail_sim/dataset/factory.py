"""Generate a dataset: resumable, seeded, parallel on local cores or on a Dask cluster.

Work is split by shard: each task simulates the runs of one shard and returns them; the parent
writes the shard and updates the manifest. Every run is seeded by its :class:`RunSpec`, so the
result does not depend on the number of workers, the scheduler, or interruptions.
"""
from __future__ import annotations

import importlib
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm.auto import tqdm

from rail_sim.dataset.store import DatasetWriter, RunData
from rail_sim.dataset.sweep import RunSpec, SweepConfig, expand, subset

DEFAULT_RUNNER = 'rail_sim.dataset.runner:simulate_run'

Runner = Callable[[RunSpec], RunData]


@dataclass(frozen=True)
class GenerationReport:
    """What :func:`generate` did."""

    root: Path
    n_runs: int
    n_shards: int
    shards_written: int
    shards_skipped: int


def _resolve(runner: str) -> Runner:
    module, _, name = runner.partition(':')
    return getattr(importlib.import_module(module), name)


def simulate_shard(runner: str, specs: Sequence[dict[str, Any]]) -> list[tuple[dict, RunData]]:
    """Simulate the runs of one shard (executed in a worker process or on a Dask worker).

    BLAS runs on one thread here, as on a Dask worker: its sums round differently with another
    thread count, and a dataset must not depend on where its shards ran (parallelism is across runs).
    """
    from threadpoolctl import threadpool_limits

    fn = _resolve(runner)
    out = []
    with threadpool_limits(limits=1, user_api="blas"):
        for d in specs:
            spec = RunSpec.from_dict(d)
            out.append((d, fn(spec)))
    return out


def plan(sweep: SweepConfig, *, limit: int | None = None,
         fraction: float | None = None) -> list[RunSpec]:
    """The runs a generation will make (the sweep, or its seeded subset)."""
    return subset(expand(sweep), limit=limit, fraction=fraction, seed=sweep.seed)


def generate(sweep: SweepConfig, out: str | Path, *, limit: int | None = None,
             fraction: float | None = None, shard_size: int = 16, workers: int | None = None,
             scheduler: str | None = None, runner: str = DEFAULT_RUNNER,
             progress: bool = True, max_shards: int | None = None) -> GenerationReport:
    """Generate (or resume) the dataset of ``sweep`` into ``out``.

    Parameters
    ----------
    sweep : SweepConfig
    out : path
        Dataset directory. An existing directory of the same plan is resumed.
    limit, fraction : optional
        Generate a seeded subset (see :func:`rail_sim.dataset.sweep.subset`).
    shard_size : int
        Runs per shard file.
    workers : int, optional
        Local worker processes (default: the number of usable cores). ``1`` runs in-process.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); the same shard tasks
        run there instead of on local processes.
    runner : str
        ``module:function`` simulating one run; the default runs rail_sim's coupled model.
    max_shards : int, optional
        Stop after writing this many shards (for incremental generation).
    """
    runs = plan(sweep, limit=limit, fraction=fraction)
    writer = DatasetWriter(out, sweep.to_dict(), sweep.config_hash(), runs, shard_size)
    pending = writer.pending_shards()
    skipped = writer.n_shards - len(pending)
    if max_shards is not None:
        pending = pending[:max_shards]
    bar = tqdm(total=len(pending), unit='shard', disable=not progress,
               desc=f'dataset {Path(out).name}', initial=0)
    payload = {k: [r.to_dict() for r in writer.shard_runs(k)] for k in pending}

    def commit(k: int, result: list[tuple[dict, RunData]]) -> None:
        writer.commit_shard(k, [(RunSpec.from_dict(d), data) for d, data in result])
        bar.update(1)

    written = 0
    if scheduler:
        from distributed import Client, as_completed as dask_completed
        with Client(scheduler) as client:
            futures = {client.submit(simulate_shard, runner, payload[k], pure=False,
                                     key=f'shard-{k}-{writer.manifest["config_hash"][:8]}'): k
                       for k in pending}
            for fut in dask_completed(futures):
                commit(futures[fut], fut.result())
                written += 1
    else:
        n = workers or len(os.sched_getaffinity(0))
        if n <= 1 or len(pending) <= 1:
            for k in pending:
                commit(k, simulate_shard(runner, payload[k]))
                written += 1
        else:
            with ProcessPoolExecutor(max_workers=n) as pool:
                futures = {pool.submit(simulate_shard, runner, payload[k]): k for k in pending}
                for fut in as_completed(futures):
                    commit(futures[fut], fut.result())
                    written += 1
    bar.close()
    return GenerationReport(root=Path(out), n_runs=len(runs), n_shards=writer.n_shards,
                            shards_written=written, shards_skipped=skipped)
