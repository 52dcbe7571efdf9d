"""The ``eigenwalkers`` command: every sub-command of the three packages under one name, imported
lazily, not shadowed by a lab's own ``experiment.py``; ``-v`` before and after the sub-command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from eigenwalkers.cli import COMMANDS, main, package_commands

SCRIPT = Path(sys.executable).with_name("eigenwalkers")


def test_every_sub_command_of_the_three_packages_is_reachable_once():
    names = {package: list(package_commands(package)) for package in ("stimuli", "experiment",
                                                                          "analysis")}
    found = {name: package for package, listed in names.items() for name in listed}
    assert found == COMMANDS, "a new sub-command goes into eigenwalkers.cli.COMMANDS too"
    assert sum(len(listed) for listed in names.values()) == len(COMMANDS)  # no name in two


def test_the_console_script_is_installed():
    assert SCRIPT.is_file(), f"{SCRIPT} is missing: run `make .venv/.installed` (pip install -e .)"
    result = subprocess.run([str(SCRIPT), "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.startswith("eigenwalkers "), result.stderr


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert f"\n  {name} " in out, name
    assert "'eigenwalkers COMMAND --help'" in out


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_help_names_the_console_commands(name, capsys):
    """A command's help refers to the others by the console command (eigenwalkers analyse, not
    python -m analysis run; those still work, but a reader types what the help says)."""
    with pytest.raises(SystemExit):
        main([name, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "python -m" not in text


def test_a_sub_command_is_shown_under_the_one_command(capsys):
    with pytest.raises(SystemExit):
        main(["analyse", "--help"])
    assert capsys.readouterr().out.startswith("usage: eigenwalkers analyse ")


@pytest.mark.parametrize("argv, message", [
    (["fitt", "walkers"], "argument COMMAND: invalid choice: 'fitt' (choose from 'fit', "),
    ([], "the following arguments are required: COMMAND"),
    (["-v"], "the following arguments are required: COMMAND"),
    (["fit", "walkers"], "eigenwalkers fit: error: the following arguments are required: --out"),
    (["analyse", "--walkers", "w", "--out", "o", "--permutations", "-3"],
     "eigenwalkers analyse: error: argument --permutations: expected a whole number ≥ 0, got -3"),
])
def test_bad_command_lines_are_refused_with_the_usage(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_fit_imports_neither_psychopy_nor_the_other_packages(tmp_path, small_set_dir):
    code = ("import sys\nfrom eigenwalkers.cli import main\n"
            f"status = main(['fit', {str(small_set_dir)!r}, '--out', {str(tmp_path / 'm')!r}])\n"
            "loaded = sorted(m for m in ('psychopy', 'pyglet', 'experiment', 'analysis') "
            "if m in sys.modules)\n"
            "print('loaded:', loaded)\nsys.exit(status)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-800:]
    assert "loaded: []" in result.stdout
    assert (tmp_path / "m" / "eigenwalkers.npz").is_file()


def test_a_labs_experiment_py_does_not_shadow_the_command(tmp_path, small_set_dir):
    """PsychoPy Builder writes experiment.py; a lab keeps analysis.py beside its data. With
    ``python -m experiment`` such a file would run instead of the package."""
    for name in ("experiment", "analysis", "stimuli", "eigenwalkers"):
        (tmp_path / f"{name}.py").write_text(f"raise SystemExit('the lab\\'s {name}.py ran')\n")
    shadowed = subprocess.run([sys.executable, "-m", "experiment", "--version"], cwd=tmp_path,
                              capture_output=True, text=True)
    assert "the lab's experiment.py ran" in shadowed.stderr  # the case the command avoids

    def eigenwalkers(*args: str) -> subprocess.CompletedProcess:
        result = subprocess.run([str(SCRIPT), *args], cwd=tmp_path, capture_output=True,
                                text=True)
        assert result.returncode == 0, result.stderr[-800:]
        assert "the lab's" not in result.stdout + result.stderr
        return result

    eigenwalkers("schedule", "--observers", "2", "--scales", "happy:sad", "--seed", "3",
                 "--out", "schedule.csv")
    schedule = pd.read_csv(tmp_path / "schedule.csv", dtype={"observer": str})
    assert list(schedule["observer"].unique()) == ["01", "02"]
    eigenwalkers("fit", str(small_set_dir), "--out", "model")
    assert (tmp_path / "model" / "eigenwalkers.npz").is_file()
    assert eigenwalkers("analyse", "--help").stdout.startswith("usage: eigenwalkers analyse ")


@pytest.mark.parametrize("package", ["stimuli", "experiment", "analysis"])
@pytest.mark.parametrize("argv, count", [([], 0), (["-v"], 1), (["-vv"], 2), (["-v", "-v"], 2)])
def test_verbose_before_and_after_the_sub_command(package, argv, count):
    from importlib import import_module

    parser = import_module(f"{package}.cli").build_parser()
    command = {"stimuli": ["fit", "walkers", "--out", "m"],
               "experiment": ["schedule", "--observers", "2", "--scales", "a:b", "--out", "s.csv"],
               "analysis": ["predict", "--axes", "a.json", "--walkers", "w", "--out", "p.csv"],
               }[package]
    assert parser.parse_args([*argv, *command]).verbose == count
    assert parser.parse_args([*command, *argv]).verbose == count
    both = parser.parse_args([*argv, *command, *argv])
    assert both.verbose == 2 * count and not hasattr(both, "verbose_after")


def test_verbose_after_the_sub_command_logs_info(tmp_path, small_set_dir):
    quiet = subprocess.run([str(SCRIPT), "fit", str(small_set_dir), "--out", str(tmp_path / "a")],
                           capture_output=True, text=True)
    verbose = subprocess.run([str(SCRIPT), "fit", str(small_set_dir), "--out", str(tmp_path / "b"),
                              "-v"], capture_output=True, text=True)
    assert quiet.returncode == verbose.returncode == 0, verbose.stderr[-800:]
    assert "INFO" not in quiet.stderr
    assert "INFO stimuli.space: Eigenwalker space: 8 walkers" in verbose.stderr
