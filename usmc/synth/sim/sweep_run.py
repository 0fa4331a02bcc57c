"""Running a sweep: chunks of runs on a Dask cluster (or in process), appended to runs.csv.

A local cluster is started in process by default; ``scheduler`` submits to an existing one
through the same code path.  Each finished chunk is appended to ``runs.csv`` so an interrupted
sweep resumes and skips finished runs; at the end the folder gets its summary
(:mod:`usmc.synth.sim.sweep_summary`).
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Any, Callable

from usmc.errors import InputError
from usmc.synth.sim.sweep import CHUNK_RUNS, SweepSpec, columns, csv_lines, plan, read_runs, run_chunk, validate
from usmc.synth.sim.sweep_summary import nominal_metric_names, write_results
from usmc.writing import append_file, write_file

#: Sweeps of at most this many runs (to do) run in this process unless workers or a scheduler
#: are given: starting a local cluster and building the loop on each worker costs seconds
#: (bench/sweep.py: 1,000 runs of 2 s took 3.9 s in process, 13.0 s on 2 local workers).
IN_PROCESS_RUNS = 1000


def _client(workers: int | None, scheduler: str | None):
    """A Dask client: an existing scheduler, or a LocalCluster of worker processes."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    n = workers or os.cpu_count() or 1
    # Worker logs below CRITICAL are silenced: a task's error reaches the client through its
    # future, and the heartbeats cut by the cluster's own shutdown are not news.
    cluster = LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.CRITICAL
    )
    return Client(cluster), cluster


def execute(
    spec: SweepSpec,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    chunk_runs: int | None = None,
    progress: bool = False,
    on_chunk: Callable[[int], None] | None = None,
) -> dict:
    """Run a sweep into the folder ``out`` and return its summary (see module docstring).

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: the number of cores, or this process
        for at most :data:`IN_PROCESS_RUNS` runs); 0 runs in this process without Dask.
    scheduler : str, optional
        Address of an existing Dask scheduler (then ``workers`` is ignored).
    resume : bool
        Keep the runs already in ``out/runs.csv`` and do the others.
    chunk_runs : int, optional
        Runs per task (default: up to 200, at least two tasks per worker).
    on_chunk : callable, optional
        Called with the number of chunks written after each (progress hooks, tests).
    """
    from usmc.synth.design.loader import load_design

    design = load_design(spec.design).with_plant_parameters(dict(spec.parameters))
    design.require_regular_mass_matrices()
    validate(spec, design)  # before the synthesis and any file
    if spec.gains is None:
        from dataclasses import replace

        from usmc.synth.pipeline import synthesize

        # One synthesis for the whole sweep, on the client: every worker runs these gains.
        syn = synthesize(design, strict=False)
        spec = replace(spec, gains={"Lambda": syn.Lambda.tolist(), "Kd": syn.Kd.tolist()})
    runs = plan(spec, design)
    folder = Path(out)
    path = folder / "runs.csv"
    done: set[int] = set()
    if path.exists():
        if not resume:
            raise InputError(f"{path}: exists (expected a new folder, or resume)")
        append_file(path, "")  # a row torn by an interrupted run is cut before the rows are read
        header, old = read_runs(path)
        done = {int(r["run"]) for r in old}
        cols = header
    else:
        cols = columns(spec, nominal_metric_names(spec))
        folder.mkdir(parents=True, exist_ok=True)
        write_file(path, csv_lines(cols, [dict(zip(cols, cols))]))
    todo = [r for r in runs if r["run"] not in done]
    if workers is None and not scheduler and len(todo) <= IN_PROCESS_RUNS:
        workers = 0  # a small sweep: starting a cluster would cost more than the runs
    n_workers = 1 if workers == 0 else (workers or os.cpu_count() or 1)
    size = chunk_runs or _chunk_size(len(todo), n_workers)
    chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
    computed = 0
    with _Progress(len(runs), len(done), progress) as bar:
        for n_written, rows in enumerate(_results(spec, chunks, workers, scheduler), start=1):
            append_file(path, csv_lines(cols, rows))
            computed += len(rows)
            bar.advance(len(rows))
            if on_chunk is not None:
                on_chunk(n_written)
    summary = write_results(spec, design, folder, cols)
    where = "in process" if workers == 0 and not scheduler else (scheduler or f"local cluster of {n_workers}")
    execution = {"runs_kept": len(done), "runs_computed": computed, "chunks": len(chunks), "where": where}
    return {**summary, "execution": execution}


def _chunk_size(n: int, n_workers: int) -> int:
    """Runs per task: up to CHUNK_RUNS, at least two tasks per worker, whole compiled batches."""
    from usmc.synth.sim.compiled import BATCH

    size = max(1, min(CHUNK_RUNS, math.ceil(n / (2 * n_workers))))
    return size if size <= BATCH else BATCH * math.ceil(size / BATCH)


def _results(spec: SweepSpec, chunks: list, workers: int | None, scheduler: str | None):
    """Rows of each chunk as it finishes (in this process if workers == 0, else on Dask)."""
    if not chunks:
        return
    if workers == 0 and not scheduler:
        for c in chunks:
            yield run_chunk(spec, c)
        return
    from distributed import as_completed

    client, cluster = _client(workers, scheduler)
    try:
        futures = [client.submit(run_chunk, spec, c, pure=False) for c in chunks]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class _Progress:
    """A rich progress bar on stderr (runs done / total, ETA), or nothing."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled = total, done, enabled
        self.bar: Any = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("runs, ETA"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
            )
            self.bar.__enter__()
            self.task = self.bar.add_task("sweep", total=self.total, completed=self.done)
        return self

    def advance(self, n: int) -> None:
        if self.bar is not None:
            self.bar.advance(self.task, n)

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False
