"""Writing an analysis to its output folder, all or nothing, and never over anything else.

Everything is written into a new hidden sibling folder, which becomes OUT_DIR only when it is
complete, so a failure leaves OUT_DIR as it was (:func:`stimuli.outputs.write_folder`; a run that
was killed leaves that hidden folder, which the next run removes). The last file written is the
manifest ``analysis-run.json``, which lists every file of the run.

OUT_DIR may be new or empty. A non-empty OUT_DIR is replaced only with ``overwrite`` and only when it
is the output of an earlier run (:func:`check_previous_run`): it holds that run's manifest, nothing
that the manifest does not list, and no session data file (``*_beh.csv``). Anything else is refused
with a message that names the folder and what is in it; a folder that holds (or is inside) the
ratings or a walker set is refused in any case. The replacement moves the earlier output aside (after
checking it again), moves the new one into place, and then deletes only the files the earlier
manifest lists; whatever else has appeared meanwhile is kept, and the folder that holds it is named
in a warning.

Files (see the README's "Analysing ratings"):

``ratings_long.csv``, ``sessions.csv``, ``mean_ratings.csv``, ``reliability.csv``,
``viewpoint_effects.txt`` (these five only with ratings), ``axis_metrics.csv``, ``axes.json``,
``predictions.csv`` (with ``--predict``), ``figures/*.png``, ``figures/*.gif``, ``report.html``,
``analysis-run.json``.
"""

from __future__ import annotations

import functools
import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from stimuli import __version__
from stimuli.axes import write_axes
from stimuli.outputs import Manifest, check_output_folder, check_previous_output, write_folder

from . import figures as fig
from .pipeline import Analysis
from .predict import LINEARISATION, prediction_table
from .report import build_report, count
from .viewpoint import viewpoint_text
from .workers import run_jobs

logger = logging.getLogger(__name__)

TRIAL_COLUMNS = ("observer", "scale", "axis", "session", "viewpoint_deg", "trial", "walker_id",
                 "rating", "score", "rt_s", "left_label", "right_label", "stim_onset_s",
                 "stim_duration_s", "n_frames", "n_dropped", "seed", "simulated", "started_at",
                 "software_version", "platform", "included", "exclusion", "source", "line")


MANIFEST = "analysis-run.json"
MANIFEST_FORMAT = "eigenwalkers-analysis-run"


def manifest(analysis: Analysis | None = None, command: str = "") -> Manifest:
    """The manifest of an ``analysis run`` output (``analysis-run.json``, listing every file)."""
    details = {} if analysis is None else {"software_version": __version__,
                                           "created_at": analysis.created_at, "command": command}
    return Manifest(MANIFEST, MANIFEST_FORMAT, "eigenwalkers analyse", "analysis", details)


def check_previous_run(folder: Path | str, shown: Path | str | None = None) -> list[str]:
    """Check that ``folder`` is the output of an earlier ``analysis run`` and nothing more
    (:func:`stimuli.outputs.check_previous_output`); returns the files replacing it deletes."""
    return check_previous_output(folder, manifest(), shown)


def check_out_dir(out_dir: Path | str, *, overwrite: bool = False,
                  protected: tuple[Path | str, ...] = ()) -> Path:
    """Refuse an output folder that overlaps the inputs (``protected``), or is not empty and not
    an earlier run's output (:func:`stimuli.outputs.check_output_folder`); returns it resolved.

    Raises
    ------
    FileExistsError, ValueError
    """
    return check_output_folder(out_dir, inputs=protected, overwrite=overwrite,
                               manifest=manifest())


def _write_csv(frame: pd.DataFrame, path: Path) -> None:
    frame.to_csv(path, index=False, float_format="%.10g", lineterminator="\n")


def _rating_tables(analysis: Analysis, folder: Path) -> list[Path]:
    data = analysis.ratings
    trials = data.trials.copy()
    trials["source"] = [os.path.relpath(s, data.folder) for s in trials["source"]]
    trials["simulated"] = np.where(trials["simulated"], "true", "false")
    trials["included"] = np.where(trials["included"], "true", "false")
    sessions = data.sessions.copy()
    for column in ("complete", "simulated", "dropped_frames_warning"):
        sessions[column] = np.where(sessions[column], "true", "false")
    written = []
    for name, frame in (("ratings_long.csv", trials[list(TRIAL_COLUMNS)]),
                        ("sessions.csv", sessions), ("mean_ratings.csv", analysis.means),
                        ("reliability.csv", analysis.reliability)):
        _write_csv(frame, folder / name)
        written.append(folder / name)
    (folder / "viewpoint_effects.txt").write_text(viewpoint_text(analysis.viewpoint_models),
                                                  encoding="utf-8")
    written.append(folder / "viewpoint_effects.txt")
    return written


