"""The archives committed under ``reports/`` still read: every finished run's packed
metrics load, and a report rebuilds from one."""

from __future__ import annotations

from pathlib import Path

import pytest

from bcgail.pipeline.reporting import load_results, write_report

REPORTS = Path(__file__).resolve().parents[2] / "reports"
ARCHIVES = sorted(p for p in REPORTS.glob("*/archive*") if (p / ".suite").is_dir())


def test_the_reports_ship_archives() -> None:
    assert len(ARCHIVES) >= 10
    assert not list(REPORTS.rglob("metrics.csv")), "archives keep their metrics packed"


@pytest.mark.parametrize("archive", ARCHIVES, ids=lambda p: str(p.relative_to(REPORTS)))
def test_every_archived_run_loads(archive: Path) -> None:
    _, results, _ = load_results(archive)
    assert results
    for r in results:
        assert len(r.steps) > 0 and len(r.returns) > 0


def test_a_report_rebuilds_from_its_archive(tmp_path: Path) -> None:
    report = write_report(REPORTS / "carracing-lite" / "archive", out=tmp_path)
    text = report.read_text()
    assert "15 finished runs" in text
    assert (tmp_path / "curves-CarRacingFast-v0.png").is_file()
