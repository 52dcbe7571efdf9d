"""A walker set read lazily: walkers.csv and the files' presence now, each trajectory when used."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.walkerset import (
    Walker,
    WalkerSet,
    WalkerSetError,
    read_walker_set,
    write_walker_set,
)


def test_a_lazy_set_holds_the_same_walkers(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set", compress=True)
    lazy, eager = read_walker_set(folder, lazy=True), read_walker_set(folder)
    assert len(lazy) == len(eager) == 8 and lazy.ids == eager.ids and lazy.path == folder
    for a, b in zip(lazy, eager):
        assert a.walker_id == b.walker_id
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.time_s, b.time_s)
    np.testing.assert_array_equal(lazy["w003"].positions, eager["w003"].positions)
    with pytest.raises(KeyError, match="No walker 'x9' in this set"):
        lazy["x9"]


def test_a_lazy_set_refuses_a_missing_file_at_once_and_a_bad_one_when_used(tmp_path, small_set):
    folder = write_walker_set(small_set, tmp_path / "set")
    (folder / "w002.csv").unlink()
    with pytest.raises(WalkerSetError, match=r"walkers\.csv, line 3, column 'walker_id': walker "
                                             r"'w002' has no trajectory file"):
        read_walker_set(folder, lazy=True)
    folder = write_walker_set(small_set, tmp_path / "other")
    lines = (folder / "w004.csv").read_text().splitlines()
    lines[5] = lines[5].replace(",", ",abc,", 1).rsplit(",", 1)[0]
    (folder / "w004.csv").write_text("\n".join(lines) + "\n")
    lazy = read_walker_set(folder, lazy=True)
    with pytest.raises(WalkerSetError, match=r"w004\.csv, line 6, column 'head_x': 'abc' is not a "
                                             "number"):
        list(lazy)


def test_files_must_match_the_attributes(small_set, tmp_path):
    with pytest.raises(ValueError, match="must name the same unique walker ids; attributes have "
                                         "8, files 1"):
        WalkerSet.from_files(small_set.attributes, {"w001": tmp_path / "w001.csv"})


def test_a_trajectory_read_again_is_the_same_and_its_own(tmp_path, small_set):
    from stimuli.walkerset import read_trajectory

    folder = write_walker_set(small_set, tmp_path / "set")
    first, again = read_trajectory(folder / "w001.csv"), read_trajectory(folder / "w001.csv")
    np.testing.assert_array_equal(first.positions, again.positions)
    again.positions[0, 0, 0] += 1000.0  # a copy: the next read is unchanged
    np.testing.assert_array_equal(read_trajectory(folder / "w001.csv").positions,
                                  first.positions)
    text = (folder / "w001.csv").read_text()  # the same size, another number: read anew
    lines = text.splitlines()
    cells = lines[1].split(",")
    cells[1] = cells[1][:-1] + ("1" if cells[1][-1] != "1" else "2")
    lines[1] = ",".join(cells)
    (folder / "w001.csv").write_text("\n".join(lines) + "\n")
    changed = read_trajectory(folder / "w001.csv")
    assert changed.positions[0, 0, 0] != first.positions[0, 0, 0]


def test_a_set_too_large_for_the_cache_keeps_only_its_first_walker_there(tmp_path, small_set,
                                                                         monkeypatch):
    import stimuli.walkerset as walkerset

    folder = write_walker_set(small_set, tmp_path / "set")
    monkeypatch.setattr(walkerset, "_PARSED", type(walkerset._PARSED)())
    monkeypatch.setattr(walkerset, "_PARSED_SIZE", [0])
    one = walkerset._array_bytes(small_set["w001"])
    monkeypatch.setattr(walkerset, "PARSED_CACHE_BYTES", 8 * one - 1)  # 8 walkers do not fit
    first = read_walker_set(folder)
    assert len(walkerset._PARSED) == 1
    monkeypatch.setattr(walkerset, "PARSED_CACHE_BYTES", 8 * one)
    walkerset._PARSED.clear()
    again = read_walker_set(folder)
    assert len(walkerset._PARSED) == 8
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.positions, b.positions)


def test_a_set_whose_first_walker_is_short_keeps_what_fits_for_the_next_read(tmp_path, small_set,
                                                                            monkeypatch):
    """The first walker says 8 would fit, but the later ones are four times longer: the walkers
    that fit beside each other are kept, the first that does not is not (it would push out
    those before it) and no later one is hashed or kept, so a second read finds the three kept."""
    import stimuli.walkerset as walkerset

    walkers = list(small_set)
    short = Walker(walkers[0].walker_id, walkers[0].time_s[:100], walkers[0].positions[:100])
    longer = [Walker(w.walker_id, np.concatenate([w.time_s + k * 100.0 for k in range(4)]),
                     np.concatenate([w.positions] * 4)) for w in walkers[1:]]
    folder = write_walker_set(WalkerSet(small_set.attributes, [short, *longer]), tmp_path / "set")
    monkeypatch.setattr(walkerset, "_PARSED", type(walkerset._PARSED)())
    monkeypatch.setattr(walkerset, "_PARSED_SIZE", [0])
    sizes = [walkerset._array_bytes(w) for w in [short, *longer]]
    limit = sizes[0] + sizes[1] + sizes[2] + sizes[3] // 2  # 8 short ones would fit; 3 fit
    assert 8 * sizes[0] <= limit
    monkeypatch.setattr(walkerset, "PARSED_CACHE_BYTES", limit)
    parsed, hashed = [], []
    monkeypatch.setattr(walkerset, "_plain_values",
                        lambda path, raw, plain=walkerset._plain_values:
                        parsed.append(path.name) or plain(path, raw))
    monkeypatch.setattr(walkerset, "_content_key",
                        lambda raw, key=walkerset._content_key: hashed.append(1) or key(raw))
    first = read_walker_set(folder)
    assert len(parsed) == 8 and len(hashed) == 4  # the fourth was hashed, found too long
    assert walkerset._PARSED_SIZE[0] == sum(sizes[:3]) <= limit
    parsed.clear()
    again = read_walker_set(folder)
    assert parsed == [f"w{k:03d}.csv" for k in range(4, 9)]  # the first three came from the cache
    for a, b, c in zip(first, again, [short, *longer]):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_allclose(a.positions, c.positions, rtol=0, atol=5e-4)  # as written
