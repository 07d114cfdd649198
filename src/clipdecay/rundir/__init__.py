"""The run directory: the one contract between engines, runner and analysis (docs/design.md).

One directory per run, ``<out>/<suite>/<engine>/<env_id>/<schedule>/seed_<k>/``, holding

* ``spec.json``        first: ``{"spec": <RunSpec as JSON>, "versions": {package: version}}``
* ``monitor.csv``      during: SB3 Monitor format plus ``timestep`` and ``env`` columns
* ``updates.csv``      during: one row per PPO update (``UPDATE_COLUMNS``, defined in ``files`` only)
* ``evaluations.csv``  during, when the spec asks: ``timestep, episode, return, length``
* ``result.json``      last, atomically: ``status`` done/failed and the headline metrics
* ``episodes_by_update.csv``  after, optionally: a done run's episodes per update, instead of ``monitor.csv``

A directory without ``result.json`` is incomplete. A finished run's CSV files may be gzipped
(``compress``: ``monitor.csv.gz`` and so on, to keep committed results small); every reader here
takes either form. A done run's ``monitor.csv`` may be replaced by ``episodes_by_update.csv``
(``summarize_episodes``: one row per update instead of one per episode, which keeps the headline
metrics and the last-100 curve at every update; ``EPISODE_SUMMARY_COLUMNS``). This package writes and
reads those files; it knows nothing of engines or statistics beyond the two headline metrics that
``result.json`` carries and the last-100 rolling mean that ``episodes_by_update.csv`` carries.

Its modules, one concept each: ``files`` (the names, the columns, reading them back), ``records``
(``spec.json``, ``result.json`` and a run's status), ``write`` (a run being written) and ``compact``
(gzip and the per-update episode summary). Everything public is importable from here
(``from clipdecay import rundir``; ``rundir.read_result(...)``).

Engines write a run only through ``start(run_dir, spec, versions)``, which returns a ``RunWriter``
(``write_episode``, ``write_update``, ``write_evaluation``, then ``write_done`` or ``write_failed``);
the runner records runs that never reached an engine with ``write_failed(run_dir, error)``.
"""

from __future__ import annotations

from clipdecay.rundir.compact import (
    compress,
    episode_summary_text,
    episodes_by_update,
    last_episodes_mean_at,
    read_episode_summary,
    summarize_episodes,
    summary_headline_metrics,
    summary_last100_at,
)
from clipdecay.rundir.files import (
    CSV_FILES,
    EPISODE_SUMMARY_COLUMNS,
    EPISODE_SUMMARY_FILE,
    EVALUATION_COLUMNS,
    EVALUATIONS_FILE,
    GZIP_SUFFIX,
    LAST_EPISODES,
    MODEL_FILE,
    MONITOR_EXTRA_COLUMNS,
    MONITOR_FILE,
    RESULT_FILE,
    SPEC_FILE,
    UPDATE_COLUMNS,
    UPDATE_METRICS,
    UPDATES_FILE,
    VECNORMALIZE_FILE,
    csv_path,
    existing_csv,
    logged_timestep,
    read_evaluations,
    read_monitor,
    read_updates,
)
from clipdecay.rundir.records import (
    RunDirMismatch,
    atomic_write_text,
    failure_text,
    headline_metrics,
    is_done,
    library_versions,
    prepare,
    read_json,
    read_result,
    read_spec,
    spec_differences,
    status,
    write_failed,
    write_json,
    write_result,
    write_spec,
)
from clipdecay.rundir.write import (
    CsvLog,
    MonitorLog,
    RunWriter,
    start,
)

__all__ = [
    "CSV_FILES",
    "CsvLog",
    "EPISODE_SUMMARY_COLUMNS",
    "EPISODE_SUMMARY_FILE",
    "EVALUATIONS_FILE",
    "EVALUATION_COLUMNS",
    "GZIP_SUFFIX",
    "LAST_EPISODES",
    "MODEL_FILE",
    "MONITOR_EXTRA_COLUMNS",
    "MONITOR_FILE",
    "MonitorLog",
    "RESULT_FILE",
    "RunDirMismatch",
    "RunWriter",
    "SPEC_FILE",
    "UPDATES_FILE",
    "UPDATE_COLUMNS",
    "UPDATE_METRICS",
    "VECNORMALIZE_FILE",
    "atomic_write_text",
    "compress",
    "csv_path",
    "episode_summary_text",
    "episodes_by_update",
    "existing_csv",
    "failure_text",
    "headline_metrics",
    "is_done",
    "last_episodes_mean_at",
    "library_versions",
    "logged_timestep",
    "prepare",
    "read_episode_summary",
    "read_evaluations",
    "read_json",
    "read_monitor",
    "read_result",
    "read_spec",
    "read_updates",
    "spec_differences",
    "start",
    "status",
    "summarize_episodes",
    "summary_headline_metrics",
    "summary_last100_at",
    "write_failed",
    "write_json",
    "write_result",
    "write_spec",
]
