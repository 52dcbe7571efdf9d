// eigenwalkers online study: the lab's sessions in jsPsych 8 (see experiment/online/__init__.py).
//
// 1. The observer: ?observer=ID (a schedule id); else Prolific's PROLIFIC_PID looked up in the
//    lab's list (export-online --participants, for a static host); else under JATOS the next free
//    schedule row, handed out once per participant (PROLIFIC_PID, else JATOS's worker id) through
//    the batch session, so that two participants never get the same row.
// 2. Trials already recorded in this browser (localStorage) are skipped: a reload resumes at the
//    next trial, and first offers the records as a download.
// 3. The refresh period is measured (median of 60 animation-frame intervals), then pixels per
//    degree: the virtual chinrest (card -> px/mm, blind spot -> viewing distance) or the settings.
// 4. Instructions, then the observer's remaining sessions with a break between them; each trial is
//    stored as it ends (localStorage, and jatos.appendResultData under JATOS); at the end the
//    records are offered as a CSV download.
// ?simulate=1: a simulated observer clicks through real pointer events (pilots and tests).
(function () {
  "use strict";
  const STUDY = window.EIGENWALKERS_STUDY;
  const S = STUDY.settings;
  const FIELDS = STUDY.record_fields;
  const query = new URLSearchParams(window.location.search);
  // The link's parameters: the page's own, or under JATOS those of the link that started the study.
  const param = name => {
    const fromJatos = jatos && jatos.urlQueryParameters ? jatos.urlQueryParameters[name] : undefined;
    return fromJatos !== undefined ? String(fromJatos) : query.get(name);
  };
  let simulate = false;
  const AUTO_MS = 300;  // how long a simulated observer reads a message
  const state = { observer: null, ppd: null, sizeMethod: null, chinrest: null, periodMs: null,
                  unsent: 0, records: [], finished: false, error: null };
  let jatos = null;

  class UserError extends Error {}

  // -- records: localStorage always, JATOS when there ---------------------------------------------
  const storeKey = obs => `eigenwalkers:${STUDY.study_id}:${obs}`;
  function storedRecords(obs) {
    try { return JSON.parse(window.localStorage.getItem(storeKey(obs)) || "[]"); }
    catch (e) { return []; }
  }
  let sending = Promise.resolve();
  function keep(record) {
    state.records.push(record);
    try { window.localStorage.setItem(storeKey(state.observer), JSON.stringify(state.records)); }
    catch (e) { console.error("eigenwalkers: cannot store the record in this browser", e); }
    if (jatos) {
      const line = JSON.stringify(record) + "\n";
      state.unsent += 1;
      sending = sending.then(() => jatos.appendResultData(line))
        .then(() => { state.unsent -= 1; })
        .catch(e => console.error("eigenwalkers: JATOS did not take a record", e));
    }
  }

  function csvText(records) {
    const cell = v => {
      if (v === null || v === undefined) return "";
      const s = typeof v === "boolean" ? (v ? "true" : "false") : String(v);
      return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
    };
    return [FIELDS.join(","), ...records.map(r => FIELDS.map(f => cell(r[f])).join(","))].join("\n") + "\n";
  }
  function downloadLink(box, label) {
    const a = document.createElement("a");
    a.className = "ew-download";
    a.textContent = label;
    a.download = `eigenwalkers-${STUDY.study_id}-sub-${state.observer}.csv`;
    a.href = URL.createObjectURL(new Blob([csvText(state.records)], { type: "text/csv" }));
    const p = document.createElement("p");
    p.append(a);
    box.append(p);
  }

  function isoNow() {
    const d = new Date(), off = -d.getTimezoneOffset();
    const pad = n => String(Math.floor(Math.abs(n))).padStart(2, "0");
    return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())}T${pad(d.getHours())}:` +
      `${pad(d.getMinutes())}:${pad(d.getSeconds())}${off >= 0 ? "+" : "-"}${pad(off / 60)}:${pad(off % 60)}`;
  }

  // -- the observer ---------------------------------------------------------------------------
  // The page carries sha256(study_id:PROLIFIC_PID) of each listed participant, not the IDs
  // (experiment/online/participants.py); crypto.subtle needs https://, localhost or a file URL.
  async function sha256Hex(text) {
    if (!window.crypto || !window.crypto.subtle) {
      throw new UserError("This page must be opened over https:// to check your Prolific ID. " +
        "Please write to the researcher.");
    }
    const bytes = await window.crypto.subtle.digest("SHA-256", new TextEncoder().encode(text));
    return Array.from(new Uint8Array(bytes), b => b.toString(16).padStart(2, "0")).join("");
  }
  async function chooseObserver() {
    const given = param("observer");
    if (given !== null) {
      if (!STUDY.observers.includes(given)) {
        throw new UserError(`The observer id "${given}" is not in this study's schedule ` +
          `(${STUDY.observers.join(", ")}). Please check the link you were given.`);
      }
      return given;
    }
    const pid = param("PROLIFIC_PID");
    if (pid && STUDY.participants) {  // export-online --participants: the lab's list
      const observer = STUDY.participants.observers[await sha256Hex(`${STUDY.study_id}:${pid}`)];
      if (observer === undefined) {
        throw new UserError(`Your Prolific ID (${pid}) is not on this study's list of ` +
          "participants. Please return the study on Prolific, or write to the researcher.");
      }
      return observer;
    }
    const participant = pid || (jatos ? String(jatos.workerId) : null);
    if (!jatos && pid) {
      throw new UserError("This study cannot give you a place: it was exported without a list " +
        "of Prolific participants (export-online --participants) and it does not run under " +
        "JATOS. Please write to the researcher.");
    }
    if (!jatos || !participant) {
      throw new UserError("This link does not say who you are: it needs ?observer=ID (one of " +
        `${STUDY.observers.join(", ")}), or the study must run under JATOS.`);
    }
    const key = "eigenwalkers_observers";
    for (let attempt = 0; attempt < 50; attempt++) {
      const assigned = jatos.batchSession.get(key) || {};
      if (assigned[participant]) return assigned[participant];
      const taken = new Set(Object.values(assigned));
      const free = STUDY.observers.find(o => !taken.has(o));
      if (free === undefined) {
        throw new UserError("All places in this study are taken. Thank you for your interest.");
      }
      try {
        await jatos.batchSession.set(key, { ...assigned, [participant]: free });
        return free;
      } catch (e) {  // another participant changed the batch session first: read it again
        await new Promise(r => setTimeout(r, 100 + 400 * Math.random()));
      }
    }
    throw new UserError("Could not reserve a place in the study; please reload the page.");
  }

  // -- the refresh period ---------------------------------------------------------------------
  function measureRefresh(n = 60, warmup = 10) {
    return new Promise(resolve => {
      const stamps = [];
      const step = now => {
        stamps.push(now);
        if (stamps.length < warmup + n + 1) { requestAnimationFrame(step); return; }
        const iv = stamps.slice(warmup).map((x, i, a) => (i ? x - a[i - 1] : null)).slice(1);
        const sorted = iv.slice().sort((a, b) => a - b), m = sorted.length >> 1;
        resolve(sorted.length % 2 ? sorted[m] : 0.5 * (sorted[m - 1] + sorted[m]));
      };
      requestAnimationFrame(step);
    });
  }

  // -- the timeline ---------------------------------------------------------------------------
  function message(paragraphs, button, extra = null, fullscreen = false) {
    return { type: window.jsPsychEigenwalkerMessage, paragraphs, button, extra, fullscreen,
             auto_continue_ms: simulate ? AUTO_MS : null };
  }

  function fitsWindow() {  // buttons and walker inside the window at the measured size
    const b = S.buttons, ppd = state.ppd;
    const rowDeg = b.n_buttons * b.width_deg + (b.n_buttons - 1) * b.gap_deg;
    const topDeg = Math.max(b.y_deg + b.height_deg / 2, S.stimulus.height_deg / 2 + S.stimulus.dot_size_deg);
    return rowDeg * ppd <= window.innerWidth && 2 * topDeg * ppd <= window.innerHeight;
  }

  function sittingRecord(session, sitting, firstTrial, startedAt) {
    const c = state.chinrest || {};
    return {
      type: "sitting", study_id: STUDY.study_id, observer: state.observer, session: session.session,
      sitting, first_trial: firstTrial, started_at: startedAt, recorded_at: isoNow(),
      simulated: simulate, software_version: STUDY.software_version,
      user_agent: navigator.userAgent, refresh_hz: 1000 / state.periodMs,
      frame_period_s: state.periodMs / 1000, px_per_deg: state.ppd, size_method: state.sizeMethod,
      chinrest_px_per_mm: c.px2mm ?? null, chinrest_view_dist_mm: c.view_dist_mm ?? null,
      chinrest_px_per_deg: c.px2deg ?? null, chinrest_item_width_px: c.item_width_px ?? null,
      device_pixel_ratio: window.devicePixelRatio || 1, window_width_px: window.innerWidth,
      window_height_px: window.innerHeight, screen_width_px: window.screen.width,
      screen_height_px: window.screen.height, under_jatos: jatos !== null,
      prolific_pid: param("PROLIFIC_PID"),
    };
  }

  function sessionTrials(session, remaining, earlier) {
    const sitting = earlier.filter(r => r.type === "sitting").length + 1;
    const first = earlier.find(r => r.type === "sitting");
    const run = { startedAt: first ? first.started_at : null, zero: 0 };
    return remaining.map((k, i) => {
      const [walkerId, phase] = session.trials[k];
      const clicks = session.simulated_clicks ? session.simulated_clicks[k]
        : [[0.5, 1 + (k % S.buttons.n_buttons)]];  // no trait to simulate: the buttons in turn
      return {
        type: window.jsPsychEigenwalkerRating,
        walker: STUDY.walkers[walkerId], omega_scale: STUDY.omega_scale,
        azimuth_deg: session.viewpoint_deg, elevation_deg: S.stimulus.elevation_deg,
        height_deg: S.stimulus.height_deg, reference_height_mm: STUDY.reference_height_mm,
        start_phase_rad: phase, dot_size_deg: S.stimulus.dot_size_deg,
        px_per_deg: () => state.ppd, frame_period_s: () => state.periodMs / 1000,
        stimulus_s: S.timing.stimulus_s, blank_s: S.timing.blank_s,
        response_timeout_s: S.timing.response_timeout_s === "inf" ? Infinity : S.timing.response_timeout_s,
        buttons: S.buttons, colours: S.colours,
        left_label: session.left_label, right_label: session.right_label,
        simulated_clicks: simulate ? clicks : null,
        keep_frame_intervals: param("keep_frames") === "1",
        on_start: () => {
          if (i > 0) return;
          run.zero = performance.now();
          run.startedAt = run.startedAt || isoNow();
          keep(sittingRecord(session, sitting, k + 1, run.startedAt));
        },
        on_finish: data => {
          keep({
            type: "trial", study_id: STUDY.study_id, observer: state.observer,
            session: session.session, sitting, trial: k + 1, walker_id: walkerId,
            start_phase_rad: phase, rating: data.rating, rt_s: data.rt_s,
            stim_onset_s: data.stim_onset_s - run.zero / 1000, stim_duration_s: data.stim_duration_s,
            n_frames: data.n_frames, n_dropped: data.n_dropped, n_clicks: data.n_clicks,
            n_early_presses: data.n_early_presses, longest_frame_s: data.longest_frame_s,
            js_ms_median: data.js_ms_median, js_ms_max: data.js_ms_max, simulated: simulate,
            started_at: run.startedAt, recorded_at: isoNow(),
            software_version: STUDY.software_version,
          });
        },
      };
    });
  }

  function leastDuration(nTrials) {  // as experiment.settings.Timing.least_duration
    const seconds = Math.round(nTrials * (S.timing.stimulus_s + S.timing.blank_s));
    if (seconds < 60) return `${seconds} s`;
    const minutes = Math.round(seconds / 60);
    return minutes < 60 ? `${minutes} min` : `${Math.floor(minutes / 60)} h ${minutes % 60} min`;
  }

  function keepFocus() {
    setTimeout(() => {
      if (document.activeElement === document.body) document.getElementById("ew-display").focus();
    }, 0);
  }

  function buildTimeline() {
    const mine = STUDY.sessions.filter(s => s.observer === state.observer)
      .sort((a, b) => a.session - b.session);
    const n = mine.length, b = S.buttons;
    const done = new Set(state.records.filter(r => r.type === "trial").map(r => `${r.session}:${r.trial}`));
    const todo = mine.map(s => ({ session: s,
      remaining: s.trials.map((_, k) => k).filter(k => !done.has(`${s.session}:${k + 1}`)) }))
      .filter(x => x.remaining.length);
    const timeline = [];
    if (state.records.length) {
      timeline.push(message([
        `Welcome back. ${done.size} of your answers are saved in this browser.`,
        todo.length ? `You continue with session ${todo[0].session.session} at walker ` +
          `${todo[0].remaining[0] + 1} of ${todo[0].session.trials.length}.` : "You have finished every session.",
      ], todo.length ? "Continue" : "Close", box => downloadLink(box, "Download the answers saved so far")));
    }
    if (!todo.length) return timeline;
    const first = todo[0].session;
    const nLeft = todo.reduce((sum, x) => sum + x.remaining.length, 0);
    const sessions = todo.length === 1 ? (n === 1 ? "" : ` in session ${first.session} of ${n}`)
      : todo.length === n ? ` in ${n} sessions, with a break between them`
      : ` in the ${todo.length} of your ${n} sessions still to do, with a break between them`;
    timeline.push(message([
      `You will see ${nLeft} walkers${sessions}: at least ${leastDuration(nLeft)} in all. Each ` +
        "walker is shown as a few moving dots.",
      `Rate how ${first.scale.split(":")[0]} or ${first.scale.split(":")[1]} each walker looks by ` +
        `clicking one of the ${b.n_buttons} buttons at the top: the leftmost means most ` +
        `${first.left_label}, the rightmost most ${first.right_label}. You can change your choice ` +
        "while the walker is shown; after it has gone, the buttons stay until you click one.",
      "Please sit at a comfortable distance from the screen and keep it while you take part.",
    ], "Begin (full screen)", null, true));
    if (state.sizeMethod === "chinrest") {
      timeline.push({
        type: window.jsPsychVirtualChinrest, blindspot_reps: S.online.blindspot_reps,
        resize_units: "none", viewing_distance_report: "none",
        on_start: () => {  // its black square and red ball need a light page; it reads the keys
          document.body.classList.add("ew-light");  // of the display element, which must keep
          document.addEventListener("click", keepFocus, true);  // the focus after its button goes
        },
        on_finish: data => {
          document.body.classList.remove("ew-light");
          document.removeEventListener("click", keepFocus, true);
          state.chinrest = data;
          state.ppd = data.px2mm * data.view_dist_mm * Math.PI / 180;  // PsychoPy's 'deg' units
        },
      });
    }
    timeline.push({
      timeline: [message(["The window is too small for the study. Please make it larger (or " +
        "full screen), then continue."], "Continue", null, true)],
      conditional_function: () => !simulate && !fitsWindow(),
      loop_function: () => !fitsWindow(),
    });
    todo.forEach((x, i) => {
      if (i > 0) {
        timeline.push(message([`Session ${todo[i - 1].session.session} of ${n} is finished. Take a ` +
          `short break.`, `Click when you are ready for session ${x.session.session}.`], "Continue"));
      }
      const earlier = state.records.filter(r => r.session === x.session.session);
      timeline.push(...sessionTrials(x.session, x.remaining, earlier));
    });
    return timeline;
  }

  function showEnd() {
    state.finished = true;
    const display = document.getElementById("ew-display");
    const box = document.createElement("div");
    box.className = "ew-message";
    const p = document.createElement("p");
    p.textContent = "Thank you! All sessions are finished.";
    box.append(p);
    if (!jatos) {
      const q = document.createElement("p");
      q.textContent = "Please download your answers and send the file to the experimenter:";
      box.append(q);
    }
    downloadLink(box, "Download your answers (CSV)");
    if (!jatos && STUDY.completion_url) {  // export-online --completion-url (e.g. Prolific's)
      const r = document.createElement("p");
      const a = document.createElement("a");
      a.className = "ew-complete";
      a.href = STUDY.completion_url;
      a.textContent = "Then return to Prolific to complete your submission";
      r.append(a);
      box.append(r);
    }
    display.replaceChildren(box);
    document.body.dataset.ewDone = "1";
    if (jatos) sending.then(() => jatos.endStudy(true, "finished"));
  }

  function showError(err) {
    state.error = String(err.message || err);
    const box = document.createElement("div");
    box.className = "ew-message ew-error";
    const p = document.createElement("p");
    p.textContent = err instanceof UserError ? err.message : `Something went wrong: ${state.error}`;
    box.append(p);
    document.getElementById("ew-display").replaceChildren(box);
    document.body.dataset.ewDone = "error";
    if (!(err instanceof UserError)) console.error(err);
  }

  async function start() {
    try {
      simulate = param("simulate") === "1";
      document.getElementById("ew-display").replaceChildren();  // the loading note
      state.observer = await chooseObserver();
      state.records = storedRecords(state.observer);
      state.periodMs = await measureRefresh();
      if (S.online.size === "chinrest" && !simulate) state.sizeMethod = "chinrest";
      else {
        state.sizeMethod = "settings";
        state.ppd = S.online.px_per_deg;
      }
      const jsPsych = initJsPsych({ display_element: "ew-display", on_finish: showEnd });
      window.eigenwalkersOnline.jsPsych = jsPsych;
      const timeline = buildTimeline();
      if (!timeline.length) { showEnd(); return; }
      await jsPsych.run(timeline);
    } catch (err) {
      showError(err);
    }
  }

  window.eigenwalkersOnline = { state, csvText: () => csvText(state.records) };
  const begin = () => {
    if (window.jatos) { jatos = window.jatos; jatos.onLoad(start); } else start();
  };
  if (!window.jatos && window.location.pathname.includes("/publix/")) {  // served by JATOS
    const s = document.createElement("script");
    s.src = "jatos.js";
    s.onload = begin;
    s.onerror = begin;
    document.head.append(s);
  } else if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", begin);
  } else {
    begin();
  }
})();
