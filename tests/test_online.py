"""The online study (issue 14): the export, the jsPsych page in Chromium, the import, the analysis.

Browser tests drive Debian's Chromium headless through Playwright (the session-wide ``chromium``
fixture of conftest.py); each test opens its own browser context, so that localStorage starts empty.
Timings are short (0.5 s walkers) so that a whole observer takes seconds.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import http.server
import json
import math
import os
import re
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import browser_test
from experiment_support import make_schedule_file, make_walker_folder, read_rows, write_toml

from experiment.cli import main as experiment_main
from experiment.formats import read_schedule
from experiment.online.export import VENDOR, export_study
from experiment.online.records import RECORD_FIELDS
from experiment.online.study import build_study
from experiment.plan import plan_session
from experiment.settings import load_settings
from experiment.stimulus import WalkerFigure
from stimuli.linear import fit_walker
from stimuli.synthesis import posture, project
from stimuli.walkerset import read_walker_set

FAST = """\
[timing]
stimulus_s = 0.5
blank_s = 0.6
[simulated_observer]
rt_median_s = 0.15
rt_min_s = 0.05
rt_sigma = 0.2
change_probability = 1.0
[online]
size = "px_per_deg"
px_per_deg = 40.0
"""
VIEWPORT = {"width": 1280, "height": 900}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """8 walkers with latent traits, 2 observers × 3 sessions, fast settings, and the export."""
    root = tmp_path_factory.mktemp("online")
    walkers = make_walker_folder(root / "walkers", 8)
    schedule = make_schedule_file(root / "schedule.csv", 2)
    settings_path = write_toml(root / "fast.toml", FAST)
    out = root / "export"
    assert experiment_main(["export-online", "--schedule", str(schedule), "--walkers", str(walkers),
                            "--settings", str(settings_path), "--out", str(out)]) == 0
    return {"root": root, "walkers": walkers, "schedule": schedule, "settings": settings_path,
            "out": out, "document": _study_document(out)}


def _study_document(out: Path) -> dict:
    text = (out / "study-data.js").read_text()
    return json.loads(text[text.index("=") + 1:].rstrip().rstrip(";"))


def _import(study, results, data_dir, *extra):
    return experiment_main(["import-online", *map(str, results), "--schedule", str(study["schedule"]),
                            "--walkers", str(study["walkers"]), "--settings", str(study["settings"]),
                            "--data-dir", str(data_dir), *extra])


# -- the export, without a browser -----------------------------------------------------------------
def test_export_carries_the_lab_plan(study):
    """Every session's trial order and start phases are experiment.plan's for that schedule row."""
    walker_set = read_walker_set(study["walkers"])
    rows = read_schedule(study["schedule"])
    document = study["document"]
    assert len(document["sessions"]) == len(rows) == 6
    for row in rows:
        plan = plan_session(row, walker_set.ids)
        session = next(s for s in document["sessions"]
                       if s["observer"] == row.observer and s["session"] == row.session)
        assert [t[0] for t in session["trials"]] == plan.walker_ids
        assert [t[1] for t in session["trials"]] == [t.start_phase_rad for t in plan.trials]
        assert session["viewpoint_deg"] == row.viewpoint_deg and session["seed"] == row.seed
        assert len(session["simulated_clicks"]) == len(plan.trials)
    np.testing.assert_allclose(document["walkers"]["w003"],
                               fit_walker(walker_set["w003"]).vector, rtol=0, atol=1e-9)
    assert document["record_fields"] == list(RECORD_FIELDS)
    assert document["walker_set"]["name"] == "walkers"


def test_export_is_self_contained_and_names_no_machine_path(study):
    out = study["out"]
    names = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert names == ["README.txt", "index.html", "jspsych/LICENSE-jspsych.txt",
                     "jspsych/jspsych.browser.min.js",
                     "jspsych/plugin-virtual-chinrest.browser.min.js",
                     "plugin-eigenwalker-rating.js", "study-data.js", "study.js", "style.css",
                     "walker.js"]
    page = (out / "index.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    for path in out.rglob("*.js"):
        text = path.read_text()
        assert "sourceMappingURL" not in text, path
        assert str(study["root"]) not in text, path
    assert "MIT License" in (out / "jspsych/LICENSE-jspsych.txt").read_text()


def test_vendored_files_are_the_recorded_npm_files():
    recorded = json.loads((VENDOR / "vendor.json").read_text())
    for name, facts in recorded.items():
        assert hashlib.sha256((VENDOR / name).read_bytes()).hexdigest() == facts["sha256"], name


NPM_CHECK = Path(__file__).resolve().parents[1] / ".npm-check" / "node_modules"


@pytest.mark.skipif(not NPM_CHECK.exists() and os.environ.get("EIGENWALKERS_REQUIRE_BROWSER") != "1",
                    reason="the npm packages are not installed (make test installs them into "
                           ".npm-check/ when npm is there)")
def test_vendored_files_equal_the_npm_packages():
    """The vendored copies are the packages' files without their last line (a source-map
    comment that names a web address)."""
    for name, facts in json.loads((VENDOR / "vendor.json").read_text()).items():
        package = NPM_CHECK / facts["package"]
        assert json.loads((package / "package.json").read_text())["version"] == facts["version"]
        lines = (package / facts["file"]).read_text().splitlines(keepends=True)
        kept = "".join(line for line in lines if not line.startswith("//# sourceMappingURL="))
        assert kept == (VENDOR / name).read_text(), name


def test_export_refuses_a_folder_with_files(study, capsys):
    before = sorted(p.name for p in study["out"].iterdir())
    assert experiment_main(["export-online", "--schedule", str(study["schedule"]), "--walkers",
                            str(study["walkers"]), "--out", str(study["out"])]) == 1
    err = capsys.readouterr().err
    assert f"error: --out: {study['out']} exists and is not an empty folder" in err
    assert "Traceback" not in err
    assert sorted(p.name for p in study["out"].iterdir()) == before


def test_export_refuses_a_viewpoint_the_settings_do_not_have(study, tmp_path, capsys):
    settings = write_toml(tmp_path / "two.toml", "[design]\nviewpoints_deg = [0, 30]\n")
    assert experiment_main(["export-online", "--schedule", str(study["schedule"]), "--walkers",
                            str(study["walkers"]), "--settings", str(settings),
                            "--out", str(tmp_path / "x")]) == 1
    assert "the viewpoint 90°, which is not among the settings' viewpoints [0, 30]" in \
        capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_export_without_traits_says_how_simulate_answers(tmp_path, capsys):
    walkers = make_walker_folder(tmp_path / "w", 4)
    (walkers / "latent_traits.csv").unlink()
    schedule = make_schedule_file(tmp_path / "s.csv", 1)
    assert experiment_main(["export-online", "--schedule", str(schedule), "--walkers",
                            str(walkers), "--out", str(tmp_path / "x")]) == 0
    assert "?simulate=1 clicks the buttons in turn" in capsys.readouterr().out
    assert _study_document(tmp_path / "x")["sessions"][0]["simulated_clicks"] is None


# -- the walker module in the browser ------------------------------------------------------------
@browser_test
def test_walker_module_equals_the_python_synthesis(study, chromium):
    """Postures and projections of walker.js equal stimuli.synthesis to 1e-6 mm, and its figure
    equals experiment.stimulus.WalkerFigure (what the lab window draws) to 1e-9 degrees."""
    document = study["document"]
    page = chromium.new_page()
    page.goto((study["out"] / "index.html").as_uri() + "?observer=nobody")
    page.wait_for_function("window.EigenwalkerJS !== undefined")
    rng = np.random.default_rng(5)
    worst_mm = worst_deg = 0.0
    for walker_id in ("w001", "w005", "w008"):
        vector = np.array(document["walkers"][walker_id])
        for _ in range(4):
            t, az, el = float(rng.uniform(0, 3)), float(rng.uniform(-180, 180)), float(
                rng.uniform(-40, 40))
            phase, ref = float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(1500, 1900))
            got = page.evaluate(
                """([v, t, az, el, phase, ref]) => {
                     const W = window.EigenwalkerJS;
                     const f = W.figure(v, {azimuthDeg: az, elevationDeg: el, heightDeg: 5,
                                            startPhaseRad: phase, referenceHeightMm: ref,
                                            omegaScale: 100});
                     const p = W.posture(v, t, 100);
                     return {posture: p, screen: W.project(p, az, el), deg: f.positionsDeg(t)};
                   }""", [vector.tolist(), t, az, el, phase, ref])
            worst_mm = max(worst_mm, np.abs(np.array(got["posture"]) - posture(vector, t)).max(),
                           np.abs(np.array(got["screen"]) - project(posture(vector, t), az, el)).max())
            lab = WalkerFigure(vector, az, el, 5.0, phase, ref).positions_deg(t)
            worst_deg = max(worst_deg, np.abs(np.array(got["deg"]) - lab).max())
    page.close()
    assert worst_mm < 1e-6
    assert worst_deg < 1e-9


# -- whole sessions in the browser ----------------------------------------------------------------
def _button_px(k, settings, ppd=40.0):
    b = settings.buttons
    x = VIEWPORT["width"] / 2 + (k - (b.n_buttons + 1) / 2) * (b.width_deg + b.gap_deg) * ppd
    return x, VIEWPORT["height"] / 2 - b.y_deg * ppd


def _records(page):
    return page.evaluate("window.eigenwalkersOnline.state.records")


def _wait_done(page, timeout_s=120):
    page.wait_for_function("document.body.dataset.ewDone !== undefined", timeout=timeout_s * 1000)
    return page.evaluate("document.body.dataset.ewDone")


@browser_test
def test_full_session_with_simulated_clicks(study, chromium, tmp_path):
    """Observer 01, three sessions, every choice changed once (change_probability = 1), and a real
    press on a button during the blank of trial 2, which must not count."""
    settings = load_settings(study["settings"])
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((study["out"] / "index.html").as_uri() + "?observer=01&simulate=1")
    page.wait_for_function("document.body.dataset.ewPhase === 'blank' && window.eigenwalkersOnline"
                           ".state.records.filter(r => r.type === 'trial').length === 1",
                           polling="raf", timeout=30_000)
    page.mouse.click(*_button_px(3, settings))
    assert _wait_done(page) == "1"
    records = _records(page)
    with page.expect_download() as info:
        page.locator("a.ew-download").click()
    info.value.save_as(tmp_path / "download.csv")
    context.close()
    assert errors == []

    trials = [r for r in records if r["type"] == "trial"]
    sittings = [r for r in records if r["type"] == "sitting"]
    assert [(r["session"], r["sitting"]) for r in sittings] == [(1, 1), (2, 1), (3, 1)]
    assert sittings[0]["size_method"] == "settings" and sittings[0]["px_per_deg"] == 40
    assert 20 < sittings[0]["refresh_hz"] < 250
    document = study["document"]
    walker_set = read_walker_set(study["walkers"])
    for row in [r for r in read_schedule(study["schedule"]) if r.observer == "01"]:
        plan = plan_session(row, walker_set.ids)
        clicks = next(s for s in document["sessions"] if s["observer"] == "01"
                      and s["session"] == row.session)["simulated_clicks"]
        got = [r for r in trials if r["session"] == row.session]
        assert [r["walker_id"] for r in got] == plan.walker_ids  # the lab's order ...
        assert [r["start_phase_rad"] for r in got] == [t.start_phase_rad for t in plan.trials]
        for record, planned in zip(got, clicks):
            assert record["rating"] == planned[-1][1]  # ... the final click is the rating
            assert record["n_clicks"] == len(planned) == 2  # a changed choice every trial
            assert planned[0][1] != planned[1][1]
            assert planned[-1][0] - 0.002 <= record["rt_s"] < planned[-1][0] + 0.25
            assert record["simulated"] is True
            planned_frames = round(settings.timing.stimulus_s * sittings[0]["refresh_hz"])
            assert record["n_frames"] + record["n_dropped"] == planned_frames
            assert record["stim_duration_s"] >= settings.timing.stimulus_s - 0.6 / 60
    early = [r["n_early_presses"] for r in trials]
    assert early == [0, 1] + [0] * (len(trials) - 2)
    with open(tmp_path / "download.csv", newline="") as handle:
        downloaded = list(csv.DictReader(handle))
    assert len(downloaded) == len(records) and list(downloaded[0]) == list(RECORD_FIELDS)

    data_dir = tmp_path / "data"
    assert _import(study, [tmp_path / "download.csv"], data_dir) == 0
    files = sorted((data_dir / "sub-01").glob("*_beh.csv"))
    assert len(files) == 3
    first = read_rows(files[0])
    assert [int(r["rating"]) for r in first] == [r["rating"] for r in trials if r["session"] == 1]
    sidecar = json.loads(files[0].with_suffix(".json").read_text())
    assert sidecar["platform"] == "online"
    display = sidecar["sittings"][0]["display"]
    assert display["mode"] == "online" and "HeadlessChrome" in display["browser"]
    assert display["size"] == {"method": "settings", "px_per_deg": 40, "chinrest": None}
    assert display["refresh_hz"] == pytest.approx(sittings[0]["refresh_hz"])
    timing = sidecar["sittings"][0]["frame_timing"]  # the lab's summary, for the online frames
    assert timing["pacing"] == "requestAnimationFrame" and timing["n_trials"] == 8
    assert timing["n_dropped"] == sum(r["n_dropped"] for r in trials if r["session"] == 1)
    assert timing["n_frames_planned"] == 8 * planned_frames
    assert timing["longest_frame_s"] == max(r["longest_frame_s"] for r in trials
                                            if r["session"] == 1)

    # the lab's observer 02 beside the online observer 01, analysed together
    assert experiment_main(["run", "--schedule", str(study["schedule"]), "--observer", "02",
                            "--walkers", str(study["walkers"]), "--data-dir", str(data_dir),
                            "--settings", str(study["settings"]), "--simulate",
                            "--no-window"]) == 0
    from analysis.cli import main as analysis_main

    out = tmp_path / "analysis"
    assert analysis_main(["run", "--ratings", str(data_dir), "--walkers", str(study["walkers"]),
                          "--out", str(out), "--include-simulated", "--components", "3",
                          "--permutations", "20", "--no-figures", "--no-animations"]) == 0
    with open(out / "sessions.csv", newline="") as handle:
        sessions = list(csv.DictReader(handle))
    assert sorted((s["observer"], s["platform"], s["complete"]) for s in sessions) == \
        [("01", "online", "true")] * 3 + [("02", "lab", "true")] * 3
    assert {s["pacing"] for s in sessions if s["platform"] == "online"} == {"requestAnimationFrame"}
    assert "3 of 6 sessions ran online" in (out / "report.html").read_text()
    with open(out / "ratings_long.csv", newline="") as handle:
        long = list(csv.DictReader(handle))
    assert [r["rating"] for r in long if r["observer"] == "01" and r["session"] == "1"] == \
        [str(r["rating"]) for r in trials if r["session"] == 1]


@browser_test
def test_the_first_screen_says_how_many_walkers_and_how_long(study, chromium):
    """8 walkers × 3 sessions at 0.5 s + 0.6 s: 24 walkers, at least 26 s (as the lab's runner
    says it, experiment.settings.Timing.least_duration)."""
    assert load_settings(study["settings"]).timing.least_duration(24) == "26 s"
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto((study["out"] / "index.html").as_uri() + "?observer=01")
    text = page.locator(".ew-message").inner_text()
    context.close()
    assert "You will see 24 walkers in 3 sessions, with a break between them: at least 26 s in " \
           "all. Each walker is shown as a few moving dots." in text


@browser_test
def test_reload_mid_session_resumes_at_the_next_trial(study, chromium, tmp_path):
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    url = (study["out"] / "index.html").as_uri() + "?observer=02&simulate=1"
    page.goto(url)
    page.wait_for_function("window.eigenwalkersOnline.state.records.filter(r => r.type === "
                           "'trial').length >= 3", polling="raf", timeout=30_000)
    page.reload()
    page.wait_for_function(  # the welcome-back screen, alone, offers the answers so far
        "document.getElementById('ew-display').innerText.includes('Welcome back. 3 of your "
        "answers') && document.querySelectorAll('.ew-message').length === 1 && "
        "document.querySelector('a.ew-download') !== null", polling="raf", timeout=10_000)
    assert _wait_done(page) == "1"
    records = _records(page)
    (tmp_path / "jatos-like.txt").write_text("".join(json.dumps(r) + "\n" for r in records))
    context.close()
    trials = [(r["session"], r["trial"], r["sitting"]) for r in records if r["type"] == "trial"]
    assert [t[:2] for t in trials] == [(s, k) for s in (1, 2, 3) for k in range(1, 9)]
    assert [t[2] for t in trials if t[0] == 1] == [1, 1, 1, 2, 2, 2, 2, 2]
    assert [(r["session"], r["sitting"], r["first_trial"]) for r in records
            if r["type"] == "sitting"] == [(1, 1, 1), (1, 2, 4), (2, 1, 1), (3, 1, 1)]

    data_dir = tmp_path / "data"
    assert _import(study, [tmp_path / "jatos-like.txt"], data_dir) == 0
    first = sorted((data_dir / "sub-02").glob("*ses-1*_beh.csv"))[0]
    rows = read_rows(first)
    assert [r["sitting"] for r in rows] == ["1"] * 3 + ["2"] * 5
    assert len({r["started_at"] for r in rows}) == 1
    sidecar = json.loads(first.with_suffix(".json").read_text())
    assert [s["first_trial"] for s in sidecar["sittings"]] == [1, 4]


@browser_test
def test_a_person_clicks_after_the_walker_and_a_trial_times_out(tmp_path, chromium):
    """Without ?simulate: real clicks. Trial 1 is answered after the walker has gone (the dots are
    hidden, the buttons wait); trial 2 gets no answer and ends at the response timeout."""
    walkers = make_walker_folder(tmp_path / "walkers", 3)
    schedule = make_schedule_file(tmp_path / "s.csv", 1, viewpoints=(0,))
    settings_path = write_toml(tmp_path / "t.toml", FAST.replace(
        "blank_s = 0.6", "blank_s = 0.2\nresponse_timeout_s = 1.5") + "[design]\nviewpoints_deg = [0]\n")
    out = tmp_path / "export"
    assert experiment_main(["export-online", "--schedule", str(schedule), "--walkers",
                            str(walkers), "--settings", str(settings_path), "--out", str(out)]) == 0
    settings = load_settings(settings_path)
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto(out.as_uri() + "/index.html?observer=01")
    page.locator("button.ew-continue").click()
    page.wait_for_function("document.body.dataset.ewPhase === 'waiting'", polling="raf")
    lit = page.evaluate("""() => { const c = document.querySelector('canvas.ew-canvas');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) n += d[i] > 128; return n; }""")
    assert lit == 0  # the walker has gone ...
    assert page.locator(".ew-button").first.is_visible()  # ... the buttons wait
    page.mouse.click(*_button_px(5, settings))
    page.wait_for_function("window.eigenwalkersOnline.state.records.filter(r => r.type === "
                           "'trial').length === 2", timeout=20_000)
    trials = [r for r in _records(page) if r["type"] == "trial"]
    context.close()
    assert trials[0]["rating"] == 5 and trials[0]["rt_s"] > 0.5 and trials[0]["n_clicks"] == 1
    assert trials[0]["simulated"] is False
    assert trials[1]["rating"] is None and trials[1]["rt_s"] is None and trials[1]["n_clicks"] == 0


# What the page uses of jatos.js, as its reference documents it (jatos.org, "jatos.js Reference",
# 3.9.x): jatos.onLoad(callback) calls back once initialised; jatos.urlQueryParameters holds the
# query parameters of the link that started the study; jatos.workerId; jatos.appendResultData(text)
# appends to the component's result data and returns a Promise; jatos.batchSession.get(name) reads
# the local copy (undefined for a missing name); jatos.batchSession.set(name, value) returns a
# Promise, rejected when another participant's patch came first (batch-session versioning, on by
# default); jatos.endStudy(successful, message) ends the study (and shows its end page).
JATOS_STUB = """
window.__jatos = {data: [], batch: {eigenwalkers_observers: {"someone-else": "01"}},
                  conflicts: 1, ended: null};
