"""One output check and one folder writer for every command (16.10, 16.11, 16.12).

An output is never an input or inside one; ``--overwrite`` replaces only what the same command
wrote; a folder is written whole; what a killed run leaves behind is cleaned up by the next run.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from stimuli.cli import main as stimuli_main
from stimuli.outputs import (
    Manifest,
    check_output_file,
    check_output_folder,
    clean_stale,
    is_picture,
    leftovers,
    write_folder,
)

ROOT = Path(__file__).resolve().parents[1]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# ----------------------------------------------------------------------------------------------
# The checks

def test_an_output_is_never_an_input_or_inside_one(tmp_path):
    data = tmp_path / "set"
    data.mkdir()
    (data / "walkers.csv").write_text("walker_id\n")
    with pytest.raises(ValueError, match=r"^--out .*set is the input .*set; write the output "):
        check_output_folder(data, inputs=(data,))
    with pytest.raises(ValueError, match=r"lies inside the input folder .*set; write the output "
                                         r"outside the data it is made from"):
        check_output_folder(data / "model", inputs=(data,))
    with pytest.raises(ValueError, match=r"^--out .* holds the input .*set; write the output to a "
                                         r"folder of its own"):
        check_output_folder(tmp_path, inputs=(data,))
    with pytest.raises(ValueError, match=r"^--out .*walkers.csv is the input .*walkers.csv"):
        check_output_file(data / "walkers.csv", inputs=(data / "walkers.csv",))
    with pytest.raises(ValueError, match=r"lies inside the input folder"):
        check_output_file(data / "viewer.html", inputs=(data, None))
    assert check_output_file(tmp_path / "viewer.html", inputs=(data,)) == tmp_path / "viewer.html"


def test_an_existing_file_is_replaced_only_if_the_command_wrote_it(tmp_path):
    picture = tmp_path / "w.png"
    picture.write_text("not a picture")
    with pytest.raises(FileExistsError, match=r"w.png exists; choose a new file name \(or pass "
                                              r"--overwrite\)"):
        check_output_file(picture, recognise=lambda p: is_picture(p, ".png"))
    with pytest.raises(FileExistsError, match=r"^--overwrite refused: .*w.png was not written by "
                                              r"'render' \(it is not a file of the kind it "
                                              r"writes\)"):
        check_output_file(picture, overwrite=True, recognise=lambda p: is_picture(p, ".png"),
                          what="'render'")
    picture.write_bytes(b"\x89PNG\r\n\x1a\n...")
    assert check_output_file(picture, overwrite=True, recognise=lambda p: is_picture(p, ".png"))
    with pytest.raises(FileExistsError, match=r"already exists; a schedule is never overwritten. "
                                              r"Choose another --out file"):
        check_output_file(picture, overwrite=True, kind="a schedule")


@pytest.mark.parametrize("suffix, head, expected", [
    (".png", b"\x89PNG\r\n\x1a\n", True), (".gif", b"GIF89a", True), (".mp4", b"\0\0\0 ftypisom", True),
    (".png", b"GIF89a", False), (".gif", b"walker_id,sex\n", False), (".jpg", b"\xff\xd8", False),
])
def test_is_picture(tmp_path, suffix, head, expected):
    path = tmp_path / f"a{suffix}"
    path.write_bytes(head + b"rest")
    assert is_picture(path, suffix) is expected


# ----------------------------------------------------------------------------------------------
# The commands (16.10: fit and viewer damaged files with --overwrite; 16.11: fit into the set)

def test_fit_never_writes_into_its_walker_set(small_set_dir, capsys):
    before = _snapshot(small_set_dir)
    for out in (small_set_dir, small_set_dir / "model"):
        assert stimuli_main(["fit", str(small_set_dir), "--out", str(out), "--components",
                             "3"]) == 1
        assert f"--out {out}" in capsys.readouterr().err
    assert _snapshot(small_set_dir) == before


def test_fit_overwrite_replaces_only_an_earlier_fit(tmp_path, small_set_dir, capsys):
    out = tmp_path / "model"
    fit = ["fit", str(small_set_dir), "--out", str(out), "--components", "3"]
    assert stimuli_main(fit) == 0
    listed = json.loads((out / "fit-run.json").read_text())
    assert listed["format"] == "eigenwalkers-fit-run"
    assert listed["files"] == ["eigenwalkers.npz", "linear_walkers.csv", "summary.json"]
    assert stimuli_main([*fit[:-1], "4", "--overwrite"]) == 0  # an earlier fit: replaced
    assert json.loads((out / "summary.json").read_text())["n_components"] == 4
    capsys.readouterr()

    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    assert stimuli_main([*fit, "--overwrite"]) == 1
    assert (f"--overwrite refused: --out {out} holds what the earlier fit did not write (not in "
            "its fit-run.json): notes.txt") in capsys.readouterr().err
    assert _snapshot(out) == before

    other = tmp_path / "other"
    other.mkdir()
    (other / "linear_walkers.csv").write_text("walker_id\n")  # same name, not a fit's output
    assert stimuli_main(["fit", str(small_set_dir), "--out", str(other), "--overwrite"]) == 1
    assert (f"--overwrite refused: --out {other} was not written by 'eigenwalkers fit' (it "
            "has no fit-run.json)") in capsys.readouterr().err
    assert (other / "linear_walkers.csv").read_text() == "walker_id\n"


def test_viewer_overwrite_never_replaces_an_input_or_another_page(tmp_path, small_set_dir,
                                                                   capsys):
    table = small_set_dir / "walkers.csv"
    before = table.read_bytes()
    assert stimuli_main(["viewer", "--walkers", str(small_set_dir), "--out", str(table),
                         "--overwrite"]) == 1
    assert f"--out {table} lies inside the input folder" in capsys.readouterr().err
    assert table.read_bytes() == before

    page = tmp_path / "page.html"
    page.write_text("<html>my own page</html>")
    viewer = ["viewer", "--walkers", str(small_set_dir), "--out", str(page), "--components", "3",
              "--overwrite"]
    assert stimuli_main(viewer) == 1
    assert (f"--overwrite refused: {page} was not written by 'eigenwalkers viewer'"
            in capsys.readouterr().err)
    assert page.read_text() == "<html>my own page</html>"
    page.unlink()
    assert stimuli_main(viewer) == 0 and stimuli_main(viewer) == 0  # its own page: replaced
    assert "eigenwalkers viewer" in page.read_text()


def test_render_overwrite_replaces_only_a_picture(tmp_path, small_set_dir, capsys):
    out = tmp_path / "w.png"
    render = ["render", "--walkers", str(small_set_dir), "--out", str(out), "--size", "64"]
    out.write_text("my notes, named .png by mistake")
    assert stimuli_main([*render, "--overwrite"]) == 1
    assert "--overwrite refused" in capsys.readouterr().err
    assert out.read_text() == "my notes, named .png by mistake"
    out.unlink()
    assert stimuli_main(render) == 0 and stimuli_main([*render, "--overwrite"]) == 0
    assert is_picture(out, ".png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.png"]  # no temporary file left
    assert stimuli_main(["render", "--walkers", str(small_set_dir), "--out",
                         str(small_set_dir / "w.png")]) == 1
    assert "lies inside the input folder" in capsys.readouterr().err


def test_experiment_data_never_goes_into_the_walker_set(tmp_path, small_set_dir, capsys):
    from experiment.cli import main as experiment_main

    assert experiment_main(["schedule", "--observers", "1", "--scales", "happy:sad", "--seed", "1",
                            "--out", str(tmp_path / "s.csv")]) == 0
    capsys.readouterr()
    assert experiment_main(["run", "--schedule", str(tmp_path / "s.csv"), "--observer", "01",
                            "--walkers", str(small_set_dir), "--data-dir",
                            str(small_set_dir / "data"), "--simulate", "--no-window"]) == 1
    assert (f"--data-dir {small_set_dir / 'data'} lies inside the input folder {small_set_dir}"
            in capsys.readouterr().err)
    assert not (small_set_dir / "data").exists()
    settings = tmp_path / "lab.toml"
    settings.write_text("")
    assert experiment_main(["schedule", "--observers", "1", "--scales", "happy:sad", "--settings",
                            str(settings), "--out", str(settings)]) == 1
    assert f"--out {settings} is the input {settings}" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------
# Writing a folder whole, and what a killed run leaves (16.12)

MANIFEST = Manifest("run.json", "test-run", "python -m test", "test run")


def _fill(folder: Path, text: str = "one") -> None:
    (folder / "a.txt").write_text(text)
    (folder / "sub").mkdir()
    (folder / "sub" / "b.txt").write_text(text)


def test_write_folder_is_all_or_nothing(tmp_path):
    out = tmp_path / "out"

    def broken(folder):
        _fill(folder)
        raise RuntimeError("disk full")
    with pytest.raises(RuntimeError, match="disk full"):
        write_folder(out, broken, manifest=MANIFEST)
    assert list(tmp_path.iterdir()) == []
    write_folder(out, _fill, manifest=MANIFEST)
    assert json.loads((out / "run.json").read_text())["files"] == ["a.txt", "sub/b.txt"]
    write_folder(out, lambda f: _fill(f, "two"), manifest=MANIFEST, overwrite=True)
    assert (out / "sub" / "b.txt").read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    with pytest.raises(FileExistsError, match="is not empty; the output is written into a new"):
        write_folder(out, _fill, manifest=MANIFEST)


KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import stimuli.outputs as outputs

    out, when = Path(sys.argv[1]), sys.argv[2]
    manifest = outputs.Manifest("run.json", "test-run", "python -m test", "test run")

    def fill(folder):
        (folder / "a.txt").write_text("new")
        if when == "writing":
            os.kill(os.getpid(), signal.SIGKILL)

    if when == "replacing":  # killed between moving the old output aside and the new into place
        def killed(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGKILL)
        outputs.check_previous_output = killed
    outputs.write_folder(out, fill, manifest=manifest, overwrite=True)
""")


