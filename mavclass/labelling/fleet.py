"""Batch labelling of logs: one row per log and vehicle, one timeline row per window.

The unit of work is :func:`mavclass.labelling.one_log.label_file` (one log, never
raises); here it runs over many files in-process, in a process pool
(``jobs``) or on a Dask cluster (``dask``), and the rows become the report
(:mod:`mavclass.labelling.report`).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from functools import partial

import pandas as pd

from mavclass.labelling.one_log import (  # re-exported: the per-file work and its settings
    _CLASSIFIERS,
    CHUNK,
    DEFAULT_GAMMA,
    DEFAULT_HOP,
    LOG_SUFFIXES,
    LogResult,
    _classifier,
    _describe,
    error_row,
    find_logs,
    label_file,
    share_names,
    summarise_track,
)
from mavclass.labelling.report import (  # re-exported
    LabelReport,
    format_table,
    plot_report,
    report_records,
)
from mavclass.verdicts.verdict import DEFAULT_CONFIG, VerdictConfig

IN_FLIGHT_PER_WORKER = 2  # files handed to the pool per worker at a time


class LabelInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`label_logs`: ``report`` holds every log labelled before it (the caller writes
    them, then exits 130), ``total`` how many logs there were."""

    def __init__(self, report: LabelReport, total: int) -> None:
        super().__init__()
        self.report, self.total = report, total


def _init_worker(threads: int) -> None:
    """Process-pool initialiser: one torch thread per worker so N workers use N cores; Ctrl-C is the
    parent's to handle (it keeps what is done), so a worker ignores it."""
    import signal

    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except (ValueError, OSError):
        pass
    try:
        import torch

        torch.set_num_threads(threads)
    except Exception:  # noqa: BLE001
        pass


# --- many files --------------------------------------------------------------------------------


def label_logs(paths: Iterable[str | os.PathLike], model: str | None = None, jobs: int = 1,
               dask: str | None = None, window: float | None = None, hop: float | None = None,
               keep_path: bool = False, progress: bool | None = False,
               config: VerdictConfig = DEFAULT_CONFIG) -> LabelReport:
    """Label many logs locally (``jobs`` processes) or on a Dask cluster (``dask`` address)."""
    files = [str(p) for p in find_logs(paths)]
    work = partial(label_file, model=model, window=window, hop=hop, keep_path=keep_path, config=config)
    done: list[LogResult | None] = [None] * len(files)  # filled as logs finish: kept on Ctrl-C
    try:
        if dask:
            done[:] = _run_dask(dask, work, files)
        elif jobs != 1 and len(files) > 1:
            _run_pool(work, files, jobs, progress, model, done)
        else:
            for i, f in enumerate(_progress(files, progress)):
                done[i] = work(f)
    except KeyboardInterrupt:
        results = [r for r in done if r is not None]
        raise LabelInterrupted(_report(results, _class_names(model, results)), len(files)) from None
    results = [r for r in done if r is not None]
    class_names = _class_names(model, results)
    return _report(results, class_names)


def _progress(files: list[str], enabled: bool | None) -> Iterable[str]:
    if enabled is False:
        return files
    from tqdm import tqdm

    return tqdm(files, unit="log", disable=None if enabled is None else not enabled, leave=False)


