"""The metrics file and the steps-to-threshold measure."""

from pathlib import Path

import numpy as np

from bcgail.metrics import COLUMNS, MetricsLogger, read_metrics, steps_to_reach


def test_logger_writes_rows_and_steps_to_reach(tmp_path: Path) -> None:
    logger = MetricsLogger(tmp_path, tensorboard=False)
    for i, ret in enumerate([10.0, None, 95.0, 80.0]):
        logger.log({"iteration": i, "env_steps": (i + 1) * 100, "episode_return": ret})
    logger.close()
    rows = read_metrics(tmp_path / "metrics.csv")
    assert list(rows[0]) == COLUMNS
    assert [r["episode_return"] for r in rows] == ["10.0", "", "95.0", "80.0"]
    steps = np.array([int(r["env_steps"]) for r in rows])
    curve = np.array([float(r["episode_return"] or "nan") for r in rows])
    assert steps_to_reach(steps, curve, 90.0) == 300
    assert steps_to_reach(steps, curve, 10.0) == 100
    assert steps_to_reach(steps, curve, 100.0) is None  # the missing return never counts
    assert steps_to_reach(steps, np.full(4, np.nan), -1e9) is None


def test_report_curve_counts_each_episode_once_and_waits_for_a_full_window() -> None:
    from bcgail.pipeline.reporting import smooth

    # Iteration 0 ends only 12 quick successes; iteration 1 ends 52 time-outs.
    curve = np.array([1.0, 0.0, np.nan, 0.5, 0.5])
    counts = np.array([12, 52, 0, 4, 4])
    out = smooth(curve, 2, counts)
    assert np.isnan(out[0])  # not "100 % at the first iteration"
    np.testing.assert_allclose(out[1:], [12 / 64, 0.0, 2 / 4, 0.5])
    # Without counts every iteration weighs one; windows longer than the run shrink.
    np.testing.assert_allclose(smooth(np.array([1.0, 0.0]), 5), [np.nan, 0.5])


def test_rows_are_appended_and_a_cut_last_line_is_not_a_row(tmp_path: Path) -> None:
    logger = MetricsLogger(tmp_path, tensorboard=False)
    path = tmp_path / "metrics.csv"
    for i in range(3):
        logger.log({"iteration": i, "env_steps": (i + 1) * 100})
    size = path.stat().st_size
    logger.log({"iteration": 3, "env_steps": 400})
    # One more line, the file's start untouched (not rewritten per row).
    with open(path) as f:
        text = f.read()
    assert text.count("\n") == 5 and len(text.encode()) > size
    # A line cut short (a crash mid-write, or a reader racing the writer) is dropped.
    with open(path, "a") as f:
        f.write("4,50")
    rows = read_metrics(path)
    assert [r["env_steps"] for r in rows] == ["100", "200", "300", "400"]
    # A resumed run truncates to its checkpoint, then appends after whole lines.
    from bcgail.metrics import truncate_metrics

    truncate_metrics(path, 2)
    again = MetricsLogger(tmp_path, tensorboard=False)
    again.log({"iteration": 2, "env_steps": 300})
    assert [r["iteration"] for r in read_metrics(path)] == ["0", "1", "2"]


def test_a_file_with_another_header_is_rewritten_once_with_the_loggers(tmp_path: Path) -> None:
    path = tmp_path / "metrics.csv"
    path.write_text("iteration,env_steps\n0,100\n")
    logger = MetricsLogger(tmp_path, tensorboard=False)
    logger.log({"iteration": 1, "env_steps": 200, "alpha": 0.5})
    rows = read_metrics(path)
    assert list(rows[0]) == COLUMNS
    assert [(r["iteration"], r["alpha"]) for r in rows] == [("0", ""), ("1", "0.5")]