def _tables(analysis: Analysis, folder: Path) -> list[Path]:
    written = _rating_tables(analysis, folder) if analysis.ratings is not None else []
    _write_csv(axis_metrics(analysis), folder / "axis_metrics.csv")
    written.append(folder / "axis_metrics.csv")
    if analysis.sensitivity is not None and len(analysis.sensitivity):
        table = analysis.sensitivity.copy()
        table["chosen"] = np.where(table["chosen"], "true", "false")
        _write_csv(table, folder / "k_sensitivity.csv")
        written.append(folder / "k_sensitivity.csv")
    if analysis.axes:
        written.append(write_axes_file(analysis, folder / "axes.json"))
    if analysis.predictions is not None:
        _write_csv(prediction_table(analysis.predictions), folder / "predictions.csv")
        written.append(folder / "predictions.csv")
    return written


def write_axes_file(analysis: Analysis, path: Path, *, software_version: str = __version__
                    ) -> Path:
    """Write the analysis's ``axes.json`` (:func:`stimuli.axes.write_axes`) into a new file."""
    return write_axes(path, analysis.space, [r.axis for r in analysis.axes],
                      software_version=software_version, created_at=analysis.created_at,
                      population=analysis.population, linearisation=LINEARISATION)


METRIC_COLUMNS = ("axis", "kind", "target", "unit", "n_walkers", "n_excluded", "r2", "loo_r",
                  "loo_q2", "loo_accuracy", "permutation_p", "n_permutations", "sd",
                  "target_change_per_sd", "loo_refitted_r", "loo_refitted_accuracy", "groups",
                  "group_r", "group_accuracy", "group_refitted_r", "group_refitted_accuracy",
                  "noise_ceiling", "r_over_ceiling", "pattern_cosine", "pattern_sd",
                  "permutation_p_text")
"""Columns of ``axis_metrics.csv``: the first 14 as before; ``loo_refitted_*`` leave-one-out
with the space refitted without each walker; ``group_*`` leave-one-group-out (with ``--groups``),
in the fixed and the refitted space; ``r_over_ceiling`` the headline r (leave-one-group-out with
groups, else leave-one-out) over the noise ceiling of a rated axis; ``permutation_p_text`` the
p-value as the report prints it, ``p < 0.001`` at the floor of 1,000 permutations, where
``permutation_p`` holds the bound 1/(N + 1) itself."""


def axis_metrics(analysis: Analysis) -> pd.DataFrame:
    """One row an axis: what it predicts and how well."""
    rows = []
    for result in analysis.axes:
        axis, m = result.axis, result.axis.metrics
        row = {"axis": axis.name, "kind": axis.kind, "target": axis.target, "unit": axis.unit,
               "n_walkers": m.n_walkers, "n_excluded": len(m.excluded_walkers), "r2": m.r2,
               "loo_r": m.loo_r, "loo_q2": m.loo_q2, "loo_accuracy": m.loo_accuracy,
               "permutation_p": m.permutation_p, "n_permutations": m.n_permutations,
               "sd": axis.sd, "target_change_per_sd": m.target_change_per_sd, "groups": m.groups}
        for prefix, by, space in (("loo_refitted", "walker", "refitted"),
                                  ("group", "group", "fixed"),
                                  ("group_refitted", "group", "refitted")):
            figure = m.cross_validation(by, space)
            row[f"{prefix}_r"] = None if figure is None else figure.r
            row[f"{prefix}_accuracy"] = None if figure is None else figure.accuracy
        headline = m.cross_validation(m.primary_by, "fixed")
        row["noise_ceiling"] = m.noise_ceiling
        row["r_over_ceiling"] = (headline.r / m.noise_ceiling if m.noise_ceiling and headline
                                 and headline.r is not None else None)
        row["pattern_cosine"] = None if axis.pattern is None else axis.pattern.cosine
        row["pattern_sd"] = None if axis.pattern is None else axis.pattern.sd
        row["permutation_p_text"] = None if not m.n_permutations else m.p_text()
        rows.append(row)
    return pd.DataFrame(rows, columns=list(METRIC_COLUMNS))


def _figure_jobs(analysis: Analysis, folder: Path, *, animations: bool
                 ) -> dict[str, Callable[[], Path]]:
    """Every figure of the report: its key in the report and what draws it, in the report's
    order."""
    job = functools.partial
    jobs = {"variance": job(fig.explained_variance, analysis.space,
                            folder / "explained_variance.png")}
    if analysis.ratings is not None and analysis.ratings.trials["included"].any():
        jobs["scores"] = job(fig.score_distributions, analysis.ratings,
                             folder / "score_distributions.png")
        jobs["viewpoints"] = job(fig.viewpoint_agreement, analysis.ratings,
                                 folder / "viewpoint_agreement.png")
    if analysis.predictions is not None:
        jobs["predictions"] = job(fig.population_map, analysis.population, analysis.predictions,
                                  folder / "predicted_walkers.png")
    if analysis.sensitivity is not None and len(analysis.sensitivity):
        jobs["k_sensitivity"] = job(fig.k_sensitivity, analysis.sensitivity,
                                    folder / "k_sensitivity.png")
    for result in analysis.axes:
        name = result.axis.name
        jobs[f"{name}:loadings"] = job(fig.axis_loadings, result,
                                       folder / f"axis_{name}_loadings.png")
        jobs[f"{name}:fit"] = job(fig.axis_fit, result, folder / f"axis_{name}_fit.png")
        jobs[f"{name}:walkers"] = job(fig.axis_walkers, analysis.space, result,
                                      folder / f"axis_{name}_walkers.png")
        if result.axis.pattern is not None:
            jobs[f"{name}:pattern"] = job(fig.axis_walkers, analysis.space, result,
                                          folder / f"axis_{name}_pattern.png",
                                          direction="pattern")
        if animations:
            jobs[f"{name}:animation"] = job(fig.axis_walkers, analysis.space, result,
                                            folder / f"axis_{name}_walkers.gif", fps=15.0)
            # the still's panel and dot size: the report shows it beside the pattern's still
    return jobs


