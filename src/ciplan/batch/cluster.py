"""Running a batch on a Dask cluster: submission, results, restarts, resume, progress."""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ciplan._atomic import atomic_path
from ciplan.batch.goals import GoalSpec, load_goals
from ciplan.batch.index import read_index, write_index
from ciplan.batch.task import DEFAULT_TIME_LIMIT, STATUSES, GoalPlanner, one_line, plan_task
from ciplan.errors import InputError
from ciplan.settings import PlannerSettings


@dataclass
class BatchSummary:
    """What a batch did: counts per status, the index paths and the rows of its goals."""

    out_dir: Path
    index_parquet: Path | None
    index_csv: Path
    total: int
    skipped: int
    counts: dict[str, int]
    wall_time: float
    workers: int
    rows: list[dict]
    interrupted: bool = False

    @property
    def ran(self) -> int:
        return self.total - self.skipped

    @property
    def all_verified(self) -> bool:
        return self.counts.get("verified", 0) == self.total

    def table(self):
        from rich.table import Table

        table = Table(title="batch", caption=f"{self.total} goals, {self.skipped} already done; "
                      f"{self.wall_time:.1f} s on {self.workers} worker(s)")
        table.add_column("status")
        table.add_column("goals", justify="right")
        for status in STATUSES + ("pending",):
            if self.counts.get(status):
                table.add_row(status, str(self.counts[status]))
        return table


def _cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def start_local_cluster(workers: int | None = None, **options):
    """A LocalCluster for batches: ``workers`` processes (default: the cores available) with
    one thread each, on loopback, no dashboard; a task whose worker dies is retried once
    (``allowed-failures`` 1) and each worker holds only the task it runs (saturation 1).

    The scheduler's HTTP server (health checks) listens on a free port: with the default
    8787 a second cluster on the machine would warn "Port 8787 is already in use"."""
    import dask
    from distributed import LocalCluster

    workers = workers or _cpu_count()
    settings = {"distributed.scheduler.allowed-failures": 1,
                "distributed.scheduler.worker-saturation": 1.0,
                "distributed.admin.tick.limit": "30s"}
    with dask.config.set(settings):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                            scheduler_kwargs={"dashboard": False},
                            silence_logs=logging.ERROR, **options)


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    from distributed import Client

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as error:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {error}") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = start_local_cluster(workers)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _pending_row(spec: GoalSpec) -> dict:
    return {**spec.fields(), "status": "pending"}


def _is_done(row: dict | None, out_dir: Path) -> bool:
    if not row or row.get("status") != "verified" or not row.get("plan_path"):
        return False
    return (out_dir / row["plan_path"]).is_file()


