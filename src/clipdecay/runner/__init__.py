"""Run a grid of RunSpecs on local worker processes or on a Ray cluster: resumable, failure-isolated.

``run_grid(specs, out)`` (``grid``) is what ``clipdecay run`` calls:

1. **Plan** (``planning``). Every spec and run directory is checked before any work starts: a spec its
   engine cannot run is an error naming the field (the engine's ``check_spec``); a directory
   (``rundir.status``) that holds another spec is an error naming the fields; done runs are skipped;
   failed and incomplete ones are redone from scratch. The pending runs become *jobs* (``jobs``):
   one spec each, or, for an engine with ``train_group`` (the JAX engine), one job per group of
   specs with the same ``engines.group_key`` (equal but for seed, schedule and clip_range), trained
   as one program. Groups are cut into contiguous parts where they reach past a worker's
   share of the grid's env steps (``part_sizes``), so that no worker is left idle while another
   trains a long group.
2. **Execute.** ``local``: one fresh worker process per job (forked from a fork server that has
   imported torch and SB3, never from a process that trained), at most ``workers`` at a time, each
   on its own cores when ``pins_workers`` says so (``pinning``). ``ray``: one Ray task per job with a
   CPU request, trained in a temporary directory on whichever node runs it; the driver writes the
   files it returns, so ``out`` need not be shared storage. A run that fails, or a worker that dies,
   is recorded as failed; neither stops the grid.
3. **Report** (``progress``). A progress bar over the grid's env steps (runs done of total,
   failures, steps/s and ETA from tqdm), one line per finished run with its headline metric, and a
   ``GridSummary``.

Ctrl-C (or SIGTERM) stops the grid (``interrupt``) with one line per interrupted run and exit code
130: finished runs stay, interrupted ones are left without ``result.json`` and are redone by the
next ``run``. Nothing is ever written into a finished run.

The modules import downward only: ``grid`` > ``local`` | ``ray`` > ``planning`` | ``progress`` >
``jobs`` | ``pinning`` | ``interrupt`` (import-linter contract in pyproject.toml).
"""

from clipdecay.runner.grid import EXECUTORS, run_grid
from clipdecay.runner.jobs import Job, import_gym_packages, train_job
from clipdecay.runner.pinning import pins_workers, worker_cores
from clipdecay.runner.planning import MIN_PART, describe_plan, part_sizes, plan, start_order
from clipdecay.runner.progress import GridProgress, GridSummary, format_metric
from clipdecay.runner.ray import StepBoard, StepReporter, check_ray_address, ray_job, write_returned_files

__all__ = [
    "EXECUTORS",
    "MIN_PART",
    "GridProgress",
    "GridSummary",
    "Job",
    "StepBoard",
    "StepReporter",
    "check_ray_address",
    "describe_plan",
    "format_metric",
    "import_gym_packages",
    "part_sizes",
    "pins_workers",
    "plan",
    "ray_job",
    "run_grid",
    "start_order",
    "train_job",
    "worker_cores",
]
