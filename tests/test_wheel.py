"""The package as a lab installs it: the wheel, built from this checkout, installed into a fresh venv
without extras, runs a whole study (make-default → fit → schedule → run simulated without a window
→ analyse) through the ``eigenwalkers`` command and writes nothing into its installation.

It runs on this interpreter and on every other supported Python found here (3.11 to 3.13: with
pyenv or on PATH); the plain install needs no PsychoPy, so 3.13 (which PsychoPy 2026.2.5 does not
support) is covered too. Dependencies come from PyPI through pip's cache (``make test`` keeps the
user's).
"""

from __future__ import annotations

import glob
import json
import os
import pwd
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SUPPORTED_VERSIONS = ("3.11", "3.12", "3.13")
LEFT_OUT = {"psychopy-lib", "playwright", "imageio-ffmpeg", "pytest"}
"""What the plain install leaves to the extras (scikit-learn comes anyway, with pingouin)."""


def _interpreter(version: str) -> str | None:
    """A working ``python<version>``: on PATH, or in pyenv's versions (found from the real home,
    since ``make test`` runs the tests with a temporary HOME)."""
    roots = [os.environ.get("PYENV_ROOT"), os.path.join(pwd.getpwuid(os.getuid()).pw_dir, ".pyenv")]
    candidates = [shutil.which(f"python{version}")]
    for root in filter(None, roots):
        candidates += sorted(glob.glob(os.path.join(root, "versions", f"{version}.*", "bin",
                                                    f"python{version}")))
    for candidate in filter(None, candidates):
        probe = subprocess.run([candidate, "-c", "import sys; print(sys.version_info[:2])"],
                               capture_output=True, text=True)
        if probe.returncode == 0 and probe.stdout.strip() == str(tuple(map(int,
                                                                           version.split(".")))):
            return candidate
    return None


def _python_params() -> list:
    this = f"{sys.version_info.major}.{sys.version_info.minor}"
    params = [pytest.param(sys.executable, id=this)]
    for version in SUPPORTED_VERSIONS:
        if version != this:
            found = _interpreter(version)
            marks = () if found else pytest.mark.skip(reason=f"no Python {version} on this machine")
            params.append(pytest.param(found, id=version, marks=marks))
    return params


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the sources (a build in the checkout would leave build/)."""
    source = tmp_path_factory.mktemp("source")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    for package in config["tool"]["setuptools"]["packages"]["find"]["include"]:
        name = package.rstrip("*")
        shutil.copytree(ROOT / name, source / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in ("pyproject.toml", "README.md", *config["project"]["license-files"]):
        shutil.copy2(ROOT / name, source / name)
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
                             "--wheel-dir", str(out), str(source)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    (built,) = out.glob("eigenwalkers-*.whl")
    return built


def test_the_wheel_holds_the_data_files_and_the_licences(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    info = wheel.name.split("-py3")[0] + ".dist-info"
    expected = {"stimuli/viewer.html", "stimuli/cmu_gait.json", "experiment/default_settings.toml",
                "stimuli/importers/joint_maps/c3d_plug_in_gait.toml",
                "experiment/online/static/index.html",
                "experiment/online/vendor/jspsych.browser.min.js",
                f"{info}/licenses/LICENSE", f"{info}/licenses/NOTICE.md",
                f"{info}/licenses/experiment/online/vendor/LICENSE-jspsych.txt",
                "eigenwalkers/cli.py", f"{info}/entry_points.txt"}
    assert expected - names == set()
    assert not [n for n in names if "__pycache__" in n or n.startswith(("tests/", "data/"))]


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("python", _python_params())
def test_a_plain_wheel_install_runs_a_study(python, wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([python, "-m", "venv", str(venv)], check=True)
    bin_dir = venv / "bin"
    pip = subprocess.run([str(bin_dir / "python"), "-m", "pip", "install", "--quiet",
                          "--disable-pip-version-check", str(wheel)],
                         capture_output=True, text=True)
    assert pip.returncode == 0, pip.stderr[-2000:]
    listed = subprocess.run([str(bin_dir / "python"), "-m", "pip", "list", "--format=freeze"],
                            capture_output=True, text=True, check=True).stdout.lower()
    installed = {line.split("==")[0].replace("_", "-") for line in listed.split()}
    assert "eigenwalkers" in installed
    assert LEFT_OUT & installed == set()
    site = Path(subprocess.run([str(bin_dir / "python"), "-c",
                                "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    before = _snapshot(site)

    work = tmp_path / "study"
    work.mkdir()
    for shadow in ("experiment", "analysis", "stimuli"):  # PsychoPy Builder's name, and a lab's
        (work / f"{shadow}.py").write_text(f"raise SystemExit('the lab\\'s {shadow}.py ran')\n")
    env = {"PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "HOME": str(tmp_path / "home"),
           "XDG_DATA_HOME": str(tmp_path / "share"), "OPENBLAS_NUM_THREADS": "1",
           "MPLBACKEND": "Agg", "LANG": "C.UTF-8"}

    def eigenwalkers(*args: str) -> str:
        result = subprocess.run([str(bin_dir / "eigenwalkers"), *args], cwd=work, env=env,
                                capture_output=True, text=True)
        assert result.returncode == 0, f"{args}: {result.stderr[-2000:]}"
        return result.stdout

    made = eigenwalkers("make-default", "--bundled")
    walkers = tmp_path / "share" / "eigenwalkers" / "walkers" / "default"
    assert f"default walker set {walkers}: generated" in made
    assert (walkers / "walkers.csv").is_file()
    eigenwalkers("fit", str(walkers), "--out", "model")
    eigenwalkers("schedule", "--observers", "2", "--scales", "happy:sad", "--seed", "1",
                 "--out", "schedule.csv")
    for observer in ("01", "02"):
        eigenwalkers("run", "--schedule", "schedule.csv", "--observer", observer,
                     "--walkers", str(walkers), "--data-dir", "ratings", "--simulate",
                     "--no-window")
    summary = eigenwalkers("analyse", "--ratings", "ratings", "--walkers", str(walkers),
                           "--out", "analysis", "--include-simulated", "--permutations", "20",
                           "--no-animations")
    assert "6 sessions (6 complete) from 2 observers" in summary
    assert (work / "analysis" / "report.html").is_file()
    assert (work / "analysis" / "axes.json").is_file()
    manifest = json.loads((work / "analysis" / "analysis-run.json").read_text(encoding="utf-8"))
    assert manifest["command"].startswith("eigenwalkers analyse --ratings ratings ")
    assert len(list((work / "ratings").rglob("*_beh.csv"))) == 6
    assert _snapshot(site) == before  # nothing written into the installation
