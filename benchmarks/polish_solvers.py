"""The polishing NLP solved by IPOPT, FATROP and CasADi's sqpmethod: same NLP, same run.

    python -m benchmarks.polish_solvers [--plans standing c_forward_1m_2s.npz ...]
        [--solvers ipopt fatrop sqpmethod] [--max-iterations 300] [--timeout 300] [--out FILE]

Every solver gets the same variables, rows, bounds, initial guess and derivative functions
(ciplan.polish.problem, ``PolishSettings.solver``); each run is a subprocess with a wall-time
limit. "standing" is the 0.4 s standing plan of the tests (10 intervals); a path is a saved
SRB plan. Columns: solver status, iterations, CPU time of the solve (one thread), CPU time
per iteration, the share of it in function evaluations (the rest is the solver's own linear
algebra), final cost and constraint violation, and the full-robot verifier's verdict.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import time
from datetime import UTC, datetime
from pathlib import Path

import casadi

import ciplan


def load(name: str):
    from ciplan.plan import load_plan
    from ciplan.testing import standing_plan

    if name == "standing":
        return standing_plan("anymal_c", horizon=0.4, dt=0.04)
    return load_plan(name)


def run(name: str, solver: str, max_iterations: int, queue) -> None:
    from ciplan.polish import polish_plan
    from ciplan.polish.problem import PolishSettings
    from ciplan.verify import verify

    plan = load(name)
    start = time.process_time()
    polished = polish_plan(plan, PolishSettings(solver=solver, max_iterations=max_iterations))
    cpu = time.process_time() - start
    stats = polished.stages[-1]
    queue.put({"status": stats["return_status"], "iterations": stats["iterations"],
               "cpu": cpu, "functions": sum(stats["function_cpu_time"].values()),
               "cost": stats["cost"], "violation": stats["constraint_violation"],
               "verified": verify(polished).passed})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", nargs="*", default=["standing"])
    parser.add_argument("--solvers", nargs="*", default=["ipopt", "fatrop", "sqpmethod"])
    parser.add_argument("--max-iterations", type=int, default=300)
    parser.add_argument("--timeout", type=float, default=300.0, help="wall seconds per run")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    stamp = (f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC · {platform.node()} · "
             f"{os.cpu_count()} cores · load average {os.getloadavg()[0]:.1f} at the start · "
             f"Python {platform.python_version()} · CasADi {casadi.__version__} · "
             f"ciplan {ciplan.__version__} · max {args.max_iterations} iterations, "
             f"{args.timeout:.0f} s wall per run")
    header = ("| plan | solver | status | iter | CPU s | CPU s / iter | of it functions | cost | "
              "violation | verified |\n|" + "---|" * 10)
    lines = [stamp, "", header]
    print(stamp, header, sep="\n", flush=True)
    context = multiprocessing.get_context("spawn")
    for name in args.plans:
        for solver in args.solvers:
            queue = context.Queue()
            process = context.Process(target=run, args=(name, solver, args.max_iterations,
                                                        queue))
            process.start()
            process.join(args.timeout)
            label = Path(name).stem
            if process.is_alive():
                process.kill()
                process.join()
                line = (f"| {label} | {solver} | no result in {args.timeout:.0f} s | | | | | | "
                        "| |")
            elif queue.empty():
                line = f"| {label} | {solver} | failed (exit code {process.exitcode}) | | | | | | | |"
            else:
                r = queue.get()
                per = r["cpu"] / max(r["iterations"], 1)
                line = (f"| {label} | {solver} | {r['status']} | {r['iterations']} | "
                        f"{r['cpu']:.1f} | {per:.2f} | {r['functions'] / r['cpu']:.0%} | "
                        f"{r['cost']:.4g} | {r['violation']:.1e} | {r['verified']} |")
            lines.append(line)
            print(line, flush=True)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
