"""Batch throughput: plans per minute with 1 and 2 workers, and the time that reusing the
built CasADi problems saves.

    python benchmarks/batch_throughput.py [--goals 6] [--workers 1,2] [--discover]

The goal list is fixed: short fixed-trot goals (1 s horizon, discovery skipped, so a plan
takes seconds and the planner's tuning does not move the numbers much), all of the same
structure, so each worker builds the refinement problem once and reuses it. ``--discover``
adds two goals of the full pipeline (discovery, then refinement) on one worker.

For each worker count a LocalCluster is started (timed apart), its workers import ciplan
(timed apart too), then the batch runs; plans/min = goals / batch wall time. Reuse: a goal
whose worker built a problem for it (``problems_built`` > 0) against the goals that found it
in the worker's cache; the overhead of a goal is its wall time minus its solve time
(building, verifying and saving the plan). Results go to benchmarks/results/batch.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from ciplan.batch import run_batch, start_local_cluster

RESULTS = Path(__file__).parent / "results" / "batch.md"


def trot_goals(n: int) -> list[dict]:
    points = [(0.20, 0.00), (0.25, 0.05), (0.30, 0.00), (0.20, 0.10), (0.25, -0.05),
              (0.30, 0.10), (0.15, 0.00), (0.25, 0.10), (0.35, 0.00), (0.20, -0.10)]
    return [{"x": x, "y": y, "yaw": 0.0, "horizon": 1.0, "gait": "trot"}
            for x, y in points[:n]]


def discover_goals() -> list[dict]:
    return [{"x": 0.5, "y": 0.0, "yaw": 0.0, "horizon": 2.0},
            {"x": 0.4, "y": 0.1, "yaw": 0.0, "horizon": 2.0}]


def _warm() -> float:
    started = time.perf_counter()
    import ciplan.pipeline
    import ciplan.verify  # noqa: F401

    return time.perf_counter() - started


def run(goals: list[dict], workers: int, time_limit: float) -> dict:
    from distributed import Client

    load = os.getloadavg()[0]
    started = time.perf_counter()
    cluster = start_local_cluster(workers)
    client = Client(cluster)
    startup = time.perf_counter() - started
    try:
        imports = max(client.run(_warm).values())
        with tempfile.TemporaryDirectory() as out:
            began = time.perf_counter()
            summary = run_batch(goals, out, scheduler=cluster.scheduler_address,
                                time_limit=time_limit)
            wall = time.perf_counter() - began
    finally:
        client.close()
        cluster.close()
    return {"workers": workers, "load": load, "startup": startup, "imports": imports, "wall": wall,
            "rows": summary.rows, "counts": summary.counts}


def overheads(rows: list[dict]) -> tuple[list[float], list[float]]:
    built, reused = [], []
    for row in rows:
        if row.get("solve_time") is None or row.get("wall_time") is None:
            continue
        overhead = row["wall_time"] - row["solve_time"]
        (built if row.get("problems_built") else reused).append(overhead)
    return built, reused


def _mean(values: list[float]) -> str:
    return f"{statistics.mean(values):.2f}" if values else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=6, help="fixed-trot goals (at most 10)")
    parser.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    parser.add_argument("--discover", action="store_true",
                        help="also two goals of the full pipeline on one worker")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()

    goals = trot_goals(args.goals)
    runs = [run(goals, int(n), args.time_limit) for n in args.workers.split(",")]
    lines = ["# Batch throughput", "",
             (f"Measured by `benchmarks/batch_throughput.py` on {platform.node() or 'this machine'}"
             f" ({platform.processor() or platform.machine()}, "
             f"{len(os.sched_getaffinity(0))} cores available, shared with other "
             f"work), {time.strftime('%Y-%m-%d')}."), "",
             f"## Throughput: {len(goals)} fixed-trot goals (1 s horizon, same structure)", "",
             ("| workers | load before | cluster start s (incl. worker imports) | warm-up call s "
             "| batch wall s | plans/min | verified | mean solve s | mean wall s per goal |"),
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for result in runs:
        rows = result["rows"]
        solves = [row["solve_time"] for row in rows if row.get("solve_time") is not None]
        walls = [row["wall_time"] for row in rows if row.get("wall_time") is not None]
        lines.append(f"| {result['workers']} | {result['load']:.1f} | {result['startup']:.1f} "
                     f"| {result['imports']:.1f} "
                     f"| {result['wall']:.1f} | {len(rows) / result['wall'] * 60:.1f} "
                     f"| {result['counts'].get('verified', 0)}/{len(rows)} | {_mean(solves)} "
                     f"| {_mean(walls)} |")
    lines += ["", "## Reuse of built problems (fixed-trot goals)", "",
              ("Overhead = goal wall time − solve time (problem build when not cached, "
              "verification, saving the plan)."), "",
              ("| workers | goals that built a problem | mean overhead s | goals that reused "
              "one | mean overhead s | saved per reused goal s |"),
              "|---:|---:|---:|---:|---:|---:|"]
    for result in runs:
        built, reused = overheads(result["rows"])
        saved = (f"{statistics.mean(built) - statistics.mean(reused):.2f}"
                 if built and reused else "-")
        lines.append(f"| {result['workers']} | {len(built)} | {_mean(built)} | {len(reused)} "
                     f"| {_mean(reused)} | {saved} |")
    lines += ["", "Per goal (fixed trot):", "",
              ("| workers | row | status | problems built | build s (stages) | solve s | wall s "
              "| worker pid |"), "|---:|---:|---|---:|---:|---:|---:|---:|"]
    for result in runs:
        for row in sorted(result["rows"], key=lambda r: r.get("finished_at") or ""):
            lines.append(f"| {result['workers']} | {row['row']} | {row['status']} "
                         f"| {row.get('problems_built')} | {row.get('build_time') or 0:.2f} "
                         f"| {row.get('solve_time') or 0:.2f} | {row.get('wall_time') or 0:.2f} "
                         f"| {row.get('pid')} |")

    if args.discover:
        result = run(discover_goals(), 1, args.time_limit)
        lines += ["", "## Full pipeline (discovery + refinement), 2 goals, 1 worker", "",
                  "| row | status | problems built | build s (stages) | solve s | wall s |",
                  "|---:|---|---:|---:|---:|---:|"]
        for row in result["rows"]:
            lines.append(f"| {row['row']} | {row['status']} | {row.get('problems_built')} "
                         f"| {row.get('build_time') or 0:.2f} | {row.get('solve_time') or 0:.2f} "
                         f"| {row.get('wall_time') or 0:.2f} |")
        lines.append(f"\nload before {result['load']:.1f}; batch wall {result['wall']:.1f} s, "
                     f"{len(result['rows']) / result['wall'] * 60:.2f} plans/min")

    text = "\n".join(lines) + "\n"
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
