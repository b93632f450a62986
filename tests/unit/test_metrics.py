"""The metrics file and the steps-to-threshold measure."""

from pathlib import Path

from bcgail.metrics import COLUMNS, MetricsLogger, read_metrics, steps_to_reach


def test_logger_writes_rows_and_steps_to_reach(tmp_path: Path) -> None:
    logger = MetricsLogger(tmp_path, tensorboard=False)
    for i, ret in enumerate([10.0, None, 95.0, 80.0]):
        logger.log({"iteration": i, "env_steps": (i + 1) * 100, "episode_return": ret})
    logger.close()
    rows = read_metrics(tmp_path / "metrics.csv")
    assert list(rows[0]) == COLUMNS
    assert [r["episode_return"] for r in rows] == ["10.0", "", "95.0", "80.0"]
    assert steps_to_reach(rows, 90.0) == 300
    assert steps_to_reach(rows, 10.0) == 100
    assert steps_to_reach(rows, 100.0) is None
