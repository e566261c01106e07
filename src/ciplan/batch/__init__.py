"""Batch planning: many goals, one plan file each, an index, on a Dask cluster.

``run_batch(goals, out_dir)`` plans every goal of a goal list (CSV, TOML list or TOML grid,
see :func:`load_goals`) and writes::

    out_dir/plans/<goal id>.npz     one plan file per goal (atomic), see ciplan.plan
    out_dir/index.parquet           one row per goal (atomic, rewritten as goals complete)
    out_dir/index.csv               the same rows as CSV

Goals run as one Dask task each on long-lived worker processes (one thread each), so the
CasADi problems that each process's default Planner caches (``ciplan.pipeline.Planner``) are
built once per worker and reused by every later goal of the same structure (robot, terrain,
horizon, settings). Without a scheduler address a ``LocalCluster`` is started on loopback.

The goal id is a hash of the normalized goal (goal, robot parameters, seed, gait, effective
settings), so it is stable across runs and reorderings of the goal list: rerunning the same
batch skips the goals whose index row is ``verified`` and whose plan file is present, and
redoes the others. Every goal ends in one of the statuses of :data:`STATUSES`; a failure of
one goal never stops the batch.

The modules by job: ``goals`` (goal lists and ids), ``task`` (one goal in a worker process),
``index`` (the index files) and ``cluster``
(running a batch on Dask); the command is ``ciplan.cli.batch``.
"""

from ciplan.batch.cluster import BatchInterrupted, BatchSummary, run_batch, start_local_cluster
from ciplan.batch.goals import GAITS, GOAL_FIELDS, GoalSpec, goal_hash, load_goals
from ciplan.batch.index import INDEX_COLUMNS, read_index, write_index
from ciplan.batch.task import DEFAULT_TIME_LIMIT, STATUSES, GoalPlanner, plan_goal, plan_task

__all__ = ["DEFAULT_TIME_LIMIT", "GAITS", "GOAL_FIELDS", "INDEX_COLUMNS", "STATUSES",
           "BatchInterrupted", "BatchSummary", "GoalPlanner", "GoalSpec", "goal_hash",
           "load_goals", "plan_goal", "plan_task", "read_index", "run_batch",
           "start_local_cluster", "write_index"]