window.jatos = {
  workerId: 4711,
  urlQueryParameters: {PROLIFIC_PID: "5f0c0ffee0000000000000aa", simulate: "1"},  // the study link's
  onLoad(f) { setTimeout(f, 0); },
  appendResultData(text) {
    if (typeof text !== "string") return Promise.reject(new Error("the page sends text"));
    window.__jatos.data.push(text); return Promise.resolve();
  },
  batchSession: {
    get(name) {
      const value = window.__jatos.batch[name];
      return value === undefined ? undefined : JSON.parse(JSON.stringify(value));
    },
    set(name, value) {  // the first write loses a race against another participant
      if (window.__jatos.conflicts-- > 0) {
        window.__jatos.batch[name] = {...window.__jatos.batch[name], "third": "02"};
        return Promise.reject(new Error("batch session version conflict"));
      }
      window.__jatos.batch[name] = JSON.parse(JSON.stringify(value)); return Promise.resolve();
    },
  },
  endStudy(successful, message) {
    window.__jatos.ended = [successful, message]; return Promise.resolve();
  },
};
"""


@browser_test
def test_under_jatos_the_next_free_row_is_handed_out_and_every_trial_sent(tmp_path, chromium):
    walkers = make_walker_folder(tmp_path / "walkers", 4)
    schedule = make_schedule_file(tmp_path / "s.csv", 3, viewpoints=(0,))
    settings_path = write_toml(tmp_path / "t.toml", FAST.replace("blank_s = 0.6", "blank_s = 0.1")
                               + "[design]\nviewpoints_deg = [0]\n")
    out = tmp_path / "export"
    assert experiment_main(["export-online", "--schedule", str(schedule), "--walkers",
                            str(walkers), "--settings", str(settings_path), "--out", str(out)]) == 0
    context = chromium.new_context(viewport=VIEWPORT)
    context.add_init_script(JATOS_STUB)
    page = context.new_page()
    page.goto(out.as_uri() + "/index.html")  # JATOS gives the link's parameters to the page
    assert _wait_done(page) == "1"
    page.wait_for_function("window.__jatos.ended")
    jatos = page.evaluate("window.__jatos")
    context.close()
    assert jatos["ended"] == [True, "finished"]
    # "01" was taken before, "02" by the participant who won the race: this one gets "03".
    assert jatos["batch"]["eigenwalkers_observers"]["5f0c0ffee0000000000000aa"] == "03"
    lines = [json.loads(text) for text in jatos["data"]]
    assert [r["type"] for r in lines] == ["sitting"] + ["trial"] * 4
    assert {r["observer"] for r in lines} == {"03"} and lines[0]["under_jatos"] is True
    assert lines[0]["prolific_pid"] == "5f0c0ffee0000000000000aa"
    results = tmp_path / "results.txt"
    results.write_text("".join(jatos["data"]))
    data_dir = tmp_path / "data"
    assert experiment_main(["import-online", str(results), "--schedule", str(schedule),
                            "--walkers", str(walkers), "--settings", str(settings_path),
                            "--data-dir", str(data_dir)]) == 0
    csv_path = next((data_dir / "sub-03").glob("*_beh.csv"))
    assert len(read_rows(csv_path)) == 4
    assert "5f0c0ffee" not in csv_path.with_suffix(".json").read_text()  # stays in the raw results


# -- the import's refusals (no browser: records written by hand) ----------------------------------
def _fake_results(study, observer="01", session=1, n=3, changes=None):
    """Result records as the page writes them, for the first n trials of a session."""
    document = study["document"]
    s = next(x for x in document["sessions"] if x["observer"] == observer and x["session"] == session)
    sitting = {"type": "sitting", "study_id": document["study_id"], "observer": observer,
               "session": session, "sitting": 1, "first_trial": 1,
               "started_at": "2026-01-02T10:00:00+01:00", "recorded_at": "2026-01-02T10:00:00+01:00",
               "simulated": False, "software_version": document["software_version"],
               "user_agent": "Mozilla/5.0 test", "refresh_hz": 60.0, "frame_period_s": 1 / 60,
               "px_per_deg": 40.0, "size_method": "settings"}
    records = [sitting]
    for k in range(n):
        records.append({"type": "trial", "study_id": document["study_id"], "observer": observer,
                        "session": session, "sitting": 1, "trial": k + 1,
                        "walker_id": s["trials"][k][0], "start_phase_rad": s["trials"][k][1],
                        "rating": 1 + k % 6, "rt_s": 0.4, "stim_onset_s": 1.0 + k,
                        "stim_duration_s": 0.5, "n_frames": 30, "n_dropped": 0, "n_clicks": 1,
                        "simulated": False, "started_at": sitting["started_at"],
                        "software_version": document["software_version"]})
    for (index, key), value in (changes or {}).items():
        records[index][key] = value
    return records


def _write_lines(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_import_of_a_partial_session_keeps_its_trials(study, tmp_path, capsys):
    results = _write_lines(tmp_path / "r.txt", _fake_results(study, n=3))
    assert _import(study, [results], tmp_path / "data") == 0
    out = capsys.readouterr().out
    assert "observer 01 session 1: 3 of 8 trials in" in out
    rows = read_rows(next((tmp_path / "data" / "sub-01").glob("*_beh.csv")))
    assert [r["rating"] for r in rows] == ["1", "2", "3"]
    assert rows[0]["seed"] == str(study["document"]["sessions"][0]["seed"])


def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*")
            if p.is_file() and p.suffix != ".lock"}


def _two_sittings(study, n_first, n):
    """n trials of observer 01 session 1, the first n_first in sitting 1, the others after a
    reload (sitting 2)."""
    records = _fake_results(study, n=n)
    second = {**records[0], "sitting": 2, "first_trial": n_first + 1,
              "started_at": "2026-01-02T10:30:00+01:00", "refresh_hz": 59.94}
    for record in records[1 + n_first:]:
        record["sitting"] = 2
    return [*records[:1 + n_first], second, *records[1 + n_first:]]


def test_importing_the_same_results_again_skips_them(study, tmp_path, capsys):
    """JATOS exports pile up: the sessions imported before are skipped, new ones imported."""
    data = tmp_path / "data"
    first = _write_lines(tmp_path / "r1.txt", _fake_results(study, n=3))
    assert _import(study, [first], data) == 0
    before = _files(data)
    capsys.readouterr()
    assert _import(study, [first], data) == 0
    out = capsys.readouterr().out
    assert ("observer 01 session 1: already imported (" in out
            and "holds these 3 trials, the same sittings); skipped." in out)
    assert "imported 0 session file(s)" in out
    assert _files(data) == before
    # the pile grows: the old export, and another observer's session, in one batch
    other = _write_lines(tmp_path / "r2.txt", _fake_results(study, observer="02", n=2))
    assert _import(study, [first, other], data) == 0
    out = capsys.readouterr().out
    assert "observer 01 session 1: already imported" in out
    assert "observer 02 session 1: 2 of 8 trials in" in out
    assert {k: v for k, v in _files(data).items() if k.parts[0] == "sub-01"} == before


@pytest.mark.parametrize("n_first, n_sittings", [(3, 1), (3, 2)])
def test_a_longer_session_continues_the_file_as_one_import_would_write_it(
        study, tmp_path, capsys, n_first, n_sittings):
    """Trials that arrived since the last import (in the same sitting, or after a reload) are
    appended: the files end up byte for byte what one import of all the results writes."""
    records = (_fake_results(study, n=6) if n_sittings == 1 else _two_sittings(study, n_first, 6))
    partial = records[:1 + n_first]
    data, once = tmp_path / "data", tmp_path / "once"
    assert _import(study, [_write_lines(tmp_path / "early.txt", partial)], data) == 0
    csv_path = next((data / "sub-01").glob("*_beh.csv"))
    early = csv_path.read_bytes()
    capsys.readouterr()
    assert _import(study, [_write_lines(tmp_path / "late.txt", records)], data) == 0
    out = capsys.readouterr().out
    assert "observer 01 session 1: trials 4-6 added to the 3 imported before, now 6 of 8" in out
    assert csv_path.read_bytes().startswith(early)  # the bytes written before stay
    assert _import(study, [tmp_path / "late.txt"], once) == 0
    assert _files(data) == _files(once)
    sittings = json.loads(csv_path.with_suffix(".json").read_text())["sittings"]
    assert [s["frame_timing"]["n_trials"] for s in sittings] == ([6] if n_sittings == 1 else [3, 3])
    # and the early export after the late one: the file holds those trials and more
    capsys.readouterr()
    assert _import(study, [tmp_path / "early.txt"], data) == 0
    assert "holds these 3 trials and 3 more, the same sittings); skipped." in \
        capsys.readouterr().out
    assert _files(data) == _files(once)


@pytest.mark.parametrize("changes, message", [
    ({(2, "rating"): 6}, "line 3: observer 01 session 1 was imported before, and trial 2 differs: "
                         "rating '2' in the file, '6' in the results."),
    ({(0, "refresh_hz"): 75.0}, "sidecar's 'sittings[0].display.refresh_hz' is 60.0 in the file "
                                "but 75.0 from the results. A session"),
])
def test_an_imported_session_that_differs_is_refused(study, tmp_path, capsys, changes, message):
    data = tmp_path / "data"
    assert _import(study, [_write_lines(tmp_path / "a.txt", _fake_results(study, n=3))], data) == 0
    before = _files(data)
    capsys.readouterr()
    other = _fake_results(study, observer="02", n=2)  # a new session in the same batch
    changed = _write_lines(tmp_path / "b.txt", _fake_results(study, n=4, changes=changes) + other)
    assert _import(study, [changed], data) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert "A session file is never overwritten, so nothing was written" in err
    assert _files(data) == before  # not even observer 02's session


def test_a_lab_session_of_the_same_name_is_refused(study, tmp_path, capsys):
    data = tmp_path / "data"
    results = _write_lines(tmp_path / "a.txt", _fake_results(study, n=3))
    assert _import(study, [results], data) == 0
    json_path = next((data / "sub-01").glob("*_beh.json"))
    document = json.loads(json_path.read_text())
    del document["platform"]
    json_path.write_text(json.dumps(document))
    before = _files(data)
    capsys.readouterr()
    assert _import(study, [results], data) == 1
    assert "is there as a lab session (written by run), not imported from the online study" in \
        capsys.readouterr().err
    assert _files(data) == before


def test_import_reports_trials_after_a_missing_one(study, tmp_path, capsys):
    records = _fake_results(study, n=5)
    del records[3]  # trial 3
    assert _import(study, [_write_lines(tmp_path / "r.txt", records)], tmp_path / "data") == 0
    assert ("2 of 8 trials in" in (out := capsys.readouterr().out)
            and "trials 4, 5 not written: trial 3 is missing from the results" in out)


@pytest.mark.parametrize("changes, message", [
    ({(1, "study_id"): "0000000000000000"},
     "column 'study_id': the record belongs to the online study '0000000000000000', but "
     "--schedule, --walkers and --settings give the study"),
    ({(2, "walker_id"): "w099"}, "column 'walker_id': trial 2 showed 'w099' from phase"),
    ({(2, "start_phase_rad"): 0.5}, "plans"),
    ({(1, "rating"): 7}, "column 'rating': 7 is outside the allowed range [1, 6]"),
    ({(1, "rt_s"): None}, "column 'rt_s': a rating needs its rt_s"),
    ({(1, "n_frames"): "many"}, "column 'n_frames': 'many' is not a number"),
    ({(1, "n_frames"): 2.5}, "column 'n_frames': 2.5 is not a whole number"),
    ({(1, "type"): "walk"}, "column 'type': 'walk' is not a record type"),
    ({(0, "px_per_deg"): None}, "column 'px_per_deg': a sitting record needs a value here"),
    ({(1, "observer"): "77"}, "column 'observer': Observer '77' is not in the schedule"),
    ({(1, "session"): 9}, "Observer '01' has sessions 1, 2, 3 in the schedule, not 9"),
    ({(1, "sitting"): 2}, "column 'sitting': no sitting record 2 of observer 01 session 1"),
    ({(3, "simulated"): True}, "simulated and human answers may not share a session"),
])
def test_import_refuses_results_that_disagree(study, tmp_path, capsys, changes, message):
    results = _write_lines(tmp_path / "r.txt", _fake_results(study, changes=changes))
    assert _import(study, [results], tmp_path / "data") == 1
    err = capsys.readouterr().err
    assert message in err and f"{results}, line " in err
    assert "Traceback" not in err
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").rglob("*.csv"))


def test_import_refuses_malformed_files(study, tmp_path, capsys):
    bad_json = tmp_path / "bad.txt"
    bad_json.write_text('{"type": "trial"}\n{"type": \n')
    assert _import(study, [bad_json], tmp_path / "data") == 1
    assert f"{bad_json}, line 2: not a JSON record" in capsys.readouterr().err
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("observer,rating\n01,3\n")
    assert _import(study, [bad_csv], tmp_path / "data") == 1
    assert "line 1: neither JSON lines (JATOS result data) nor a CSV download" in \
        capsys.readouterr().err
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    assert _import(study, [empty], tmp_path / "data") == 1
    assert "No trial records in" in capsys.readouterr().err
    assert _import(study, [tmp_path / "missing.txt"], tmp_path / "data") == 1
    assert "missing.txt: no such file" in capsys.readouterr().err


def test_import_refuses_two_different_records_of_one_trial(study, tmp_path, capsys):
    a = _write_lines(tmp_path / "a.txt", _fake_results(study))
    b = _write_lines(tmp_path / "b.txt", _fake_results(study, changes={(2, "rating"): 6}))
    assert _import(study, [a, a], tmp_path / "same") == 0  # the same records twice: taken once
    assert len(read_rows(next((tmp_path / "same" / "sub-01").glob("*_beh.csv")))) == 3
    capsys.readouterr()
    assert _import(study, [a, b], tmp_path / "data") == 1
    assert f"observer 01 session 1 trial 2 differs from its record in {a}, line 3" in \
        capsys.readouterr().err


def test_import_with_other_settings_is_refused(study, tmp_path, capsys):
    results = _write_lines(tmp_path / "r.txt", _fake_results(study))
    assert experiment_main(["import-online", str(results), "--schedule", str(study["schedule"]),
                            "--walkers", str(study["walkers"]), "--data-dir",
                            str(tmp_path / "data")]) == 1  # default settings, not the export's
    assert "give the schedule, walker set and settings the study was exported with" in \
        capsys.readouterr().err


def test_results_of_an_export_by_another_version_name_both_versions(study, tmp_path, capsys,
                                                                     monkeypatch):
    """An upgrade between export and import: the refusal says so first, not that the inputs are
    wrong, and whether they are the study's with the export's version."""
    monkeypatch.setattr("experiment.online.study.__version__", "0.0.9")  # the export's version
    old = build_study(read_schedule(study["schedule"]), read_walker_set(study["walkers"]),
                      study["walkers"], load_settings(study["settings"]))
    monkeypatch.undo()
    results = _write_lines(tmp_path / "r.txt", _fake_results({**study, "document": old}))
    this = study["document"]["software_version"]
    first = (f"{results}, line 1, column 'study_id': the record comes from the online study "
             f"'{old['study_id']}', exported with eigenwalkers 0.0.9, and this is eigenwalkers "
             f"{this}: results are imported with the version that exported the study (its id "
             "includes the version, as another version may plan the sessions or fill in the "
             "settings otherwise). Install eigenwalkers 0.0.9 (its wheel or a checkout of it, in "
             "a venv of its own) and import with it")
    assert _import(study, [results], tmp_path / "data") == 1
    err = capsys.readouterr().err
    assert (f"{first}; --schedule, --walkers and --settings are the study's (with version 0.0.9 "
            "they give its id)") in err
    assert experiment_main(["import-online", str(results), "--schedule", str(study["schedule"]),
                            "--walkers", str(study["walkers"]), "--data-dir",
                            str(tmp_path / "data")]) == 1  # and the default settings
    err = capsys.readouterr().err
    assert (f"{first}, with the schedule, walker set and settings the study was exported "
            "with") in err
    assert "--settings give the study" not in err
    assert not (tmp_path / "data").exists()


def test_study_document_is_the_same_for_the_same_inputs(study):
    walker_set = read_walker_set(study["walkers"])
    settings = load_settings(study["settings"])
    again = build_study(read_schedule(study["schedule"]), walker_set, study["walkers"], settings)
    assert again["study_id"] == study["document"]["study_id"]
    other = build_study(read_schedule(study["schedule"]), walker_set, study["walkers"],
                        load_settings())
    assert other["study_id"] != again["study_id"]


def test_export_study_writes_all_or_nothing(study, tmp_path, monkeypatch):
    import experiment.online.export as export

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(export, "script_json", broken)
    with pytest.raises(OSError, match="disk full"):
        export_study(tmp_path / "out", study["document"])
    assert list(tmp_path.iterdir()) == []


@browser_test
@pytest.mark.parametrize("clicks, rating, n_clicks", [
    ([[0.49, 4]], 4, 1),               # in the last frame of a 0.5 s display: counts
    ([[0.1, 2], [0.49, 5]], 5, 2),     # a later click changes the choice, in the last frame
    ([[0.51, 3]], 3, 1),               # after the display: the buttons waited for it
])
def test_plugin_counts_a_click_in_the_last_frame(study, chromium, clicks, rating, n_clicks):
    """One eigenwalker-rating trial on its own (the plugin as a study would use it)."""
    document = study["document"]
    page = chromium.new_page(viewport=VIEWPORT)
    page.goto((study["out"] / "index.html").as_uri() + "?observer=nobody")
    page.wait_for_function("document.body.dataset.ewDone === 'error'")
    data = page.evaluate("""([walker, settings, clicks]) => new Promise(resolve => {
        const jsPsych = initJsPsych({display_element: "ew-display"});
        jsPsych.run([{type: window.jsPsychEigenwalkerRating, walker, omega_scale: 100,
                      azimuth_deg: 30, height_deg: 5, px_per_deg: 40, frame_period_s: 1 / 60,
                      stimulus_s: 0.5, blank_s: 0.1, buttons: settings.buttons,
                      colours: settings.colours, left_label: "happy", right_label: "sad",
                      simulated_clicks: clicks, on_finish: resolve}]);
    })""", [document["walkers"]["w002"], document["settings"], clicks])
    page.close()
    assert data["rating"] == rating and data["n_clicks"] == n_clicks
    # The RT is the last click's (not the first's): a planned click is dispatched at the first
    # frame at or after its time, so the RT is that time or a frame more, later on a loaded
    # machine by its late frames (a callback 190 ms late made it 0.68 s for 0.49 s), which the
    # dropped count holds during the display but nothing after it.
    frame = 1 / 60
    assert clicks[-1][0] - frame <= data["rt_s"] <= (
        clicks[-1][0] + (data["n_dropped"] + 2) * frame + 0.5)
    assert data["n_frames"] + data["n_dropped"] == 30


@browser_test
def test_virtual_chinrest_sets_the_pixels_per_degree(tmp_path, chromium):
    """size = "chinrest": the card gives px/mm, the blind spot the distance, and the session's
    sitting record says so; px_per_deg = px/mm × distance × π/180 (PsychoPy's 'deg' units)."""
    walkers = make_walker_folder(tmp_path / "walkers", 2)
    schedule = make_schedule_file(tmp_path / "s.csv", 1, viewpoints=(0,))
    settings_path = write_toml(tmp_path / "t.toml", "[timing]\nstimulus_s = 0.5\nblank_s = 0.2\n"
                               "[online]\nblindspot_reps = 1\n[design]\nviewpoints_deg = [0]\n")
    out = tmp_path / "export"
    assert experiment_main(["export-online", "--schedule", str(schedule), "--walkers",
                            str(walkers), "--settings", str(settings_path), "--out", str(out)]) == 0
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto(out.as_uri() + "/index.html?observer=01")
    assert "You will see 2 walkers: at least 1 s in all." in page.locator(".ew-message").inner_text()
    page.locator("button.ew-continue").click()
    card = page.locator("#item").bounding_box()  # drag the card's corner: 250 -> 323 px wide
    page.mouse.move(card["x"] + card["width"] - 3, card["y"] + card["height"] - 3)
    page.mouse.down()
    page.mouse.move(card["x"] + card["width"] + 70, card["y"] + card["height"] + 45, steps=5)
    page.mouse.up()
    page.get_by_text("Click here when the image is the correct size").click()
    assert page.evaluate("getComputedStyle(document.body).backgroundColor") == "rgb(255, 255, 255)"
    # Each key waits for what a person would see first: the keys reach the plugin only once the
    # display element has the focus back (a timer after the click), and the ball must be moving.
    page.wait_for_function("document.getElementById('virtual-chinrest-circle') !== null && "
                           "document.activeElement.id === 'ew-display'", timeout=10_000)
    start = page.evaluate("document.getElementById('virtual-chinrest-circle').style.left")
    page.keyboard.press("Space")  # the ball starts
    page.wait_for_function("parseInt(document.getElementById('virtual-chinrest-circle').style.left)"
                           f" < {float(start.removesuffix('px'))} - 100", timeout=10_000)
    page.keyboard.press("Space")  # "the ball has disappeared"
    page.wait_for_function("document.body.dataset.ewPhase !== undefined", timeout=10_000)
    state = page.evaluate("window.eigenwalkersOnline.state")
    context.close()
    chinrest, sitting = state["chinrest"], state["records"][0]
    assert sitting["size_method"] == "chinrest"
    assert sitting["chinrest_px_per_mm"] == chinrest["px2mm"] == pytest.approx(
        chinrest["item_width_px"] / 85.6, abs=0.01)
    assert sitting["px_per_deg"] == pytest.approx(
        chinrest["px2mm"] * chinrest["view_dist_mm"] * math.pi / 180, rel=1e-12)
    assert sitting["chinrest_view_dist_mm"] == chinrest["view_dist_mm"] > 0


def test_the_mixed_model_takes_the_platform_when_both_ran():
    """A planted online − lab shift of 0.8 points is recovered as the platform effect, and the
    viewpoint contrasts stay those planted (+0.5 at 30°, −0.4 at 90°)."""
    import pandas as pd

    from analysis.viewpoint import fit_viewpoint_model, viewpoint_text

    rng = np.random.default_rng(11)
    walkers = {f"w{k:02d}": rng.normal(0, 0.7) for k in range(30)}
    rows = []
    for o in range(8):
        observer, platform, bias = f"{o + 1:02d}", "online" if o % 2 else "lab", rng.normal(0, 0.3)
        for view, shift in ((0, 0.0), (30, 0.5), (90, -0.4)):
            for w, effect in walkers.items():
                rows.append({"observer": observer, "walker_id": w, "viewpoint_deg": view,
                             "scale": "happy:sad", "included": True, "platform": platform,
                             "score": 3.5 + effect + bias + shift + 0.8 * (platform == "online")
                                      + rng.normal(0, 0.5)})
    trials = pd.DataFrame(rows)
    model = fit_viewpoint_model(trials, "happy:sad")
    fixed = model.fixed.set_index("term")["estimate"]
    assert model.formula == "score ~ C(viewpoint) + C(platform, Treatment('lab'))"
    assert fixed["C(platform, Treatment('lab'))[T.online]"] == pytest.approx(0.8, abs=0.3)
    assert fixed["C(viewpoint)[T.30]"] == pytest.approx(0.5, abs=0.1)
    assert fixed["C(viewpoint)[T.90]"] == pytest.approx(-0.4, abs=0.1)
    assert model.wald_df == 2  # the viewpoint test leaves the platform out
    assert "Lab and online sessions: score ~ C(viewpoint) + C(platform" in viewpoint_text([model])
    lab_only = fit_viewpoint_model(trials.assign(platform="lab"), "happy:sad")
    assert lab_only.formula == "score ~ C(viewpoint)"
    assert "Lab and online" not in viewpoint_text([lab_only])


def test_a_sidecar_with_an_unknown_platform_is_refused(study, tmp_path):
    from analysis.sessionfile import RatingsError
    from analysis.sidecars import read_sidecar

    assert _import(study, [_write_lines(tmp_path / "r.txt", _fake_results(study))],
                   tmp_path / "data") == 0
    csv_path = next((tmp_path / "data").rglob("*_beh.csv"))
    document = json.loads(csv_path.with_suffix(".json").read_text())
    assert document["platform"] == "online" and read_sidecar(csv_path).platform == "online"
    csv_path.with_suffix(".json").write_text(json.dumps({**document, "platform": "phone"}))
    with pytest.raises(RatingsError, match="'platform' is 'phone'; expected one of 'lab', 'online'"):
        read_sidecar(csv_path)
    del document["platform"]
    csv_path.with_suffix(".json").write_text(json.dumps(document))
    assert read_sidecar(csv_path).platform == "lab"


def test_import_waits_for_no_sitting_of_the_same_observer(study, tmp_path, capsys):
    """While `experiment run` holds observer 01's lock, its import is refused (another process)."""
    import subprocess
    import sys

    data_dir = tmp_path / "data"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from experiment.lock import lock_observer; "
         f"lock = lock_observer({str(data_dir)!r}, '01'); print('held', flush=True); "
         "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        results = _write_lines(tmp_path / "r.txt", _fake_results(study))
        assert _import(study, [results], data_dir) == 1
        err = capsys.readouterr().err
        assert "pid" in err and str(holder.pid) in err
        assert not list(data_dir.rglob("*_beh.csv"))
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
    assert _import(study, [results], data_dir) == 0


# -- Prolific on a static host: the lab's list of participants ------------------------------------
PIDS = ("5f0c0ffee0000000000000aa", "60aa11bb22cc33dd44ee55ff")
COMPLETION = "https://app.prolific.com/submissions/complete?cc=C1A2B3C4"


def _export_with_participants(tmp_path, table, *extra_args):
    walkers = make_walker_folder(tmp_path / "walkers", 4)
    schedule = make_schedule_file(tmp_path / "s.csv", 2, viewpoints=(0,))
    settings_path = write_toml(tmp_path / "t.toml", FAST.replace("blank_s = 0.6", "blank_s = 0.1")
                               + "[design]\nviewpoints_deg = [0]\n")
    participants = tmp_path / "participants.csv"
    participants.write_text(table)
    out = tmp_path / "export"
    status = experiment_main(["export-online", "--schedule", str(schedule), "--walkers",
                              str(walkers), "--settings", str(settings_path), "--out", str(out),
                              "--participants", str(participants), *extra_args])
    return status, out, participants


@browser_test
def test_a_prolific_link_takes_the_row_the_lab_listed(tmp_path, chromium, capsys):
    status, out, _ = _export_with_participants(
        tmp_path, f"PROLIFIC_PID,observer\n{PIDS[0]},02\n{PIDS[1]},01\n",
        "--completion-url", COMPLETION)
    assert status == 0
    assert "2 Prolific participant(s) mapped to their observers" in capsys.readouterr().out
    data = (out / "study-data.js").read_text()
    assert PIDS[0] not in data and PIDS[1] not in data  # only their digests are public
    document = _study_document(out)
    digest = hashlib.sha256(f"{document['study_id']}:{PIDS[0]}".encode()).hexdigest()
    assert document["participants"]["observers"][digest] == "02"
    readme = (out / "README.txt").read_text()
    assert "index.html?PROLIFIC_PID={{%PROLIFIC_PID%}}" in readme
    assert "This export lists 2 participant(s)." in readme

    # a static web host: the folder served as it is, by a plain HTTP server on this machine
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *args: None
    with http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        base = f"http://127.0.0.1:{server.server_address[1]}/index.html"
        context = chromium.new_context(viewport=VIEWPORT)
        page = context.new_page()
        page.goto(f"{base}?PROLIFIC_PID={PIDS[0]}&STUDY_ID=x&SESSION_ID=y&simulate=1")
        assert _wait_done(page) == "1"
        records = _records(page)
        back = page.locator("a.ew-complete")
        link = back.get_attribute("href"), back.inner_text()
        page.goto(f"{base}?PROLIFIC_PID=someone-not-listed&simulate=1")
        assert _wait_done(page) == "error"
        refusal = page.locator(".ew-error").inner_text()
        context.close()
        server.shutdown()
    assert {r["observer"] for r in records} == {"02"}
    assert records[0]["prolific_pid"] == PIDS[0] and records[0]["under_jatos"] is False
    assert [r["type"] for r in records] == ["sitting"] + ["trial"] * 4
    assert link == (COMPLETION, "Then return to Prolific to complete your submission")
    assert ("Your Prolific ID (someone-not-listed) is not on this study's list of participants"
            in refusal)


@browser_test
def test_a_prolific_link_without_a_list_or_jatos_is_told_why(study, chromium):
    context = chromium.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.goto((study["out"] / "index.html").as_uri() + f"?PROLIFIC_PID={PIDS[0]}")
    assert _wait_done(page) == "error"
    text = page.locator(".ew-error").inner_text()
    context.close()
    assert "exported without a list of Prolific participants (export-online --participants)" in text
    assert "does not run under JATOS" in text


@pytest.mark.parametrize("table, message", [
    ("pid,observer\nx,01\n", "line 1: the header must be PROLIFIC_PID,observer, not 'pid,observer'"),
    ("", "line 1: the header must be PROLIFIC_PID,observer, not 'an empty file'"),
    ("PROLIFIC_PID,observer\n", "no participants (one row per participant after the header"),
    ("PROLIFIC_PID,observer\nx,07\n", "line 2: observer '07' is not in the schedule (its "
                                      "observers: 01, 02)"),
    ("PROLIFIC_PID,observer\nx,01\ny\n", "line 3: needs a Prolific ID and an observer id"),
    ("PROLIFIC_PID,observer\nx,01\n,02\n", "line 3: needs a Prolific ID and an observer id"),
    ("PROLIFIC_PID,observer\nx,01\nx,02\n", "line 3: Prolific ID 'x' is given twice (line 2 too)"),
    ("PROLIFIC_PID,observer\nx,01\n\ny,01\n",
     "line 4: observer '01' is given to two participants ('x' on line 2 and 'y'); each schedule "
     "row is one person"),
])
def test_a_participant_list_that_cannot_be_used_is_refused(tmp_path, capsys, table, message):
    status, out, participants = _export_with_participants(tmp_path, table)
    err = capsys.readouterr().err
    assert status == 1 and f"error: --participants {participants}" in err and message in err
    assert not out.exists()


def test_a_missing_participant_list_is_named(tmp_path, capsys):
    status, out, participants = _export_with_participants(tmp_path, "")
    participants.unlink()
    assert experiment_main(["export-online", "--schedule", str(tmp_path / "s.csv"), "--walkers",
                            str(tmp_path / "walkers"), "--out", str(out), "--participants",
                            str(participants)]) == 1
    assert f"error: --participants {participants}: file not found" in capsys.readouterr().err


def test_import_refuses_two_prolific_participants_on_one_row(study, tmp_path, capsys):
    first = _write_lines(tmp_path / "a.txt", _fake_results(
        study, session=1, changes={(0, "prolific_pid"): PIDS[0]}))
    second = _write_lines(tmp_path / "b.txt", _fake_results(
        study, session=2, changes={(0, "prolific_pid"): PIDS[1]}))
    assert _import(study, [first, second], tmp_path / "data") == 1
    err = capsys.readouterr().err
    assert (f"observer 01's sittings come from 2 Prolific participants ({PIDS[0]} in {first}, "
            f"{PIDS[1]} in {second}): one schedule row is one person, so nothing was written") in err
    assert not (tmp_path / "data").exists() or not any((tmp_path / "data").rglob("*.csv"))
    # the same participant in both files is one person
    second = _write_lines(tmp_path / "b.txt", _fake_results(
        study, session=2, changes={(0, "prolific_pid"): PIDS[0]}))
    assert _import(study, [first, second], tmp_path / "data") == 0


@pytest.mark.parametrize("url", ["http://app.prolific.com/x", "app.prolific.com", "https://a b"])
def test_a_completion_link_that_is_not_https_is_refused(tmp_path, capsys, url):
    status, out, _ = _export_with_participants(tmp_path, "PROLIFIC_PID,observer\nx,01\n",
                                               "--completion-url", url)
    assert status == 1 and not out.exists()
    assert (f"error: --completion-url must be an https:// address (such as Prolific's "
            f"completion link), but got {url!r}.") in capsys.readouterr().err
