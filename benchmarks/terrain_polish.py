"""Terrain plans polished: SRB plan against polished plan, verified and tracked in MuJoCo.

    python -m benchmarks.terrain_polish PLAN.npz ... [--out FILE] [--plans-dir DIR]
    python -m benchmarks.terrain_polish --resimulate DIR [--out FILE]

Each PLAN is an SRB plan file on its terrain (e.g. the ones ``python -m benchmarks.terrain
--plans DIR`` keeps). For each: verify and track the SRB plan, polish it (default
``PolishSettings``), verify and track the polished plan. Prints a Markdown table (and writes
it to FILE row by row): the SRB plan's verdict and tracking (tracked, largest CoM error,
time in torque saturation), the polish's iterations of every solve, its solves ("4→4c2":
solved again with the same substeps and two edge cuts, docs/polish.md), its CPU time (one
thread), the polished plan's verdict (failed checks named) and tracking, and the lowest
mid-swing foot clearance in the simulation (the sole above the terrain). ``--plans-dir``
saves each polished plan as ``<stem>_polished.npz``; ``--resimulate DIR`` verifies and
tracks again the SRB plans and the polished plans saved there (after a change of the
tracking controller or the verifier), without polishing.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from benchmarks.polish import track
from benchmarks.run import machine_stamp
from ciplan.plan import load_plan
from ciplan.polish import polish_plan
from ciplan.verify import verify

HEADER = ("| plan | SRB: verified; tracked, CoM error, sat. | polish: iterations, solves, CPU s "
          "| polished: verified (failed) | polished: tracked, CoM error, sat., mid-swing |\n"
          "|---|---|---|---|---|")


def solves_column(polished) -> str:
    """The polish's solves: RK4 substeps of each, "cN" with N edge cuts."""
    return "→".join(f"{entry['rk4_substeps']}"
                    f"{'c' + str(entry['edge_cuts']) if entry.get('edge_cuts') else ''}"
                    f"{'' if entry.get('stance_force_fraction') else '°'}"
                    for entry in polished.stages[-1]["solves"])


def tracking_column(tracking: dict, mid_swing: bool = False) -> str:
    text = (f"{'yes' if tracking['tracked'] else '**no**'}, {tracking['com_error']:.3f} m, "
            f"{tracking['saturation_ms']:.0f} ms")
    return text + (f", {tracking['mid_swing_m']:.3f} m" if mid_swing else "")


def row(name: str, srb, polished, cpu: float | None) -> str:
    srb_verdict, verdict = verify(srb), verify(polished)
    failed = ", ".join(check.name for check in verdict.failed())
    stage = polished.stages[-1]
    iterations = "+".join(str(entry["iterations"]) for entry in stage["solves"])
    return (f"| {name} | {'yes' if srb_verdict.passed else '**no**'}; "
            f"{tracking_column(track(srb))} | {iterations}, {solves_column(polished)}, "
            f"{'–' if cpu is None else f'{cpu:.0f}'} | "
            f"{'yes' if verdict.passed else f'**no** ({failed})'} | "
            f"{tracking_column(track(polished), mid_swing=True)} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plans", nargs="*", type=Path, help="SRB plan files")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--plans-dir", type=Path, help="save each polished plan here")
    parser.add_argument("--resimulate", type=Path, metavar="DIR",
                        help="track the SRB and polished plans saved in DIR again")
    args = parser.parse_args()
    stamp = machine_stamp()
    lines = [f"machine: {stamp}", "", HEADER]
    print("\n".join(lines), flush=True)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    if args.resimulate:
        pairs = [(path, path.with_name(path.stem + "_polished.npz"))
                 for path in sorted(args.resimulate.glob("*.npz"))
                 if not path.stem.endswith("_polished")]
    else:
        pairs = [(path, None) for path in args.plans]
    for srb_path, polished_path in pairs:
        srb = load_plan(srb_path)
        if polished_path is None:
            started = time.process_time()
            polished = polish_plan(srb)
            cpu = time.process_time() - started
            if args.plans_dir:
                args.plans_dir.mkdir(parents=True, exist_ok=True)
                srb.save(args.plans_dir / srb_path.name)
                polished.save(args.plans_dir / f"{srb_path.stem}_polished.npz")
        else:
            polished, cpu = load_plan(polished_path), None
        line = row(srb_path.stem, srb, polished, cpu)
        print(line, flush=True)
        if args.out:
            with args.out.open("a") as out:
                out.write(line + "\n")


if __name__ == "__main__":
    main()