def run_batch(goals: str | Path | Sequence[dict] | Sequence[GoalSpec], out_dir: str | Path,
              workers: int | None = None, scheduler: str | None = None,
              time_limit: float | None = DEFAULT_TIME_LIMIT, planner: GoalPlanner | None = None,
              config: PlannerSettings | str | Path | None = None, progress: bool = False,
              console=None) -> BatchSummary:
    """Plan every goal of ``goals`` on a Dask cluster; see the module docstring.

    ``goals``: a goal-list file, a list of row dicts, or GoalSpecs from :func:`load_goals`.
    ``workers``: processes of the LocalCluster (default: the cores available); ignored with
    ``scheduler`` (``tcp://host:port`` of a running cluster). ``time_limit``: seconds per goal
    (None: none). ``planner``: GoalSpec → Plan (default: the pipeline); it must be importable
    or picklable on the workers. ``config``: base settings under the rows' overrides.
    ``progress``: show a Rich progress bar on ``console``.
    """
    if time_limit is not None and not time_limit > 0:
        raise InputError(f"--time-limit must be positive (got {time_limit!r})")
    if scheduler is None and workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1 (got {workers})")
    if not isinstance(goals, (str, Path)) and goals \
            and all(isinstance(goal, GoalSpec) for goal in goals):
        specs = list(goals)
    else:
        specs = load_goals(goals, config)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: is a file, expected a folder")
    (out_dir / "plans").mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    previous = {row["id"]: row for row in read_index(out_dir) if row.get("id")}
    ids = {spec.id for spec in specs}
    rows: dict[str, dict] = {}
    todo: list[GoalSpec] = []
    for spec in specs:
        if _is_done(previous.get(spec.id), out_dir):
            rows[spec.id] = {**previous[spec.id], "row": spec.row}
        else:
            rows[spec.id] = _pending_row(spec)
            todo.append(spec)
    others = [row for key, row in previous.items() if key not in ids]
    skipped = len(specs) - len(todo)

    def all_rows() -> list[dict]:
        return list(rows.values()) + others

    write_index(all_rows(), out_dir)
    n_workers, interrupted = 0, False
    if todo:
        with _client(workers, scheduler) as client:
            n_workers = len(client.scheduler_info().get("workers", {})) or (workers or 0)
            try:
                _execute(client, todo, rows, out_dir, time_limit, planner, all_rows,
                         progress, console, skipped)
            except KeyboardInterrupt:
                interrupted = True
            finally:
                write_index(all_rows(), out_dir)
    parquet_path, csv_path = write_index(all_rows(), out_dir)
    batch_rows = [rows[spec.id] for spec in specs]
    counts: dict[str, int] = {}
    for row in batch_rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    summary = BatchSummary(out_dir=out_dir, index_parquet=parquet_path, index_csv=csv_path,
                           total=len(specs), skipped=skipped, counts=counts,
                           wall_time=time.perf_counter() - started, workers=n_workers,
                           rows=batch_rows, interrupted=interrupted)
    if interrupted:
        raise BatchInterrupted(summary)
    return summary


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during a batch; ``summary`` holds what was done (the index is written)."""

    def __init__(self, summary: BatchSummary):
        super().__init__("batch interrupted")
        self.summary = summary


def _execute(client, todo: list[GoalSpec], rows: dict[str, dict], out_dir: Path,
             time_limit: float | None, planner: GoalPlanner | None, all_rows, progress: bool,
             console, skipped: int) -> None:
    """Submit the goals, at most one per worker thread in flight, and record each result.

    Keeping no more tasks in flight than the cluster has threads means that no worker holds
    queued goals: a worker that dies takes only the goal it was running with it (Dask would
    otherwise charge its death to every goal assigned to it, see ``allowed-failures``).
    """
    from collections import deque

    from distributed import as_completed

    token = f"{os.getpid()}-{time.time_ns()}"
    queue = deque(todo)
    futures: dict[str, tuple[Any, GoalSpec]] = {}
    pending = as_completed()
    bar = _progress_bar(progress, console)
    failed = done = unsaved = 0
    last_written = last_polled = 0.0
    running, slots = 0, _threads(client, 1)
    with bar:
        task = bar.add_task("planning", total=len(todo), failed=0, running=0)
        while queue or futures:
            while queue and len(futures) < slots:
                spec = queue.popleft()
                future = client.submit(plan_task, spec, time_limit, planner,
                                       key=f"ciplan-plan-{spec.id}-{token}", pure=False)
                futures[future.key] = (future, spec)
                pending.add(future)
            batch = pending.next_batch(block=False) if pending.has_ready() else []
            for future in batch:
                _, spec = futures.pop(future.key)
                record = _collect(future, spec)
                future.release()  # before any restart, or Dask would recompute the lost result
                if record.pop("restart_worker", False) and record.get("worker"):
                    _restart_worker(client, record, future.key)
                path = out_dir / "plans" / f"{spec.id}.npz"
                data = record.pop("plan_bytes", None)
                if data is not None:
                    with atomic_path(path) as tmp:
                        tmp.write_bytes(data)
                    record["plan_path"] = str(path.relative_to(out_dir))
                elif path.exists():
                    path.unlink()  # a plan of an earlier attempt would contradict this row
                rows[spec.id] = {**spec.fields(), **record}
                done += 1
                failed += record["status"] != "verified"
            unsaved += len(batch)
            now = time.monotonic()
            if unsaved and now - last_written > 0.5:
                write_index(all_rows(), out_dir)
                last_written, unsaved = now, 0
            if now - last_polled > 1.0:
                running = _running(client, futures)
                slots = _threads(client, slots)
                last_polled = now
            bar.update(task, completed=done, failed=failed, running=running)
            if not batch:
                time.sleep(0.05)
        bar.update(task, completed=done, failed=failed, running=0)


def _threads(client, default: int) -> int:
    """Worker threads of the cluster now (``default`` while no worker is connected)."""
    try:
        return sum(client.nthreads().values()) or default
    except Exception:  # noqa: BLE001 - keep the previous figure
        return default


def _collect(future, spec: GoalSpec) -> dict:
    from distributed import KilledWorker

    try:
        record = future.result()
    except KilledWorker as error:
        return {"id": spec.id, "status": "error",
                "reason": f"the worker process died while planning this goal, twice "
                          f"(retried once): {one_line(error)}"}
    except Exception as error:  # noqa: BLE001 - cancelled, lost, unpicklable...
        return {"id": spec.id, "status": "error", "reason": one_line(error)}
    return record


def _restart_worker(client, record: dict, key: str, release_wait: float = 10.0) -> None:
    """Replace the worker process of a timed-out goal (its solve runs on in that process).

    The release of the goal's result travels on the client's batched stream, the restart on
    a call of its own, so the scheduler can see the restart first; it would then find the
    result lost with a client still wanting it and plan the goal again. The restart waits
    (at most ``release_wait`` s) until no worker holds the result.
    """
    deadline = time.monotonic() + release_wait
    while time.monotonic() < deadline:
        try:
            if not any(key in keys for keys in client.has_what().values()):
                break
        except Exception:  # noqa: BLE001 - the restart below reports a broken cluster
            break
        time.sleep(0.05)
    try:
        outcome = client.restart_workers([record["worker"]], raise_for_error=False)
        if outcome and any(value != "OK" for value in outcome.values()):
            record["reason"] += f" (worker restart: {next(iter(outcome.values()))})"
    except Exception as error:  # noqa: BLE001 - reported, the batch goes on
        record["reason"] += f" (the worker could not be restarted: {one_line(error)})"


def _running(client, futures: dict) -> int:
    try:
        processing = client.processing()
    except Exception:  # noqa: BLE001 - only for the progress bar
        return 0
    return sum(1 for keys in processing.values() for key in keys if key in futures)


def _progress_bar(enabled: bool, console):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task) -> Text:
            if not task.elapsed or not task.completed:
                return Text("--/min")
            return Text(f"{task.completed / task.elapsed * 60:.1f}/min")

    return Progress(TextColumn("{task.description}"), BarColumn(bar_width=20),
                    MofNCompleteColumn(), TextColumn("failed {task.fields[failed]}"),
                    TextColumn("running {task.fields[running]}"), RateColumn(),
                    TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                    console=console, disable=not enabled)
