"""usmc.writing.append_file: whole lines, the umask's mode, a torn last line cut before resuming."""

from __future__ import annotations

import os
import stat

import pytest

from usmc.errors import InputError
from usmc.writing import append_file


def test_append_creates_with_the_umask_mode_and_adds_lines(tmp_path):
    old = os.umask(0o027)
    try:
        path = append_file(tmp_path / "runs.csv", "a,b\n")
    finally:
        os.umask(old)
    append_file(path, "1,2\n3,4\n")
    assert path.read_text() == "a,b\n1,2\n3,4\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640


@pytest.mark.parametrize(
    ("before", "after"),
    [
        ("a,b\n1,2\n3,", "a,b\n1,2\n"),  # the torn row of an interrupted append is cut
        ("a,b\n1,2\n", "a,b\n1,2\n"),  # a whole file is left as it is
        ("a,", ""),  # no whole line at all
        ("", ""),
    ],
)
def test_appending_nothing_cuts_a_torn_last_line(tmp_path, before, after):
    path = tmp_path / "runs.csv"
    path.write_text(before)
    append_file(path, "")
    assert path.read_text() == after
    append_file(path, "5,6\n")
    assert path.read_text() == after + "5,6\n"


def test_a_torn_line_longer_than_one_read_block_is_cut(tmp_path, monkeypatch):
    import usmc.writing as writing

    monkeypatch.setattr(writing, "_TAIL_BLOCK", 4)
    path = tmp_path / "runs.csv"
    path.write_text("a,b\n" + "9" * 23)
    append_file(path, "1,2\n")
    assert path.read_text() == "a,b\n1,2\n"


def test_append_into_a_missing_folder_is_one_line_error(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        append_file(tmp_path / "nope" / "runs.csv", "x\n")
    assert not (tmp_path / "nope").exists()