def _run_pool(work: Callable, files: list[str], jobs: int, progress: bool | None,
              model: str | None = None, done: list | None = None) -> list[LogResult]:
    """``work`` over ``files`` in ``jobs`` processes, results in file order (also put in ``done`` as they
    come, so that a Ctrl-C keeps them: the queued files are cancelled, the running ones finish).

    A worker that dies (out of memory, a crash in a native library) costs its
    file an error row, not the whole run.
    """
    import multiprocessing as mp
    import sys
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    n = jobs if jobs > 0 else (os.cpu_count() or 1)
    n = min(n, len(files))
    # fork is cheapest: the workers inherit the loaded model and imported libraries. It is safe
    # while torch has never run with more than one thread here (no OpenMP pool to inherit);
    # otherwise start clean workers from a forkserver.
    methods = mp.get_all_start_methods()
    single = "torch" not in sys.modules or sys.modules["torch"].get_num_threads() == 1
    if single and "fork" in methods:
        method = "fork"
        try:
            _classifier(model)  # sets one torch thread; children inherit the loaded model
            from mavclass.telemetry import tlog, windows  # noqa: F401 - imported once, inherited
        except Exception:  # noqa: BLE001 - each worker will report the failure on its rows
            pass
    else:
        method = "forkserver" if "forkserver" in methods else "spawn"
    results: list[LogResult | None] = done if done is not None else [None] * len(files)
    bar = None
    if progress is not False:
        from tqdm import tqdm

        bar = tqdm(total=len(files), unit="log", disable=None if progress is None else not progress, leave=False)
    queue = iter(enumerate(files))
    running: dict = {}
    with ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context(method),
                             initializer=_init_worker, initargs=(1,)) as pool:

        def top_up() -> None:
            # a few files per worker in flight, not all of them: what a Ctrl-C leaves to finish is
            # bounded (queued work handed to a pool's workers is not reliably cancelled)
            for i, f in itertools.islice(queue, max(IN_FLIGHT_PER_WORKER * n - len(running), 0)):
                try:
                    running[pool.submit(work, f)] = i
                except BrokenProcessPool as exc:  # a worker died: the files left get its error row
                    for j, g in itertools.chain([(i, f)], queue):
                        results[j] = LogResult([error_row(g, f"worker failed: {_describe(exc)}")])
                    return

        try:
            top_up()
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    i = running.pop(fut)
                    try:
                        results[i] = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a dead worker: report the file, keep going
                        results[i] = LogResult([error_row(files[i], f"worker failed: {_describe(exc)}")])
                    if bar is not None:
                        bar.update(1)
                top_up()
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            if bar is not None:
                bar.close()
    return [r for r in results if r is not None]


def _run_dask(address: str, work: Callable, files: list[str]) -> list[LogResult]:
    """The same unit of work on a Dask distributed cluster; results come back in file order."""
    from dask.distributed import Client

    with Client(address, timeout="20s", set_as_default=False) as client:
        futures = client.map(work, files, pure=False)
        return client.gather(futures)


def _class_names(model: str | None, results: list[LogResult]) -> list[str]:
    for r in results:
        for row in r.rows:
            names = [k[len("p_"):] for k in row if k.startswith("p_")]
            if names:
                return names
    try:
        return list(_classifier(model).class_names)
    except Exception:  # noqa: BLE001
        return []


def _report(results: list[LogResult], class_names: list[str]) -> LabelReport:
    rows = [row for r in results for row in r.rows]
    columns = ["file", "system_id", "component_id", "declared", "label", "confidence",
               *[f"p_{c}" for c in class_names], "windows", "informative", "evidence", "manoeuvring",
               *[f"share_{c}" for c in share_names(class_names)], "mismatch", "reason", "phases",
               "roll_trim_deg", "roll_trim_se_deg", "heading_spread_deg", "declared_name", "note", "error"]
    df = pd.DataFrame(rows, columns=columns)
    for col in ("system_id", "component_id"):
        df[col] = df[col].astype("Int64")
    tl_cols = ["file", "system_id", "component_id", "window", "t_start", "t_end", "label", "confidence", "informative",
               "motion", "horizontal_spread", *[f"p_{c}" for c in class_names], "north", "east", "down", "reason"]
    timeline = pd.DataFrame([rec for r in results for rec in r.timeline], columns=tl_cols)
    return LabelReport(df, timeline, class_names, [p for r in results for p in r.paths])


__all__ = ["CHUNK", "DEFAULT_GAMMA", "DEFAULT_HOP", "LOG_SUFFIXES", "LabelInterrupted", "LabelReport", "LogResult",
           "_CLASSIFIERS",
           "_classifier", "error_row", "find_logs", "format_table", "label_file", "label_logs", "plot_report",
           "report_records", "share_names", "summarise_track"]
