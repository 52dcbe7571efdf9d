"""The figures drawn in worker processes: the same files as drawn in one process, every file
announced once, and a figure's error raised with nothing written."""

from __future__ import annotations

import filecmp

import numpy as np
import pytest

import analysis.figures as fig
from analysis.output import write_outputs
from analysis.pipeline import run_analysis
from analysis.testing import simulate_study
from analysis.workers import can_fork
from stimuli.checks import ParameterError


@pytest.fixture(scope="module")
def analysis(tmp_path_factory, small_set, small_set_dir):
    root = tmp_path_factory.mktemp("workers")
    simulate_study(root / "ratings", small_set.ids, {"happy:sad": np.linspace(-1.5, 1.5, 8)},
                   observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    return run_analysis(root / "ratings", small_set_dir, n_components=3, n_permutations=0,
                        progress=False, predict_dir=small_set_dir)


def test_workers_draw_the_same_files(analysis, tmp_path):
    """In one process, and in two workers with SVG copies (which the workers are told of)."""
    announced = {1: [], 2: []}
    for workers, formats in ((1, ()), (2, ("svg",))):
        with fig.figure_options(formats, on_written=announced[workers].append):
            write_outputs(analysis, tmp_path / f"w{workers}", workers=workers)
    one, two = tmp_path / "w1", tmp_path / "w2"
    names = sorted(p.name for p in (one / "figures").iterdir())
    assert "axis_happy_walkers.gif" in names and not any(n.endswith(".svg") for n in names)
    copies = sorted(p.name for p in (two / "figures").glob("*.svg"))
    assert copies == sorted(n.replace(".png", ".svg") for n in names if n.endswith(".png"))
    match, mismatch, errors = filecmp.cmpfiles(one / "figures", two / "figures", names,
                                               shallow=False)
    assert match == names and not mismatch and not errors
    said = " Each PNG figure is also written as SVG, with the same name, for print."
    report = (two / "report.html").read_text(encoding="utf-8")
    assert said in report
    assert (one / "report.html").read_text(encoding="utf-8") == report.replace(said, "")
    assert sorted(p.name for p in announced[1]) == names  # each file once, where it was written
    assert sorted(p.name for p in announced[2]) == sorted(names + copies)
    assert all(p.parent.name == "figures" for p in announced[2])


@pytest.mark.parametrize("workers", [1, 2])
def test_a_figures_error_is_raised_and_nothing_written(analysis, tmp_path, monkeypatch, workers):
    def refuse(result, path):
        raise ParameterError("panel_px", "{The} must be at least 32, but got 8.")

    monkeypatch.setattr(fig, "axis_loadings", refuse)  # inherited by the forked workers
    with pytest.raises(ParameterError, match=r"^The 'panel_px' parameter must be at least 32, "
                                             r"but got 8\.$") as caught:
        write_outputs(analysis, tmp_path / "out", workers=workers, animations=False)
    assert caught.value.parameter == "panel_px"
    assert (caught.value.__cause__ is not None) == (workers > 1 and can_fork())
    assert list(tmp_path.iterdir()) == []  # neither the output nor its hidden partial folder


@pytest.mark.skipif(not can_fork(), reason="worker processes are forked on Linux only")
def test_a_killed_figure_worker_is_an_error_line_and_nothing_is_written(
        analysis, small_set_dir, tmp_path, monkeypatch, capsys):
    """analysis run whose figure worker is killed (SIGKILL, as the out-of-memory killer does):
    'error: …' and status 1, not a traceback, and no output folder or hidden partial one."""
    import os
    import signal

    from analysis.cli import main

    parent = os.getpid()

    def killed(result, path):
        if os.getpid() != parent:  # never this test's own process
            os.kill(os.getpid(), signal.SIGKILL)
        raise AssertionError("drawn in the test's process")

    monkeypatch.setattr(fig, "axis_loadings", killed)  # inherited by the forked workers
    monkeypatch.setattr("analysis.workers.default_workers", lambda: 2)
    ratings = analysis.ratings.folder
    status = main(["run", "--ratings", str(ratings), "--walkers", str(small_set_dir),
                   "--out", str(tmp_path / "out"), "--components", "3", "--permutations", "0",
                   "--no-animations"])
    err = capsys.readouterr().err
    assert status == 1
    assert "error: a worker process ended before it finished its job (after " in err
    assert "it was killed by a signal" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []
