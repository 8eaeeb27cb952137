"""Streaming helpers: UTF-8, NUL bytes, long lines, 1 GB files read in bounded memory."""

from __future__ import annotations

import time
import tracemalloc

import pytest

from linslam.errors import InputError
from linslam.io import read_g2o, read_trajectory_csv
from linslam.io._lines import MAX_LINE_BYTES, numbered_lines, records
from tests.linslam.io._helpers import expect_error, write_bytes

VALID = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"


def test_lines_are_numbered_from_one_including_blank_and_comment_lines(tmp_path):
    path = write_bytes(tmp_path / "a.txt", "a\n\n# c\r\nb c\r\n")
    assert list(numbered_lines(path)) == [(1, "a"), (2, ""), (3, "# c"), (4, "b c")]
    assert list(records(path)) == [(1, ["a"]), (4, ["b", "c"])]


def test_last_line_without_newline_and_utf8_bom(tmp_path):
    path = write_bytes(tmp_path / "a.txt", b"\xef\xbb\xbfVERTEX_SE2 0 0 0 0\nx")
    assert list(records(path)) == [(1, ["VERTEX_SE2", "0", "0", "0", "0"]), (2, ["x"])]


def test_not_utf8_names_line(tmp_path):
    path = write_bytes(tmp_path / "bad.g2o", VALID.encode() + b"VERTEX_SE2 2 \xff 0 0\n")
    expect_error(read_g2o, path, 4, "not valid UTF-8", "0xff")


def test_latin1_csv_is_rejected(tmp_path):
    path = write_bytes(
        tmp_path / "t.csv", "id,x,y,theta\n0,1,2,3\n1,caf\xe9,0,0\n".encode("latin-1")
    )
    expect_error(read_trajectory_csv, path, 3, "not valid UTF-8")


def test_missing_file_names_path_without_line(tmp_path):
    path = tmp_path / "nowhere.g2o"
    expect_error(read_g2o, path, None, "cannot open file")


def test_directory_is_an_input_error(tmp_path):
    expect_error(read_g2o, tmp_path, None, "cannot open file")


def test_overlong_line(tmp_path):
    path = write_bytes(tmp_path / "long.g2o", VALID + "#" + "x" * MAX_LINE_BYTES + "\n")
    expect_error(read_g2o, path, 4, "line longer than")


def _sparse_gigabyte(path, prefix: str) -> None:
    with open(path, "wb") as fh:
        fh.write(prefix.encode())
        fh.truncate(2**30)


def _read_measured(reader, path) -> tuple[InputError, float, int]:
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(InputError) as info:
            reader(path)
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return info.value, elapsed, peak


def test_gigabyte_of_nul_after_valid_lines_fails_fast_in_small_memory(tmp_path):
    path = tmp_path / "huge.g2o"
    _sparse_gigabyte(path, VALID * 100)  # 300 valid lines, then 1 GB of NUL bytes
    assert path.stat().st_size == 2**30
    err, elapsed, peak = _read_measured(read_g2o, path)
    assert err.line == 301
    assert "NUL byte" in str(err) and f"{path}:301:" in str(err)
    assert elapsed < 2.0
    assert peak < 8 * 2**20


def test_gigabyte_file_with_early_bad_line_fails_at_that_line(tmp_path):
    path = tmp_path / "huge.g2o"
    _sparse_gigabyte(path, VALID + "EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n")
    err, elapsed, peak = _read_measured(read_g2o, path)
    assert err.line == 4 and "EDGE_SE2 expects 11 fields, got 10" in str(err)
    assert elapsed < 2.0
    assert peak < 8 * 2**20


def test_gigabyte_csv_is_streamed(tmp_path):
    path = tmp_path / "huge.csv"
    _sparse_gigabyte(path, "id,x,y,theta\n0,0,0,0\n")
    err, elapsed, peak = _read_measured(read_trajectory_csv, path)
    assert err.line == 3 and "NUL byte" in str(err)
    assert elapsed < 2.0
    assert peak < 8 * 2**20


def test_fields_are_split_at_c_locale_whitespace_only():
    from linslam.io._lines import split_fields

    assert split_fields(" a\tb\x0bc\x0cd\r ") == ["a", "b", "c", "d"]
    # str.split() would also split at these; C's isspace does not
    for space in ("\x1c", "\x1f", "\u00a0", "\u2003", "\u3000"):
        assert split_fields(f"a{space}b c") == [f"a{space}b", "c"]


@pytest.mark.parametrize("text", ["1", "-1", "+.5", "5.", "1e5", "1E-5", "007", "inf", "nan",
                                  "-Infinity"])
def test_c_locale_number_text_is_accepted(text):
    from linslam.io._lines import is_number_text

    assert is_number_text(text)


@pytest.mark.parametrize("text", ["1_0", "\u0661", "\uff11", " 1", "1\u2003", "0x10", "1e",
                                  "", "1\x1c"])
def test_other_number_text_is_refused(text):
    from linslam.io._lines import is_number_text

    assert not is_number_text(text)


def test_an_integer_beyond_int_s_digit_limit_is_out_of_range():
    from linslam.io._lines import parse_int

    with pytest.raises(InputError, match="out of range"):
        parse_int("9" * 5000, "id", "f", 1)
    assert parse_int("0" * 40 + "12", "id", "f", 1) == 12
