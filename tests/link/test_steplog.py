"""steps.csv: contract columns first, extra keys appended, blanks for missing, append on restart."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from companion.app.steplog import STEPS_CSV_COLUMNS, StepLog


def test_columns_blanks_and_append(tmp_path: Path) -> None:
    path = tmp_path / "logs" / "steps.csv"
    log = StepLog(path)
    log.write({"t_s": 1.0, "state": "TRACKING", "radial_error_m": 0.5, "extra": 7.0})
    log.write({"t_s": 1.05, "state": "HOLDING", "not_in_header": 3.0})
    log.close()
    again = StepLog(path)  # a restarted daemon continues the file without a second header
    again.write({"t_s": 2.0, "state": "DISENGAGED", "other_extra": 1.0, "extra": 9.0})
    again.close()
    rows = list(csv.DictReader(path.open()))
    header = path.read_text().splitlines()[0].split(",")
    assert header == [*STEPS_CSV_COLUMNS, "extra"]
    assert [r["state"] for r in rows] == ["TRACKING", "HOLDING", "DISENGAGED"]
    assert rows[0]["radial_error_m"] == "0.5" and rows[1]["radial_error_m"] == ""
    assert path.read_text().count("t_s,state") == 1
    assert rows[2]["extra"] == "9.0" and "other_extra" not in rows[2]
    with pytest.raises(ValueError, match="closed"):
        again.write({"t_s": 3.0})


@pytest.mark.parametrize(
    "content",
    [b"hello\n1\n", b"t_s,state,veh_e_m\n1,TRACKING,3\n", b"\xff\xfe not text\n"],
    ids=["another program's", "an older header", "not UTF-8"],
)
def test_a_file_of_other_columns_is_kept_aside_not_appended_to(
    tmp_path: Path, content: bytes
) -> None:
    """Rows under a header they do not fit would be lost (DictWriter drops unknown keys)."""
    path = tmp_path / "steps.csv"
    path.write_bytes(content)
    (tmp_path / "steps.csv.1").write_bytes(b"taken\n")
    log = StepLog(path)
    log.write({"t_s": 1.0, "state": "TRACKING"})
    log.close()
    assert log.set_aside == tmp_path / "steps.csv.2"
    assert (tmp_path / "steps.csv.2").read_bytes() == content
    assert (tmp_path / "steps.csv.1").read_bytes() == b"taken\n"
    rows = list(csv.DictReader(path.open()))
    assert [r["state"] for r in rows] == ["TRACKING"]
    assert path.read_text().splitlines()[0].split(",") == list(STEPS_CSV_COLUMNS)
    assert StepLog(path).set_aside is None  # our own file is appended to
