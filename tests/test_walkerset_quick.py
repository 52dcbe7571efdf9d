"""The quick route of read_trajectory (files in the writer's layout) against the checked reader:
the same numbers bit for bit, and every other file left to the checked reader."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from stimuli.skeleton import TRAJECTORY_COLUMNS
from stimuli.walkerset import (
    _checked_values,
    _plain_values,
    read_trajectory,
    write_walker_set,
)

HEADER = ",".join(TRAJECTORY_COLUMNS) + "\n"


def _cells(rng, n_rows):
    """Rows of plain decimal cells of every kind the checked reader accepts: long fractions, more
    digits than a float holds, leading zeros, negative zeros, integers."""
    kinds = [lambda: f"{rng.uniform(-2000, 2000):.3f}", lambda: f"{rng.uniform(-1, 1):.17f}",
             lambda: f"{rng.uniform(-1e6, 1e6):.9f}", lambda: str(int(rng.integers(-999, 999))),
             lambda: "-0.000", lambda: "-0", lambda: "0007.50", lambda: "0.1234567890123456789012",
             lambda: "999999.99999999999999", lambda: "1000000", lambda: "-1000000.0000",
             lambda: "0.000000000000000000000000000001", lambda: "12345.6789012345678"]
    rows = []
    for i in range(n_rows):
        cells = [f"{i / 120:.6f}"] + [kinds[rng.integers(len(kinds))]() for _ in range(45)]
        rows.append(",".join(cells))
    return rows


@pytest.mark.parametrize("compress", [False, True])
def test_the_quick_route_gives_the_checked_readers_numbers_bit_for_bit(tmp_path, compress):
    rng = np.random.default_rng(7)
    text = HEADER + "\n".join(_cells(rng, 300)) + "\n"
    path = tmp_path / ("w.csv.gz" if compress else "w.csv")
    path.write_bytes(gzip.compress(text.encode()) if compress else text.encode())
    quick, checked = _plain_values(path, None), _checked_values(path)
    assert quick is not None and quick.shape == checked.shape == (300, 46)
    np.testing.assert_array_equal(quick.view(np.int64), checked.view(np.int64))  # -0.0 too
    assert np.signbit(quick).any()


def test_a_written_set_takes_the_quick_route(tmp_path, small_set):
    for compress in (False, True):
        folder = write_walker_set(small_set, tmp_path / f"set{compress}", compress=compress)
        for path in sorted(folder.glob("w0*.csv*")):
            quick, checked = _plain_values(path, None), _checked_values(path)
            assert quick is not None
            np.testing.assert_array_equal(quick.view(np.int64), checked.view(np.int64))


def _variants(text):
    lines = text.splitlines()
    first = lines[1].split(",")
    def row(i, cell):
        return "\n".join([lines[0], ",".join([*first[:i], cell, *first[i + 1:]]), *lines[2:]]) + "\n"
    return {
        "spaces after commas": text.replace(",", ", "),
        "CRLF": text.replace("\n", "\r\n"),
        "byte-order mark": "\ufeff" + text,
        "quoted cell": row(3, f'"{first[3]}"'),
        "exponent": row(3, "1e2"),
        "plus sign": row(3, "+" + first[3].lstrip("-")),
        "NaN": row(3, "NaN"),
        "empty cell": row(3, ""),
        "huge value": row(3, "2000000"),
        "short row": "\n".join([lines[0], ",".join(first[:-1]), *lines[2:]]) + "\n",
        "long row": "\n".join([lines[0], ",".join([*first, "1"]), *lines[2:]]) + "\n",
        "header with a space": text.replace(",head_x", ", head_x", 1),
        "header only": lines[0] + "\n",
    }


def test_any_other_file_is_left_to_the_checked_reader(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    text = (folder / "w001.csv").read_text()
    for name, variant in _variants(text).items():
        path = tmp_path / "v.csv"
        path.write_bytes(variant.encode("utf-8"))
        assert _plain_values(path, None) is None, name
    other = tmp_path / "w001.txt"  # a name that is not .csv or .csv.gz
    other.write_text(text)
    assert _plain_values(other, None) is None
    plain_named_gz = tmp_path / "p.csv.gz"
    plain_named_gz.write_text(text)
    assert _plain_values(plain_named_gz, None) is None
    assert _plain_values(tmp_path / "missing.csv", None) is None


def test_spaces_after_commas_still_read_the_same_numbers(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    spaced = tmp_path / "spaced.csv"
    spaced.write_text((folder / "w001.csv").read_text().replace(",", ", "))
    a, b = read_trajectory(folder / "w001.csv", cache=False), read_trajectory(spaced, cache=False)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.time_s, b.time_s)


def test_a_gzip_file_of_two_members_is_read_by_the_checked_reader_the_same(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    data = (folder / "w001.csv").read_bytes()
    split = tmp_path / "two.csv.gz"
    split.write_bytes(gzip.compress(data[:5000], mtime=0) + gzip.compress(data[5000:], mtime=0))
    assert _plain_values(split, None) is None
    a, b = read_trajectory(folder / "w001.csv", cache=False), read_trajectory(split, cache=False)
    np.testing.assert_array_equal(a.positions, b.positions)
