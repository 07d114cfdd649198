"""rundir.compact: gzipped CSVs of a finished run read as the plain ones do; a done run's episodes
summarized per update (episodes_by_update.csv) on hand-computed rows."""

import gzip

import numpy as np
import pandas as pd
import pytest

from clipdecay import rundir

MONITOR = '#{"t_start": 0.0, "env_id": "CartPole-v1"}\nr,l,t,timestep,env\n12.0,12,0.1,96,1\n9.0,9,0.1,72,0\n'
UPDATES = ",".join(rundir.UPDATE_COLUMNS) + "\n1,256,0.99744,0.2,0.1,0.01,0.69,-0.01,0.5,0.001,0.1,3000\n"
EVALUATIONS = "timestep,episode,return,length\n10000,0,500.0,500\n"


def finished_run(path, status="done"):
    path.mkdir()
    (path / rundir.MONITOR_FILE).write_text(MONITOR)
    (path / rundir.UPDATES_FILE).write_text(UPDATES)
    (path / rundir.EVALUATIONS_FILE).write_text(EVALUATIONS)
    rundir.write_result(path, {"status": status, "total_timesteps": 256})
    return path


def read_all(path):
    return rundir.read_monitor(path), rundir.read_updates(path), rundir.read_evaluations(path)


@pytest.mark.parametrize("status", ["done", "failed"])
def test_a_compressed_run_reads_back_the_same_rows(tmp_path, status) -> None:
    run = finished_run(tmp_path / "run", status)
    before = read_all(run)
    written = rundir.compress(run)
    assert sorted(p.name for p in written) == ["evaluations.csv.gz", "monitor.csv.gz", "updates.csv.gz"]
    assert not any((run / name).exists() for name in rundir.CSV_FILES)
    assert gzip.decompress((run / "monitor.csv.gz").read_bytes()).decode() == MONITOR
    for plain, packed in zip(before, read_all(run), strict=True):
        pd.testing.assert_frame_equal(plain, packed)
    assert rundir.read_monitor(run)["timestep"].tolist() == [72, 96]  # still in order of timestep


def test_compression_is_reproducible_and_refuses_a_running_run(tmp_path) -> None:
    a, b = finished_run(tmp_path / "a"), finished_run(tmp_path / "b")
    rundir.compress(a)
    rundir.compress(b)
    assert (a / "updates.csv.gz").read_bytes() == (b / "updates.csv.gz").read_bytes()  # no time stamp inside
    running = tmp_path / "running"
    running.mkdir()
    (running / rundir.UPDATES_FILE).write_text(UPDATES)
    with pytest.raises(ValueError, match="only a finished run"):
        rundir.compress(running)
    assert (running / rundir.UPDATES_FILE).exists()



def test_the_report_loader_counts_a_compressed_run(tmp_path) -> None:
    from clipdecay.analysis import load_runs
    from clipdecay.spec import load_suite

    spec = load_suite("quick").spec("CartPole-v1", "linear", 0)
    spec.run_dir(tmp_path).parent.mkdir(parents=True)
    run = finished_run(spec.run_dir(tmp_path))
    rundir.write_spec(run, spec.to_json(), {})
    plain = load_runs(tmp_path).runs
    rundir.compress(run)
    (packed,) = load_runs(tmp_path).runs
    assert len(plain) == 1 and packed.episodes["r"].tolist() == plain[0].episodes["r"].tolist() == [9.0, 12.0]
    assert packed.updates is not None and packed.evaluations is not None


def test_clipdecay_compress_packs_finished_runs_only(tmp_path, capsys) -> None:
    from clipdecay.cli import main

    done = finished_run(tmp_path / "done")
    running = tmp_path / "running"
    running.mkdir()
    (running / rundir.UPDATES_FILE).write_text(UPDATES)
    assert main(["compress", str(tmp_path)]) == 0
    assert "compressed 3 file(s) in 1 finished run(s)" in capsys.readouterr().out
    assert rundir.csv_path(done, rundir.UPDATES_FILE).name == "updates.csv.gz"
    assert (running / rundir.UPDATES_FILE).exists()  # a run still writing is left alone
    assert main(["compress", str(tmp_path / "nope")]) == 2


