"""``python -m stimuli fit`` and ``render``: outputs, printed summary, refusals and messages."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from stimuli.cli import main
from stimuli.skeleton import COEFFICIENT_COLUMNS
from stimuli.space import EigenwalkerSpace
from stimuli.testing import example_coefficients
from stimuli.vector import make_vector, write_walker_vector


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, small_set_dir):
    out = tmp_path_factory.mktemp("fit") / "model"
    assert main(["fit", str(small_set_dir), "--out", str(out), "--components", "5"]) == 0
    return out


def test_fit_writes_the_three_files(fitted, small_set):
    table = pd.read_csv(fitted / "linear_walkers.csv")
    assert list(table.columns) == ["walker_id", "frequency_hz", "residual_power",
                                   *COEFFICIENT_COLUMNS]
    assert list(table["walker_id"]) == small_set.ids
    assert table["residual_power"].between(0, 0.01).all()
    space = EigenwalkerSpace.load(fitted / "eigenwalkers.npz")
    assert space.n_components_ == 5 and list(space.walker_ids_) == small_set.ids
    summary = json.loads((fitted / "summary.json").read_text())
    assert summary["n_walkers"] == 8 and summary["n_components"] == 5
    assert summary["cumulative_explained_variance"][-1] == pytest.approx(
        space.explained_variance_ratio_.sum(), abs=1e-6)
    assert summary["residual_power_max"] == pytest.approx(table["residual_power"].max())
    assert summary["space_checksum"] == space.checksum()
    assert not list(fitted.glob("*.partial"))


def test_fit_prints_a_table(tmp_path, small_set_dir, capsys):
    main(["fit", str(small_set_dir), "--out", str(tmp_path / "m"), "--components", "0.9"])
    out = capsys.readouterr().out
    assert "8 walkers from" in out and "residual power of the Fourier fit: median" in out
    assert "component  variance  cumulative" in out


def test_fit_refuses_to_overwrite(fitted, small_set_dir, capsys):
    before = (fitted / "summary.json").read_bytes()
    assert main(["fit", str(small_set_dir), "--out", str(fitted)]) == 1
    err = capsys.readouterr().err
    assert (f"{fitted} is not empty; choose a new output folder (or pass --overwrite to replace "
            "the output of an earlier 'eigenwalkers fit' there)") in err
    assert (fitted / "summary.json").read_bytes() == before


def test_fit_overwrite_replaces(tmp_path, small_set_dir):
    out = tmp_path / "m"
    main(["fit", str(small_set_dir), "--out", str(out), "--components", "3"])
    main(["fit", str(small_set_dir), "--out", str(out), "--components", "4", "--overwrite"])
    assert json.loads((out / "summary.json").read_text())["n_components"] == 4


def test_fit_bad_components(tmp_path, small_set_dir, capsys):
    assert main(["fit", str(small_set_dir), "--out", str(tmp_path / "m"),
                 "--components", "50"]) == 1
    assert "allowed range is [1, 7], but got 50" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
    with pytest.raises(SystemExit):
        main(["fit", str(small_set_dir), "--out", str(tmp_path / "m"), "--components", "-2"])
    assert "expected a whole number" in capsys.readouterr().err


def test_fit_bad_set(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "nothing"), "--out", str(tmp_path / "m")]) == 1
    assert "is not a folder" in capsys.readouterr().err


def test_render_walker_from_set(tmp_path, small_set_dir, capsys):
    out = tmp_path / "w.png"
    assert main(["render", "--walkers", str(small_set_dir), "--walker", "w002", "--out", str(out),
                 "--azimuth", "90", "--time", "0.3"]) == 0
    assert out.exists() and "w002, azimuth 90°" in capsys.readouterr().out


def test_render_mean_and_component(tmp_path, fitted, capsys):
    assert main(["render", "--space", str(fitted / "eigenwalkers.npz"), "--out",
                 str(tmp_path / "m.gif"), "--fps", "10", "--size", "96"]) == 0
    assert main(["render", "--space", str(fitted / "eigenwalkers.npz"), "--component", "2",
                 "--alpha", "-2", "--style", "sticks", "--out", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert "mean walker" in out and "eigenwalker 2, -2 SD" in out
    assert main(["render", "--space", str(fitted / "eigenwalkers.npz"), "--component", "9",
                 "--out", str(tmp_path / "x.png")]) == 1
    assert "--component must lie in [1, 5], got 9" in capsys.readouterr().err


def test_render_vector_file(tmp_path, capsys):
    path = write_walker_vector(tmp_path / "v.json", make_vector(example_coefficients(), 1.0),
                               label="planted")
    assert main(["render", "--vector", str(path), "--out", str(tmp_path / "v.gif"),
                 "--duration", "0.4", "--scramble", "3", "--inverted"]) == 0
    assert "planted, scrambled" in capsys.readouterr().out


def test_render_needs_exactly_one_source(tmp_path, small_set_dir, fitted, capsys):
    assert main(["render", "--out", str(tmp_path / "a.png")]) == 1
    assert main(["render", "--walkers", str(small_set_dir), "--space",
                 str(fitted / "eigenwalkers.npz"), "--out", str(tmp_path / "a.png")]) == 1
    assert capsys.readouterr().err.count("Give exactly one of --walkers") == 2


def test_render_unknown_walker_and_existing_file(tmp_path, small_set_dir, capsys):
    assert main(["render", "--walkers", str(small_set_dir), "--walker", "zz",
                 "--out", str(tmp_path / "a.png")]) == 1
    assert "--walker: No walker 'zz'" in capsys.readouterr().err
    (tmp_path / "b.png").write_bytes(b"keep")
    assert main(["render", "--walkers", str(small_set_dir), "--out", str(tmp_path / "b.png")]) == 1
    assert "exists; choose a new file name" in capsys.readouterr().err
    assert (tmp_path / "b.png").read_bytes() == b"keep"


def test_module_entry_point_help():
    for command in ([], ["fit"], ["render"]):
        result = subprocess.run([sys.executable, "-m", "stimuli", *command, "--help"],
                                capture_output=True, text=True)
        assert result.returncode == 0 and "usage: python -m stimuli" in result.stdout


def test_walker_vector_from_fit_equals_table(fitted):
    table = pd.read_csv(fitted / "linear_walkers.csv")
    space = EigenwalkerSpace.load(fitted / "eigenwalkers.npz")
    from stimuli.linear import vectors_from_table

    np.testing.assert_allclose(space.transform(vectors_from_table(table)), space.scores_,
                               atol=1e-5)


@pytest.mark.parametrize("value", ["1.0", "0", "-2", "abc", "1.5"])
def test_components_values_refused(tmp_path, small_set_dir, capsys, value):
    with pytest.raises(SystemExit):
        main(["fit", str(small_set_dir), "--out", str(tmp_path / "m"), "--components", value])
    assert "--components: expected a whole number" in capsys.readouterr().err


def test_negative_seed_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["make-default", "--out", str(tmp_path / "d"), "--seed", "-1"])
    assert "--seed: expected a whole number from 0 to 4294967295, got -1" in capsys.readouterr().err


def test_render_space_that_is_not_npz(tmp_path, capsys):
    other = tmp_path / "axes.json"
    other.write_text("{}")
    assert main(["render", "--space", str(other), "--out", str(tmp_path / "a.png")]) == 1
    assert "expected the .npz file that 'eigenwalkers fit' writes" in capsys.readouterr().err


def test_fit_a_small_set_keeps_fewer_components(tmp_path, small_set_dir, caplog):
    assert main(["fit", str(small_set_dir), "--out", str(tmp_path / "m")]) == 0
    assert json.loads((tmp_path / "m" / "summary.json").read_text())["n_components"] == 7
    assert "Only 8 walkers: keeping 7 eigenwalkers instead of the default 15" in caplog.text


def test_render_refuses_an_unknown_suffix_and_an_existing_file(tmp_path, small_set_dir, capsys):
    assert main(["render", "--walkers", str(small_set_dir), "--out", str(tmp_path / "a.jpg")]) == 1
    assert ("--out " + str(tmp_path / "a.jpg") + ": the suffix chooses the format, one of .png, "
            ".gif, .mp4, .svg, .pdf; got '.jpg'") in capsys.readouterr().err
    (tmp_path / "b.gif").write_bytes(b"keep")
    assert main(["render", "--walkers", str(small_set_dir), "--out", str(tmp_path / "b.gif")]) == 1
    assert "exists; choose a new file name (or pass --overwrite)" in capsys.readouterr().err


def test_import_names_a_pattern_that_matched_nothing(tmp_path, capsys):
    assert main(["import", "bvh", str(tmp_path / "nosuch" / "*.bvh"), "--out",
                 str(tmp_path / "x")]) == 1
    assert "*.bvh: file not found (a shell pattern that matched no file?)" in (
        capsys.readouterr().err)


def test_merge_combines_sets_and_refuses_duplicate_ids(tmp_path, small_set, capsys):
    from stimuli.testing import example_walker_set
    from stimuli.walkerset import WalkerSet, read_walker_set, write_walker_set

    first = write_walker_set(small_set, tmp_path / "a")
    other = example_walker_set(3, seed=5)
    renamed = other.attributes.assign(walker_id=["x1", "x2", "x3"], note="extra column")
    walkers = [type(w)(f"x{i + 1}", w.time_s, w.positions) for i, w in enumerate(other)]
    second = write_walker_set(WalkerSet(renamed, walkers), tmp_path / "b")
    assert main(["merge", str(first), str(second), "--out", str(tmp_path / "ab")]) == 0
    assert "wrote 11 walkers from 2 sets" in capsys.readouterr().out
    merged = read_walker_set(tmp_path / "ab")
    assert merged.ids == [*small_set.ids, "x1", "x2", "x3"]
    assert list(merged.attributes["note"]) == [""] * 8 + ["extra column"] * 3
    assert main(["merge", str(first), str(first), "--out", str(tmp_path / "aa")]) == 1
    assert "Walker id 'w001' is in both" in capsys.readouterr().err
    assert not (tmp_path / "aa").exists()


@pytest.mark.parametrize("argv, message", [
    (["--out", "w.gif", "--duration", "-1"], "--duration must be a positive number of seconds, "
                                             "got -1."),
    (["--out", "w.gif", "--duration", "nan"], "--duration must be a positive number of seconds"),
    (["--out", "w.png", "--time", "nan"], "--time must be a finite number of seconds, got nan."),
    (["--out", "w.gif", "--fps", "60"], "Invalid value for --fps. Allowed range is [1, 50], but got "
                                        "60"),
])
def test_render_refuses_bad_times(tmp_path, small_set_dir, capsys, argv, message):
    argv = [a if a not in ("w.gif", "w.png") else str(tmp_path / a) for a in argv]
    assert main(["render", "--walkers", str(small_set_dir), *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_render_refuses_a_vector_without_gait_frequency(tmp_path, capsys):
    vector = make_vector(example_coefficients(), 1.0)
    path = write_walker_vector(tmp_path / "v.json", vector)
    document = json.loads(path.read_text())
    document["vector"][-1] = 0.0
    path.write_text(json.dumps(document))
    assert main(["render", "--vector", str(path), "--out", str(tmp_path / "v.gif")]) == 1
    assert (f"{path}: the walker's gait frequency (entry 225 of 'vector', 100 × ω) is 0 Hz; a "
            "walker needs a positive gait frequency.") in capsys.readouterr().err
    assert not (tmp_path / "v.gif").exists()


def test_viewer_refuses_a_negative_number_of_eigenwalkers(tmp_path, small_set_dir, capsys):
    with pytest.raises(SystemExit):
        main(["viewer", "--walkers", str(small_set_dir), "--out", str(tmp_path / "v.html"),
              "--eigenwalkers", "-1"])
    assert ("argument --eigenwalkers: expected a whole number ≥ 0, got -1"
            in capsys.readouterr().err)
    assert not (tmp_path / "v.html").exists()


def test_viewer_refuses_more_eigenwalker_sliders_than_the_space_has(tmp_path, small_set_dir,
                                                                   capsys):
    assert main(["viewer", "--walkers", str(small_set_dir), "--out", str(tmp_path / "v.html"),
                 "--components", "3", "--eigenwalkers", "1000000"]) == 1
    assert ("--eigenwalkers 1000000: the space has 3 eigenwalkers, so 0 to 3 can have sliders"
            in capsys.readouterr().err)
    assert not (tmp_path / "v.html").exists()
    assert main(["viewer", "--walkers", str(small_set_dir), "--out", str(tmp_path / "v.html"),
                 "--components", "3", "--eigenwalkers", "3"]) == 0


def test_every_option_of_every_command_has_help():
    """--help explains every option of the three command lines (16.15: --schedule had none)."""
    import argparse

    from analysis.cli import build_parser as analysis_parser
    from experiment.cli import build_parser as experiment_parser
    from stimuli.cli import build_parser as stimuli_parser

    missing = []
    for build in (stimuli_parser, experiment_parser, analysis_parser):
        parser = build()
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        for name, command in commands.choices.items():
            missing += [f"{parser.prog} {name} {'/'.join(action.option_strings) or action.dest}"
                        for action in command._actions if not action.help]
    assert missing == []


def test_render_vector_stills(tmp_path, small_set_dir, capsys):
    """--out .svg and .pdf draw a still with vector dots, at --time; --overwrite replaces what
    render wrote and nothing else."""
    for suffix, head in ((".svg", b"<?xml"), (".pdf", b"%PDF-")):
        out = tmp_path / f"w{suffix}"
        assert main(["render", "--walkers", str(small_set_dir), "--out", str(out), "--time",
                     "0.3"]) == 0
        assert f"wrote {out}: w001, azimuth 0°" in capsys.readouterr().out
        assert out.read_bytes().startswith(head)
        assert main(["render", "--walkers", str(small_set_dir), "--out", str(out)]) == 1
        assert "exists; choose a new file name (or pass --overwrite)" in capsys.readouterr().err
        assert main(["render", "--walkers", str(small_set_dir), "--out", str(out),
                     "--overwrite"]) == 0
        capsys.readouterr()
        other = tmp_path / f"notes{suffix}"
        other.write_text("my notes")
        assert main(["render", "--walkers", str(small_set_dir), "--out", str(other),
                     "--overwrite"]) == 1
        assert other.read_text() == "my notes"
        assert "Traceback" not in capsys.readouterr().err
    assert b"<svg" in (tmp_path / "w.svg").read_bytes()[:1024]


@pytest.mark.parametrize("suffix", [".svg", ".pdf", ".png"])
def test_render_refuses_a_duration_for_a_still(tmp_path, small_set_dir, capsys, suffix):
    out = tmp_path / f"w{suffix}"
    assert main(["render", "--walkers", str(small_set_dir), "--out", str(out), "--duration",
                 "2"]) == 1
    err = capsys.readouterr().err
    assert (f"--duration 2 makes an animation, but --out {out} is a still (.png, .svg, .pdf: one "
            "frame, chosen with --time); give --out a .gif or .mp4 name, or leave out "
            "--duration.") in err
    assert list(tmp_path.iterdir()) == []