def _killed_write(tmp_path: Path, out: Path, when: str) -> None:
    script = tmp_path / "writer.py"
    script.write_text(KILLED_WRITER)
    result = subprocess.run([sys.executable, str(script), str(out), when], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == -signal.SIGKILL, result.stderr


def test_a_killed_write_leaves_hidden_folders_that_the_next_write_removes(tmp_path, caplog):
    out = tmp_path / "work" / "out"
    _killed_write(tmp_path, out, "writing")
    first = sorted(p.name for p in leftovers(out))
    assert len(first) == 2 and ".partial-" in first[0] and first[1].endswith(".lock")
    for _ in range(2):  # each killed run first removes what the one before it left
        _killed_write(tmp_path, out, "writing")
        assert len(leftovers(out)) == 2
    assert not set(first) & {p.name for p in leftovers(out)}
    with caplog.at_level(logging.WARNING, logger="stimuli.outputs"):
        write_folder(out, _fill, manifest=MANIFEST)
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]
    assert caplog.text.count("removed the incomplete output of an interrupted run") == 1


def test_a_write_killed_while_replacing_gets_the_earlier_output_back(tmp_path, caplog):
    out = tmp_path / "out"
    write_folder(out, _fill, manifest=MANIFEST)
    before = _snapshot(out)
    _killed_write(tmp_path, out, "replacing")
    assert not out.exists() and any(".old-" in p.name for p in leftovers(out))
    with caplog.at_level(logging.WARNING, logger="stimuli.outputs"):
        done = clean_stale(out)
    assert _snapshot(out) == before and leftovers(out) == []
    assert any("put back the earlier output" in line for line in done)
    assert "put back the earlier output" in caplog.text