def _figures(analysis: Analysis, folder: Path, *, animations: bool,
             workers: int | None = None) -> dict[str, Path]:
    """Draw every figure into ``folder`` (new), in :func:`analysis.workers.run_jobs`' worker
    processes, the animations first (they take the longest); each file written is announced
    (:func:`analysis.figures.figure_options`) here, as its figure is done."""
    folder.mkdir()
    jobs = _figure_jobs(analysis, folder, animations=animations)
    keys = sorted(jobs, key=lambda key: not key.endswith(":animation"))  # stable: report's order
    formats = fig.figure_formats()

    def job(key: str) -> Callable[[], tuple[Path, list[Path]]]:
        def draw() -> tuple[Path, list[Path]]:
            written: list[Path] = []
            with fig.figure_options(formats, on_written=written.append):
                return jobs[key](), written
        return draw

    def announce(_: int, result: tuple[Path, list[Path]]) -> None:
        for path in result[1]:
            fig.announce_written(path)

    results = run_jobs([job(key) for key in keys], workers=workers, on_done=announce)
    made = dict(zip(keys, (path for path, _ in results), strict=True))
    return {key: made[key] for key in jobs}


def write_outputs(analysis: Analysis, out_dir: Path | str, *, figures: bool = True,
                  animations: bool = True, overwrite: bool = False, command: str = "",
                  workers: int | None = None) -> Path:
    """Write every output of an analysis into ``out_dir``, all or nothing.

    Parameters
    ----------
    analysis : Analysis
    out_dir : path-like
        New, empty, or (with ``overwrite``) replaced.
    figures, animations : bool
        Draw the PNG figures / the GIF animations.
    overwrite : bool
    command : str
        The command line, quoted in the report.
    workers : int, optional
        Processes drawing the figures (:func:`analysis.workers.run_jobs`; default
        :func:`analysis.workers.default_workers`, the cores available, at most 4; 1 draws them
        in this process). The figures are the same with any number.

    Returns
    -------
    Path
        The output folder.
    """
    inputs = (analysis.ratings.folder if analysis.ratings is not None else None,
              analysis.walker_set.path,
              analysis.predicted_set.path if analysis.predicted_set is not None else None)
    out = check_out_dir(out_dir, overwrite=overwrite,
                        protected=tuple(p for p in inputs if p is not None))

    def write(partial: Path) -> None:
        written = _tables(analysis, partial)
        made = (_figures(analysis, partial / "figures", animations=animations, workers=workers)
                if figures else {})
        written += sorted(made.values())
        listed = [*(p.relative_to(partial) for p in written), Path("report.html"), Path(MANIFEST)]
        html = build_report(analysis, made, listed, command=command)
        (partial / "report.html").write_text(html, encoding="utf-8")

    write_folder(out, write, manifest=manifest(analysis, command), overwrite=overwrite,
                 what="the analysis", shown=out_dir)
    logger.info("Wrote the analysis to %s", out)
    return Path(out_dir)


def written_summary(out_dir: Path | str) -> str:
    """What an ``analysis run`` wrote into ``out_dir``, read from its manifest, in a few words:
    ``report.html, axes.json, 6 tables (CSV), viewpoint_effects.txt, 17 figures and 5 animations in
    figures/``."""
    files = json.loads((Path(out_dir) / MANIFEST).read_text(encoding="utf-8"))["files"]
    top = [f for f in files if "/" not in f]
    parts = [name for name in ("report.html", "axes.json", "predictions.csv") if name in top]
    tables = [f for f in top if f.endswith(".csv") and f != "predictions.csv"]
    parts += [f"{count(len(tables), 'table')} (CSV)", *(f for f in top if f.endswith(".txt"))]
    pictures = [f for f in files if f.startswith("figures/")]
    n_png = sum(f.endswith(".png") for f in pictures)
    n_gif = sum(f.endswith(".gif") for f in pictures)
    if not pictures:
        parts.append("no figures")
    elif not n_gif:
        parts.append(f"{count(n_png, 'figure')} in figures/ (no animations)")
    else:
        parts.append(f"{count(n_png, 'figure')} and {count(n_gif, 'animation')} in figures/")
    return ", ".join(parts)
