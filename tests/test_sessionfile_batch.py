"""Session files read together (analysis.sessionfile.iter_sessions): every file gets the frame and
the message it gets when read alone, whatever files come before or after it and however the files
fall into chunks; read_ratings still reports the first problem in file order, a file's cells and its
sidecar in turn."""

from __future__ import annotations

import json
import logging

import numpy as np
import pandas as pd
import pytest
from test_analysis_ratings import CORRUPTIONS, _rewrite, _set

from analysis import sessionfile
from analysis.ratings import RatingsError, read_ratings
from analysis.sessionfile import iter_sessions, read_session
from analysis.testing import write_session
from experiment.formats import REQUIRED_COLUMNS as SESSION_COLUMNS

IDS = ["w001", "w002", "w003", "w004"]
ORDER = ["w003", "w001", "w004", "w002"]


def _session(folder, observer, session=1, view=0, ids=ORDER, ratings=(1, 2, 3, 4), **options):
    return write_session(folder, observer=observer, scale="happy:sad", session=session,
                         viewpoint_deg=view, walker_ids=list(ids), ratings=list(ratings),
                         simulated=False, **options)


def _append(path, text):
    with open(path, "a", encoding="utf-8", newline="") as handle:
        handle.write(text)


def _mixed_study(folder):
    """Files of every kind that is read: ordinary, with extra columns, header only, torn (three
    ways), unterminated but complete, and an empty rating."""
    paths = [_session(folder, "A", ratings=(1, 6, 3, 4)),
             _session(folder, "A", 2, 30, ratings=(2, float("nan"), 5, 1))]
    extra = _session(folder, "B")
    _rewrite(extra, lambda rows: [r.append("x" if i else "note") for i, r in enumerate(rows)])
    header_only = _session(folder, "C", ids=[], ratings=[], planned=ORDER)
    torn = _session(folder, "D", ids=ORDER[:3], ratings=(1, 2, 3), planned=ORDER)
    _append(torn, "D,happy:sad,1,0,4,w0")  # a crash while trial 4 was written
    unterminated = _session(folder, "E", sidecar=False)
    unterminated.write_bytes(unterminated.read_bytes().rstrip(b"\n"))
    bad_last = _session(folder, "F", sidecar=False)  # an unterminated last row failing a check
    _rewrite(bad_last, _set(4, "rating", "9"))
    bad_last.write_bytes(bad_last.read_bytes().rstrip(b"\n"))
    cut = _session(folder, "G")  # the experiment's file: an unterminated last row is torn
    cut.write_bytes(cut.read_bytes().rstrip(b"\n"))
    only_torn = _session(folder, "H", ids=ORDER[:1], ratings=(5,), planned=ORDER, sidecar=False)
    _rewrite(only_torn, _set(1, "rating", "0"))
    only_torn.write_bytes(only_torn.read_bytes().rstrip(b"\n"))
    return [*paths, extra, header_only, torn, unterminated, bad_last, cut, only_torn]


