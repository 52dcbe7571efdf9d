"""The demo of `make demo`, run end to end with fewer permutations and no GIFs."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_demo_runs_the_whole_study(tmp_path, capsys, monkeypatch):
    """The whole demo, in this process: its commands run here, none in a Python process of its
    own."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import demo
    finally:
        sys.path.remove(str(ROOT / "scripts"))

    real = subprocess.Popen

    def no_python(command, *args, **kwargs):  # (matplotlib may run fc-list for its font cache)
        program = command[0] if isinstance(command, list | tuple) else str(command).split()[0]
        assert "python" not in Path(str(program)).name, f"the demo started {command}"
        return real(command, *args, **kwargs)

    monkeypatch.setattr(subprocess, "Popen", no_python)
    out = tmp_path / "run"
    demo.main(["--out", str(out), "--permutations", "50", "--no-animations"])
    monkeypatch.undo()
    printed = capsys.readouterr().out
    assert "demo finished in" in printed
    assert "happy:sad        ICC(2,k) = " in printed and "sex              " in printed
    assert "classified correctly" in printed
    # the closing block marks an axis without a signal as the table above it does
    assert re.search(r"\n  age_years +r = [-+][\d.]+, permutation p = [\d.]+   NOT SIGNIFICANT\n",
                     printed), printed[-1500:]

    sessions = sorted((out / "ratings").rglob("*_beh.csv"))
    assert len(sessions) == 18 and len(list((out / "ratings").rglob("*_beh.json"))) == 18
    report = (out / "analysis" / "report.html").read_text(encoding="utf-8")
    for section in ("1. Axes", "The data", "Reliability", "Viewpoint effects", "Axes",
                    "simulated observers", "Settings and software"):
        assert section in report, section
    # the report and the run's manifest quote the command the demo ran, as if typed
    typed = f"eigenwalkers analyse --ratings {out / 'ratings'} --walkers "
    assert f"<code>{typed}" in report and "--permutations 50 --no-animations</code>" in report
    manifest = json.loads((out / "analysis" / "analysis-run.json").read_text(encoding="utf-8"))
    assert manifest["command"].startswith(typed), manifest["command"]
    for axis in ("happy", "nervous", "sex", "weight_kg"):
        assert f"axis_{axis}_walkers.png" in report
    assert (out / "viewer.html").stat().st_size > 20_000
    assert (out / "model" / "eigenwalkers.npz").exists()

    again = subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), "--out", str(out)],
                           capture_output=True, text=True, cwd=ROOT)
    assert again.returncode != 0 and "exists; the demo writes each run into a new folder" in (
        again.stderr)
    assert sorted((out / "ratings").rglob("*_beh.csv")) == sessions