def test_two_overwriting_runs_at_once_end_with_one_output_and_a_clear_message(tmp_path,
                                                                           monkeypatch):
    """Two ``--overwrite`` runs into one folder: the second puts its output in place while the
    first, having moved the earlier output aside, is still checking it. The first is refused with
    a message that names the folder and keeps the earlier output (it was 'error: …: Directory not
    empty', naming a hidden folder)."""
    import stimuli.outputs as outputs

    out = tmp_path / "out"
    write_folder(out, _fill, manifest=MANIFEST)
    check = outputs.check_previous_output

    def meanwhile_the_other_run_finishes(folder, manifest, shown):
        listed = check(folder, manifest, shown)
        out.mkdir()
        _fill(out, "other run")
        return listed
    monkeypatch.setattr(outputs, "check_previous_output", meanwhile_the_other_run_finishes)
    with pytest.raises(FileExistsError) as refused:
        write_folder(out, lambda f: _fill(f, "this run"), manifest=MANIFEST, overwrite=True)
    old = next(p for p in leftovers(out) if ".old-" in p.name)
    assert str(refused.value) == (
        f"{out} changed while the output was written (another run wrote there at the same time); "
        f"nothing of this run was written there, and the output it was to replace is kept in "
        f"{old}; look through it and delete it.")
    assert (out / "a.txt").read_text() == "other run" and (old / "a.txt").read_text() == "one"
    assert not any(".partial-" in p.name for p in leftovers(out))