def _same(first: pd.DataFrame, second: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(first, second, check_dtype=True, check_index_type=True)
    assert list(first.dtypes) == list(second.dtypes)
    assert first.attrs == second.attrs


@pytest.mark.parametrize("chunk_rows", [1, 10, sessionfile.CHUNK_ROWS])
def test_files_read_together_read_as_each_alone(tmp_path, monkeypatch, chunk_rows, caplog):
    """However the files fall into chunks, each frame is the one-file frame, with its torn line,
    its lines and the values planted in it."""
    paths = _mixed_study(tmp_path)
    alone = [read_session(p, IDS) for p in paths]
    monkeypatch.setattr(sessionfile, "CHUNK_ROWS", chunk_rows)
    caplog.set_level(logging.WARNING, logger="analysis.sessionfile")
    caplog.clear()
    together = list(iter_sessions(paths, IDS))
    assert len(together) == len(paths)
    for one, batch in zip(alone, together):
        _same(one, batch)
    assert together[0]["rating"].tolist() == [1, 6, 3, 4]
    assert together[0]["walker_id"].tolist() == ORDER
    assert together[1]["rating"].isna().tolist() == [False, True, False, False]
    assert together[1]["line"].tolist() == [2, 3, 4, 5]
    assert together[1]["source"].unique().tolist() == [str(paths[1])]
    assert together[3].empty and together[3].attrs["observer"] == "C"
    torn = [None if f.attrs["torn"] is None else f.attrs["torn"].line for f in together]
    assert torn == [None, None, None, None, 5, None, 5, 5, 2]
    assert [len(f) for f in together] == [4, 4, 4, 0, 3, 4, 3, 3, 0]
    assert together[6].attrs["torn"].problem == "rating: 9 is outside the allowed range [1, 6]"
    assert together[8].attrs["torn"].problem == "rating: 0 is outside the allowed range [1, 6]"
    # The warnings come in file order, as file by file.
    warned = [r.getMessage() for r in caplog.records]
    assert [m.split(": ")[0].split(" holds")[0] for m in warned] == [
        str(paths[k]) for k in (3, 4, 6, 7, 8, 8)]


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_a_bad_file_among_others_keeps_its_message(tmp_path, kind):
    """A corrupted file between good ones, and before another corrupted one: the files before it
    are read, then its own message comes, the one it gets alone."""
    change, message = CORRUPTIONS[kind]
    good = [_session(tmp_path, o) for o in ("B", "E")]
    bad = _session(tmp_path, "A")
    _rewrite(bad, change)
    later = _session(tmp_path, "D")
    _rewrite(later, _set(1, "rating", "9"))
    with pytest.raises(RatingsError) as alone:
        read_session(bad, IDS)
    frames = iter_sessions([*good, bad, later, good[0]], IDS)
    assert [len(next(frames)) for _ in good] == [4, 4]
    with pytest.raises(RatingsError, match=message) as together:
        next(frames)
    assert str(together.value) == str(alone.value)
    assert str(together.value).startswith(str(bad))


def test_bad_cells_of_two_files_in_one_chunk(tmp_path):
    """Each file of a chunk is checked against its own first row and counts its own lines."""
    first, second = _session(tmp_path, "A"), _session(tmp_path, "B")
    _rewrite(first, _set(3, "observer", "Z"))
    _rewrite(second, _set(2, "rating", "0"))
    expected = [f"{first}, line 4, column 'observer': 'Z' differs from 'A' on line 2; a session "
                "has one observer",
                f"{second}, line 3, column 'rating': 0 is outside the allowed range [1, 6]"]
    good = _session(tmp_path, "X")
    for path, message in zip((first, second), expected):
        frames = iter_sessions([good, path, first, second], IDS)
        assert len(next(frames)) == 4
        with pytest.raises(RatingsError) as info:
            next(frames)
        assert str(info.value) == message


def test_read_ratings_reports_the_first_problem_in_file_order(tmp_path):
    """A file's cells are checked before its sidecar is compared with them, and both before the
    next file, as when the files were read one by one."""
    a, b = _session(tmp_path, "A"), _session(tmp_path, "B")
    _rewrite(b, _set(2, "rating", "0"))
    sidecar = a.with_suffix(".json")
    document = json.loads(sidecar.read_text())
    document["walker_ids"] = document["walker_ids"][::-1]
    sidecar.write_text(json.dumps(document))
    with pytest.raises(RatingsError, match=r"sub-A_.*_beh.csv, line 2, column 'walker_id': 'w003' "
                                           r"is trial 1, but the sidecar .* plans 'w002'"):
        read_ratings(tmp_path, IDS)
    _rewrite(a, _set(1, "rating", "7"))
    with pytest.raises(RatingsError, match=r"sub-A_.*_beh.csv, line 2, column 'rating': 7 is "
                                           r"outside the allowed range \[1, 6\]"):
        read_ratings(tmp_path, IDS)


def test_many_files_in_chunks(tmp_path, monkeypatch):
    """Sixty sessions over several chunks: every trial read once, in file order."""
    rng = np.random.default_rng(3)
    paths, planted = [], []
    for k in range(20):
        for session, view in ((1, 0), (2, 30), (3, 90)):
            order = list(rng.permutation(IDS))
            ratings = rng.integers(1, 7, size=4).tolist()
            paths.append(_session(tmp_path, f"S{k:02d}", session, view, ids=order,
                                  ratings=ratings))
            planted.append((order, ratings))
    monkeypatch.setattr(sessionfile, "CHUNK_ROWS", 25)
    frames = list(iter_sessions(paths, IDS))
    assert [(f["walker_id"].tolist(), f["rating"].astype(int).tolist()) for f in frames] == \
        planted
    assert all(f["source"].iloc[0] == str(p) for f, p in zip(frames, paths))
    assert SESSION_COLUMNS[:6] == tuple(frames[0].columns[2:8])