# --- writing a run: rundir.start and its RunWriter, the one writer of every engine ------------------

# the first update, two by the second (one exactly at its step, which counts), none in the third.
HAND_MONITOR = (
    '#{"t_start": 0.0, "env_id": "CartPole-v1"}\nr,l,t,timestep,env\n'
    "1.0,40,0.1,40,0\n2.0,100,0.2,100,1\n8.0,160,0.3,260,1\n4.0,210,0.3,250,0\n16.0,50,0.4,300,0\n"
)
HAND_UPDATES = ",".join(rundir.UPDATE_COLUMNS) + "\n" + "".join(
    f"{k},{step},0.5,0.2,0.1,0.01,0.69,-0.01,0.5,0.001,0.1,3000\n" for k, step in enumerate((30, 100, 200, 300), 1)
)
# per update: episodes, their sum, the mean of all (< 100) so far: 1+2 = 3 (mean 1.5); 4+8+16 = 28 (31/5)
HAND_SUMMARY = (
    "update,timestep,episodes,return_sum,last100\n1,30,0,0.0,\n2,100,2,3.0,1.5\n3,200,0,0.0,1.5\n4,300,3,28.0,6.2\n"
)


def hand_run(path, monitor=HAND_MONITOR, status="done"):
    path.mkdir(parents=True)
    (path / rundir.MONITOR_FILE).write_text(monitor)
    (path / rundir.UPDATES_FILE).write_text(HAND_UPDATES)
    if status is not None:
        rundir.write_result(path, {"status": status, "total_timesteps": 300})
    return path


def test_a_summary_per_update_has_hand_computed_rows(tmp_path) -> None:
    run = hand_run(tmp_path / "run")
    assert rundir.summarize_episodes(run) == run / "episodes_by_update.csv"
    assert (run / "episodes_by_update.csv").read_text() == HAND_SUMMARY
    assert not (run / rundir.MONITOR_FILE).exists() and (run / rundir.UPDATES_FILE).read_text() == HAND_UPDATES
    summary = rundir.read_episode_summary(run)
    assert list(summary.columns) == list(rundir.EPISODE_SUMMARY_COLUMNS)
    assert rundir.summary_headline_metrics(summary) == {"episodes": 5, "mean_all": 6.2, "last100": 6.2}
    # a step function: the latest update's value; NaN before the first update and before any episode
    np.testing.assert_array_equal(
        rundir.summary_last100_at(summary, [10, 30, 99, 100, 250, 299, 300, 1000]),
        [np.nan, np.nan, np.nan, 1.5, 1.5, 1.5, 6.2, 6.2],
    )


def test_the_summary_means_the_last_100_episodes(tmp_path) -> None:
    # returns 1..150 ending at steps 10, 20, ..., 1500; updates at 500, 1000, 1500 take 50 episodes each
    monitor = '#{"t_start": 0.0}\nr,l,t,timestep,env\n' + "".join(f"{i}.0,10,0.1,{10 * i},0\n" for i in range(1, 151))
    run = hand_run(tmp_path / "run", monitor)
    (run / rundir.UPDATES_FILE).write_text(
        ",".join(rundir.UPDATE_COLUMNS) + "\n" + "".join(f"{k},{500 * k},0,0,0,0,0,0,0,0,0,0\n" for k in (1, 2, 3))
    )
    rundir.summarize_episodes(run)
    summary = rundir.read_episode_summary(run)
    assert summary["episodes"].tolist() == [50, 50, 50]
    assert summary["return_sum"].tolist() == [1275.0, 3775.0, 6275.0]  # 1..50, 51..100, 101..150
    assert summary["last100"].tolist() == [25.5, 50.5, 100.5]  # 1..50, 1..100, 51..150
    assert rundir.summary_headline_metrics(summary) == {"episodes": 150, "mean_all": 75.5, "last100": 100.5}