def test_leftovers_of_unknown_origin_are_named_not_removed(tmp_path, caplog):
    out = tmp_path / "out"
    legacy = tmp_path / ".out.partial-k2j3h4"  # an older version's name: no lock beside it
    legacy.mkdir()
    (legacy / "report.html").write_text("half")
    with caplog.at_level(logging.WARNING, logger="stimuli.outputs"):
        write_folder(out, _fill, manifest=MANIFEST)
    assert (legacy / "report.html").read_text() == "half"
    assert f"{legacy}: left by an interrupted write of {out}" in caplog.text
    assert "delete it if no such write is running" in caplog.text


def test_a_write_in_progress_is_left_alone(tmp_path):
    """A second writer does not touch the hidden folder of one that is still running."""
    import threading

    out = tmp_path / "out"
    started, finish = threading.Event(), threading.Event()

    def slow(folder):
        (folder / "a.txt").write_text("slow")
        started.set()
        finish.wait(10)

    worker = threading.Thread(target=write_folder, args=(out,),
                              kwargs={"write": slow, "manifest": MANIFEST})
    worker.start()
    started.wait(10)
    assert clean_stale(out) == [] and any(".partial-" in p.name for p in leftovers(out))
    finish.set()
    worker.join(10)
    assert (out / "a.txt").read_text() == "slow" and leftovers(out) == []


def test_analysis_run_killed_mid_run_leaves_nothing_after_the_next_run(tmp_path, small_set_dir,
                                                                      small_set):
    """16.12 as the issue saw it: kill `analysis run`, run it again; no hidden folder remains."""
    import numpy as np

    from analysis.cli import main as analysis_main
    from analysis.testing import simulate_study

    ratings = tmp_path / "ratings"
    simulate_study(ratings, small_set.ids, {"happy:sad": np.linspace(-1, 1, 8)},
                   observers_per_scale=2, simulated=False, walker_set_dir=small_set_dir)
    argv = ["run", "--ratings", str(ratings), "--walkers", str(small_set_dir), "--out",
            str(tmp_path / "out"), "--components", "3", "--permutations", "0", "--no-figures"]
    script = tmp_path / "killed.py"
    script.write_text(textwrap.dedent(f"""
        import os, signal
        import analysis.output
        def killed(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGKILL)
        analysis.output.build_report = killed
        from analysis.cli import main
        main({argv!r})
    """))
    for _ in range(2):
        result = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                                text=True, timeout=300)
        assert result.returncode == -signal.SIGKILL, result.stderr
    assert len([p for p in leftovers(tmp_path / "out") if ".partial-" in p.name]) == 1
    assert analysis_main(argv) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["killed.py", "out", "ratings"]
    assert os.path.exists(tmp_path / "out" / "analysis-run.json")
