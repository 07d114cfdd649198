"""rundir.files: the run's CSVs found in either form and read back, a missing one named, and the
progress of a running run read from its last complete ``updates.csv`` row."""

import gzip

import pytest

from clipdecay import rundir

UPDATES = ",".join(rundir.UPDATE_COLUMNS) + "\n1,256,0.99744,0.2,0.1,0.01,0.69,-0.01,0.5,0.001,0.1,3000\n"


def test_a_missing_csv_is_named() -> None:
    with pytest.raises(FileNotFoundError, match="monitor.csv"):
        rundir.read_monitor("/nonexistent/run")
    assert rundir.read_evaluations("/nonexistent/run") is None




def test_a_csv_is_found_plain_first_then_gzipped(tmp_path) -> None:
    assert rundir.csv_path(tmp_path, rundir.UPDATES_FILE) is None
    (tmp_path / f"{rundir.UPDATES_FILE}.gz").write_bytes(gzip.compress(UPDATES.encode()))
    assert rundir.csv_path(tmp_path, rundir.UPDATES_FILE) == tmp_path / f"{rundir.UPDATES_FILE}.gz"
    assert rundir.read_updates(tmp_path)["timestep"].tolist() == [256]
    (tmp_path / rundir.UPDATES_FILE).write_text(UPDATES)
    assert rundir.csv_path(tmp_path, rundir.UPDATES_FILE) == tmp_path / rundir.UPDATES_FILE


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (None, 0),  # no updates.csv yet
        (",".join(rundir.UPDATE_COLUMNS) + "\n", 0),  # the header only
        (UPDATES, 256),
        (UPDATES + "2,51", 256),  # a row being written is not read: the last complete one is
    ],
)
def test_a_running_runs_progress_is_its_last_complete_update(tmp_path, text, expected) -> None:
    if text is not None:
        (tmp_path / rundir.UPDATES_FILE).write_text(text)
    assert rundir.logged_timestep(tmp_path) == expected
