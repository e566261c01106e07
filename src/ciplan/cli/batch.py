"""``ciplan batch``: many goals on a Dask cluster (see docs/batch.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ciplan.batch import DEFAULT_TIME_LIMIT
from ciplan.cli._app import app, console, error_console
from ciplan.cli._paths import output_folder


@app.command("batch")
def batch_command(
    goals: Annotated[Path, typer.Argument(
        metavar="GOALS", help="goal list: a CSV file, or a TOML file of goals or of a grid")],
    out: Annotated[Path, typer.Option("--out", metavar="DIR",
                                      help="output folder (plans/, index)")],
    workers: Annotated[int | None, typer.Option(
        metavar="N", help="worker processes of the local cluster (default: cores "
        "available)")] = None,
    scheduler: Annotated[str | None, typer.Option(
        metavar="ADDRESS", help="use a running Dask cluster, e.g. tcp://host:8786")] = None,
    time_limit: Annotated[float, typer.Option(
        "--time-limit", metavar="S", help="wall-clock limit per goal, s")] = DEFAULT_TIME_LIMIT,
    config: Annotated[Path | None, typer.Option(
        metavar="FILE", help="planner settings TOML file (rows' overrides apply on "
        "top)")] = None,
):
    """Plan many goals on a Dask cluster: one plan per goal plus an index; resumable.

    Exit code 0 when every goal is verified, 1 when any is not, 2 for a bad goal list.
    """
    from ciplan.batch import BatchInterrupted, load_goals, run_batch
    from ciplan.extras import require_extra

    require_extra("dask", "ciplan batch")
    specs = load_goals(goals, config)
    output_folder(out, "--out")
    console.print(f"{len(specs)} goals from {goals}, results in {out}", highlight=False)
    try:
        summary = run_batch(specs, out, workers=workers, scheduler=scheduler,
                            time_limit=time_limit, progress=True, console=console)
    except BatchInterrupted as interrupt:
        summary = interrupt.summary
        console.print(summary.table())
        error_console.print(
            f"interrupted: the finished goals are in {summary.index_csv}; rerun the same "
            "command to resume", highlight=False)
        raise typer.Exit(130) from None
    console.print(summary.table())
    failures = [row for row in summary.rows if row["status"] != "verified"]
    for row in failures[:10]:
        console.print(f"  {row['id']} (row {row['row']}): {row['status']}: "
                      f"{row.get('reason') or ''}", highlight=False, soft_wrap=True)
    if len(failures) > 10:
        console.print(f"  ... and {len(failures) - 10} more (see the index)")
    where = summary.index_parquet or summary.index_csv
    console.print(f"index: {where} (and {summary.index_csv.name})", highlight=False)
    raise typer.Exit(0 if summary.all_verified else 1)