def test_summarizing_is_idempotent_and_gives_the_same_bytes_either_way(tmp_path) -> None:
    plain = hand_run(tmp_path / "plain")
    rundir.summarize_episodes(plain)
    assert rundir.summarize_episodes(plain) is None  # already summarized: nothing to do
    assert (plain / "episodes_by_update.csv").read_text() == HAND_SUMMARY
    rundir.compress(plain)
    packed = hand_run(tmp_path / "packed")
    rundir.compress(packed)
    assert rundir.summarize_episodes(packed) == packed / "episodes_by_update.csv.gz"  # kept in the monitor's form
    assert not (packed / "monitor.csv.gz").exists()
    assert (packed / "episodes_by_update.csv.gz").read_bytes() == (plain / "episodes_by_update.csv.gz").read_bytes()
    assert gzip.decompress((packed / "episodes_by_update.csv.gz").read_bytes()).decode() == HAND_SUMMARY
    before = {path.name: path.read_bytes() for path in packed.iterdir()}
    assert rundir.summarize_episodes(packed) is None and rundir.compress(packed) == []
    assert {path.name: path.read_bytes() for path in packed.iterdir()} == before
    # a crash between writing the summary and removing the monitor: run again, the same file
    crashed = hand_run(tmp_path / "crashed")
    (crashed / "episodes_by_update.csv").write_text(HAND_SUMMARY)
    rundir.summarize_episodes(crashed)
    assert sorted(p.name for p in crashed.iterdir()) == ["episodes_by_update.csv", "result.json", "updates.csv"]
    assert (crashed / "episodes_by_update.csv").read_text() == HAND_SUMMARY


def test_summarizing_refuses_what_it_would_lose(tmp_path) -> None:
    running = hand_run(tmp_path / "running", status=None)
    with pytest.raises(ValueError, match="no result.json; only a finished run is summarized"):
        rundir.summarize_episodes(running)
    failed = hand_run(tmp_path / "failed", status="failed")
    with pytest.raises(ValueError, match="result.json says 'failed'; only a done run is summarized"):
        rundir.summarize_episodes(failed)
    late = hand_run(tmp_path / "late", HAND_MONITOR + "32.0,10,0.5,310,1\n")  # ends after the last update
    with pytest.raises(ValueError, match=r"late: monitor.csv: 1 episode\(s\) ended after the last update's timestep"):
        rundir.summarize_episodes(late)
    for run in (running, failed, late):
        assert (run / rundir.MONITOR_FILE).exists() and not (run / "episodes_by_update.csv").exists()


def test_clipdecay_compress_summarizes_done_runs_only(tmp_path, capsys) -> None:
    from clipdecay.cli import main

    done = hand_run(tmp_path / "done")
    failed = hand_run(tmp_path / "failed", status="failed")
    running = hand_run(tmp_path / "running", status=None)
    assert main(["compress", str(tmp_path), "--summarize-episodes"]) == 0
    out = capsys.readouterr().out
    assert "summarized the episodes of 1 done run(s)" in out and "1 failed run(s) left as they are" in out
    assert sorted(p.name for p in done.iterdir()) == ["episodes_by_update.csv.gz", "result.json", "updates.csv.gz"]
    assert sorted(p.name for p in failed.iterdir()) == ["monitor.csv.gz", "result.json", "updates.csv.gz"]
    assert sorted(p.name for p in running.iterdir()) == ["monitor.csv", "updates.csv"]
    assert main(["compress", str(tmp_path), "--summarize-episodes"]) == 0  # again: nothing changes
    assert "of 0 done run(s) under" in capsys.readouterr().out
    assert gzip.decompress((done / "episodes_by_update.csv.gz").read_bytes()).decode() == HAND_SUMMARY
