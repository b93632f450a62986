"""Packed CSV tables (the metrics of archived runs): exact, smaller, and read in place of
the CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bcgail.metrics import COLUMNS, TIMING_COLUMNS, has_table, read_metrics, write_rows
from bcgail.pipeline.archive import pack_archive
from bcgail.utils.packed_csv import pack_csv, packed_path, unpack_csv


def _metrics(path: Path, n: int = 300) -> None:
    rng = np.random.default_rng(0)
    rows = []
    for i in range(n):
        row = {c: float(np.float32(rng.normal())) for c in COLUMNS}  # float32 losses
        row.update(iteration=i, env_steps=2048 * (i + 1), wall_time=float(rng.random()) * i,
                   alpha=0.99 ** i)  # float64 values
        row["episode_return"] = "" if i % 7 == 0 else float(rng.normal() * 100)
        rows.append(row)
    write_rows(path, rows)


def test_a_packed_table_unpacks_to_the_same_bytes_and_is_smaller(tmp_path: Path) -> None:
    path = tmp_path / "metrics.csv"
    _metrics(path)
    text = path.read_bytes().decode()
    packed = pack_csv(text)
    assert unpack_csv(packed) == text
    assert len(packed) < 0.6 * len(text)
    # \n line ends, text columns, negative integers and exponents come back as they were.
    odd = "a,b,c\nx y,-3,1e-05\n\"q,r\",4,\n"
    assert unpack_csv(pack_csv(odd)) == odd


def test_named_columns_are_kept_to_float32_and_the_rest_exactly() -> None:
    text = "wall_time,loss\r\n0.1234567890123,0.1234567890123\r\n,2.5\r\n"
    rows = unpack_csv(pack_csv(text, approximate=["wall_time"])).split("\r\n")
    wall, loss = rows[1].split(",")
    assert loss == "0.1234567890123" and wall != "0.1234567890123"
    assert np.float32(float(wall)) == np.float32(0.1234567890123)
    assert rows[2] == ",2.5"


def test_a_number_written_in_another_form_is_kept_as_text() -> None:
    text = "v,w\n1.50,0.1\n2,0.2\n"  # '1.50' is not how Python writes 1.5
    assert unpack_csv(pack_csv(text)) == text


def test_unequal_rows_are_refused() -> None:
    with pytest.raises(ValueError, match="unequal"):
        pack_csv("a,b\n1\n")


def test_read_metrics_reads_an_archive_s_packed_metrics(tmp_path: Path) -> None:
    run = tmp_path / "Hopper-v5" / "gail" / "seed0"
    run.mkdir(parents=True)
    _metrics(run / "metrics.csv")
    rows = read_metrics(run / "metrics.csv")
    size = (run / "metrics.csv").stat().st_size
    assert pack_archive(tmp_path) == 1
    assert not (run / "metrics.csv").exists() and packed_path(run / "metrics.csv").is_file()
    assert packed_path(run / "metrics.csv").stat().st_size < size / 3
    assert has_table(run / "metrics.csv")
    packed = read_metrics(run / "metrics.csv")
    timing = set(TIMING_COLUMNS)
    assert [{k: v for k, v in r.items() if k not in timing} for r in packed] == \
        [{k: v for k, v in r.items() if k not in timing} for r in rows]


def test_a_table_of_no_rows_packs() -> None:
    text = "iteration,env_steps\r\n"
    assert unpack_csv(pack_csv(text)) == text
