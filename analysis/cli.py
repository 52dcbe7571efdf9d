"""Command line of the analysis package: ``python -m analysis run|predict …``."""

from __future__ import annotations

import argparse
import logging
import math
import shlex
import sys
import time
from pathlib import Path

from stimuli import __version__
from stimuli.cliutils import (
    command_parser,
    components,
    probability,
    run_command,
    seed,
    setup_logging,
    whole_number,
)
from stimuli.space import EigenwalkerSpace
from stimuli.walkerset import WalkerSetError, read_walker_set

from . import figures as fig
from .caveats import axis_notes, headline_why
from .output import check_out_dir, write_outputs, written_summary
from .pipeline import run_analysis
from .predict import check_out_file, check_same_space, predict_walkers, read_model, write_predictions
from .progress import progress_lines
from .ratings import DROPPED_FRAMES, UNBALANCED, RatingsError
from .report import count
from .workers import WorkerDied

logger = logging.getLogger("analysis")


def _print_predictions(frame, axes, *, n_components: int, flag_p: float) -> None:
    """One line a walker: how far it lies outside the training walkers, and each axis's
    prediction; a legend under the table."""
    checked = "feature_p" in frame
    header = (f"{'walker':<14} {'distance':>8} {'p(dist)':>8} {'residual×':>9} {'p(res)':>8} "
              + (f"{'p(feat)':>8} " if checked else "") + " flagged")
    cells = []
    for axis in axes:
        if f"{axis.name}_p_male" in frame:
            cells.append((f"P({axis.name}=male)", lambda r, n=axis.name: f"{r[f'{n}_p_male']:.2f}"))
        else:
            cells.append((axis.name, lambda r, n=axis.name: f"{r[f'{n}_pred']:.3g} "
                                                            f"[{r[f'{n}_low']:.3g}, "
                                                            f"{r[f'{n}_high']:.3g}]"))
    print(header + "".join(f"  {title:<20}" for title, _ in cells))
    for _, row in frame.iterrows():
        line = (f"{row['walker_id']:<14} {row['distance']:8.2f} {row['distance_p']:8.2g} "
                f"{row['residual_ratio']:9.2f} {row['residual_p']:8.2g} "
                + (f"{row['feature_p']:8.2g} " if checked else "")
                + f" {'YES' if row['extrapolation'] else 'no':<7}")
        print(line + "".join(f"  {cell(row):<20}" for _, cell in cells))
    scales = sorted({f"{v[0]:g}-{v[1]:g}" for a in axes
                     if a.prediction is not None and (v := a.prediction.value_range)})
    print(f"distance: Mahalanobis, from the training walkers (typical {math.sqrt(n_components):.1f});"
          " residual×: part outside the eigenwalkers, in training walkers' medians; p(dist), "
          f"p(res): their p-values"
          + ("; p(feat): of the per-feature range check" if checked else "")
          + f"; flagged: p(dist) or p(res) < {flag_p:g}"
          + (f", or p(feat) < {flag_p:g}" if checked else "")
          + "; axes: prediction [95% interval]"
          + (f", ratings clipped to {' and '.join(scales)}" if scales else ""))


def _print_data(data) -> None:
    """What was read: sessions, the design's gaps, exclusions, torn lines, missing sidecars."""
    if data is None:
        print("no ratings: attribute axes only")
        return
    sessions = data.sessions
    print(f"{count(len(sessions), 'session')} ({int(sessions['complete'].sum())} complete) from "
          f"{count(sessions['observer'].nunique(), 'observer')}, "
          f"{count(len(data.trials), 'trial')}, "
          f"{int(data.trials['included'].sum())} in the averages; ratings 1..{data.n_buttons} "
          f"({'from the sidecars' if data.n_buttons_source == 'sidecars' else data.n_buttons_source})")
    if data.n_simulated:
        print(f"note: {data.n_simulated} rows of simulated observers are included")
    if data.warnings:
        print(f"WARNING: unbalanced design: {UNBALANCED}:")
        for line in data.warnings:
            print(f"  {line}")
    if data.frame_warnings:
        print(f"WARNING: dropped frames: {DROPPED_FRAMES}:")
        for line in data.frame_warnings:
            print(f"  {line}")
    for row in sessions[~sessions["complete"]].itertuples():
        print(f"excluded: {row.file}: {row.exclusion}")
    for row in data.torn.itertuples():
        print(f"torn line: {row.file}, line {row.torn_line}: incomplete (a crash while it was "
              "written), left out")
    for row in data.without_sidecar.itertuples():
        print(f"no sidecar: {row.file}: {row.sidecar}; analysed from the CSV alone (buttons, "
              "walker set and planned trials not checked)")


def _print_axes(analysis) -> None:
    """One line an axis: the in-sample fit, its cross-validated figures (the headline first, in
    the space of all walkers; then refitted without the held-out ones), the noise ceiling and the
    permutation p-value; then which figure is the headline, and a note on every axis whose figures
    are not to be trusted (:mod:`analysis.caveats`)."""
    grouped = any(r.axis.metrics.groups for r in analysis.axes)
    by = "group" if grouped else "walker"
    name = next((v.name for r in analysis.axes for v in r.axis.metrics.validation if v.by == by),
                "leave-one-out")
    classifies = any(r.axis.metrics.classifies for r in analysis.axes)
    print(f"axis           walkers  in-sample R²  {'headline: ' + name:<32}"
          + (" majority" if classifies else "") + f" {'space refitted':<16}"
          + (f" {'leave-one-out':<16}" if grouped else "") + " ceiling   permutation p")
    notes = []
    for result in analysis.axes:
        m = result.axis.metrics
        cells = [(v.text() if (v := m.cross_validation(by, space)) else "-")
                 for space in ("fixed", "refitted")]
        if grouped:
            cells.append(v.text() if (v := m.cross_validation("walker", "fixed")) else "-")
        if classifies:
            cells[0] = f"{cells[0]:<32} " + ("-" if m.base_rate is None
                                             else f"{100 * m.base_rate:.1f}%").rjust(8)
        ceiling = "-" if m.noise_ceiling is None else f"{m.noise_ceiling:.2f}"
        weak = m.weakness_label()
        print(f"{result.axis.name:<14} {m.n_walkers:7d}  {m.r2:12.3f}  {cells[0]:<32} "
              + " ".join(f"{c:<16}" for c in cells[1:]) + f" {ceiling:>7}   {m.p_text()}"
              + (f"   {weak.upper()}" if weak else ""))
        if note := axis_notes(m, result.fit.predictions, result.target, result.axis.unit):
            notes.append(f"  {result.axis.name}: {note}")
    column = analysis.options.get("groups")
    print(f"({name}: each walker predicted from "
          + (f"the walkers of the other {column}s" if grouped else "the others")
          + ", in the eigenwalker space of all walkers; space refitted: that space fitted again "
          "without the held-out walkers; majority: the accuracy of always guessing the larger "
          "class; ceiling: the largest r the rated axes' reliability allows)")
    print(headline_why(grouped, column if grouped else None))
    if notes:
        print("caveats (axes without a reliable signal, an r that the p-value contradicts, "
              "predictions far outside the observed values):")
        for note in notes:
            print(note)


def _print_reliability(analysis) -> None:
    """One line a rated scale: the reliability of the mean ratings the axes are fitted to
    (viewpoint 'all': each observer's mean over the viewpoints) and of one observer."""
    table = analysis.reliability
    if analysis.ratings is None or not len(table):
        return
    print("reliability (walkers rated by observers, mean over viewpoints; 95% CI):")
    for r in table[table["viewpoint"] == "all"].itertuples(index=False):
        print(f"  {r.scale:<18} ICC(2,k) = {_interval(r, 'icc2_k')}, ICC(2,1) = "
              f"{_interval(r, 'icc2_1')}, Cronbach's α = {_interval(r, 'cronbach_alpha')} "
              f"({count(r.n_observers, 'observer')}, {count(r.n_walkers, 'walker')})")


def _interval(row, name: str) -> str:
    value, low, high = (getattr(row, name + suffix) for suffix in ("", "_low", "_high"))
    if not math.isfinite(value):
        return "-"
    return f"{value:.2f}" + (f" [{low:.2f}, {high:.2f}]" if math.isfinite(low) else "")


def cmd_run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    inputs = tuple(p for p in (args.ratings, args.walkers, args.predict) if p is not None)
    if args.figure_format and args.no_figures:
        raise ValueError(f"--figure-format {args.figure_format[0]} writes the figures in another "
                         "format too, but --no-figures draws none; give one or the other.")
    check_out_dir(args.out, overwrite=args.overwrite, protected=inputs)
    with progress_lines(enabled=args.verbose == 0) as progress:
        progress.stage(f"reading {args.walkers}" + (f" and the sessions in {args.ratings}"
                                                    if args.ratings else ""))
        analysis = run_analysis(args.ratings, args.walkers, n_components=args.components,
                                n_permutations=args.permutations,
                                include_simulated=args.include_simulated, seed=args.seed,
                                n_buttons=args.buttons, predict_dir=args.predict,
                                schedule=args.schedule, groups=args.groups,
                                normalise_size=args.normalise_size)
        command = f"{args.prog} " + " ".join(shlex.quote(a) for a in args.argv)
        drawn = "" if args.no_figures else ", figures" + ("" if args.no_animations
                                                          else " and animations")
        progress.stage(f"{count(len(analysis.axes), 'axis')} fitted; writing the tables{drawn} "
                       f"and the report into {args.out}/")
        formats = args.figure_format or ()
        with fig.figure_options(formats, on_written=progress.figure):
            write_outputs(analysis, args.out, figures=not args.no_figures,
                          animations=not (args.no_figures or args.no_animations),
                          overwrite=args.overwrite, command=command)

    _print_data(analysis.ratings)
    for warning in analysis.warnings:
        print(f"WARNING: {warning}")
    print(f"eigenwalker space: {analysis.space.n_walkers_} walkers, "
          f"{analysis.space.n_components_} components, "
          f"{100 * analysis.space.explained_variance_ratio_.sum():.1f}% of the variance")
    _print_reliability(analysis)
    _print_axes(analysis)
    for name, reason in analysis.skipped_axes:
        print(f"no axis {name}: {reason}")
    for model in analysis.viewpoint_models:
        for warning in model.warnings:
            print(f"WARNING: viewpoint model of {model.scale}: {warning}")
        if model.problem:
            print(f"no viewpoint model of {model.scale}: {model.problem}")
    if analysis.predictions is not None:
        print(f"predicted {count(len(analysis.predictions), 'walker')} of {args.predict} "
              f"({int(analysis.predictions['extrapolation'].sum())} flagged as extrapolations):")
        _print_predictions(analysis.predictions, [r.axis for r in analysis.axes],
                           n_components=analysis.space.n_components_,
                           flag_p=analysis.population.flag_p)
    copies = " and ".join(name.upper() for name in dict.fromkeys(args.figure_format or ()))
    print(f"wrote {args.out}/ ({written_summary(args.out)}"
          + (f"; each figure also as {copies}" if copies else "")
          + f") in {time.perf_counter() - started:.1f} s")
    return 0


def cmd_predict(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    check_out_file(args.out, protected=(args.walkers, args.axes, args.space))
    model = read_model(args.axes)
    if args.space is not None:
        if not Path(args.space).is_file():
            raise ValueError(f"--space {args.space}: no such file; give the eigenwalkers.npz "
                             "written by 'eigenwalkers fit'.")
        space = EigenwalkerSpace.load(args.space)
        check_same_space(model, space, where=f"--space {args.space}")
    walker_set = read_walker_set(args.walkers)
    frame = predict_walkers(model, walker_set, flag_p=args.flag_p)
    write_predictions(frame, args.out, protected=(args.walkers, args.axes, args.space))
    _print_predictions(frame, model.axes, n_components=model.space.n_components_,
                       flag_p=model.population.flag_p if args.flag_p is None else args.flag_p)
    flagged = int(frame["extrapolation"].sum())
    print(f"{count(len(frame), 'walker')} predicted with {count(len(model.axes), 'axis')} of "
          f"{args.axes} "
          f"({model.space.n_components_} eigenwalkers of {model.population.n_walkers} "
          f"training walkers); {flagged} flagged as outside the training population")
    print(f"wrote {args.out} in {time.perf_counter() - started:.1f} s")
    return 0


def build_parser(prog: str = "python -m analysis") -> argparse.ArgumentParser:
    parser, commands = command_parser(
        prog,
        "Analysis of rating studies: reliability, viewpoint effects, discriminant "
        "axes in the eigenwalker space, and an HTML report.",
        __version__)
    run = commands.add_parser(  # 'analyse' in the eigenwalkers command, whose 'run' runs observers
        "analyse", aliases=["run"], help="analyse every session file of a study",
        description="Read every session file (*_beh.csv) under --ratings, check it, fit the "
                    "eigenwalker space of --walkers, and write tables, models, axes.json, "
                    "figures and report.html into --out. Nothing is written if any file is bad.")
    run.add_argument("--ratings", metavar="DIR",
                     help="folder with the session files (searched recursively); without it only "
                          "the attribute axes of walkers.csv (sex, weight, age) are fitted")
    run.add_argument("--walkers", required=True, metavar="SET_DIR",
                     help="the walker set that was rated")
    run.add_argument("--out", required=True, metavar="OUT_DIR",
                     help="output folder (new or empty)")
    run.add_argument("--components", type=components, default=None, metavar="K",
                     help="eigenwalkers kept: a number (default 15, or one fewer than the "
                          "walkers of a smaller set) or a fraction of variance")
    run.add_argument("--permutations", type=whole_number(0), default=1000, metavar="N",
                     help="permutations per axis for the p-value (default 1000; 0 skips)")
    run.add_argument("--seed", type=seed, default=0,
                     help="seed of the permutations, a whole number ≥ 0 (default 0)")
    run.add_argument("--buttons", type=whole_number(2), default=None, metavar="N",
                     help="rating buttons: ratings are 1..N (default: from the session sidecars; "
                          "6 for sessions without one); must agree with the sidecars")
    run.add_argument("--schedule", metavar="SCHEDULE_CSV",
                     help="the study's schedule (from 'eigenwalkers schedule'): planned "
                          "sessions without a file are listed, files it does not plan refused")
    run.add_argument("--groups", metavar="COLUMN",
                     help="a walkers.csv column whose walkers belong together (e.g. subject: walks "
                          "of one person): cross-validate leaving one group out, permute across "
                          "groups")
    run.add_argument("--normalise-size", action="store_true",
                     help="scale every walker to the population's mean height before the PCA "
                          "(as 'eigenwalkers fit --normalise-size')")
    run.add_argument("--include-simulated", action="store_true",
                     help="accept rows of simulated observers (refused by default)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace OUT_DIR if an earlier 'analysis run' wrote it (it holds that "
                          "run's analysis-run.json and nothing else)")
    run.add_argument("--no-figures", action="store_true", help="no figures or animations")
    run.add_argument("--figure-format", choices=fig.FIGURE_FORMATS, action="append",
                     metavar="{svg,pdf}",
                     help="also write every figure as SVG or PDF (vector, for papers) beside its "
                          "PNG (200 dpi); give it twice for both")
    run.add_argument("--no-animations", action="store_true", help="no GIF animations")
    run.add_argument("--predict", metavar="NEW_SET_DIR",
                     help="also read the axes off the walkers of this set (predictions.csv and a "
                          "report section)")
    run.set_defaults(func=cmd_run)

    predict = commands.add_parser(
        "predict", help="read attributes off new walkers with the axes of an analysis",
        description="Linearise every walker of --walkers as the training walkers were, project it "
                    "into the eigenwalker space of --axes, and write one row a walker to --out: "
                    "each axis's score in population SDs, the predicted value with its interval "
                    "(sex as a probability of male), and how far the walker lies outside the "
                    "training population.")
    predict.add_argument("--axes", required=True, metavar="AXES_JSON",
                         help="axes.json written by 'eigenwalkers analyse'")
    predict.add_argument("--walkers", required=True, metavar="NEW_SET_DIR",
                         help="the walker set to predict")
    predict.add_argument("--out", required=True, metavar="OUT_CSV",
                         help="new CSV file (an existing file is refused)")
    predict.add_argument("--space", metavar="NPZ",
                         help="eigenwalkers.npz from 'eigenwalkers fit': refused unless it is "
                              "numerically the axes' space")
    predict.add_argument("--flag-p", type=probability, default=None, metavar="P",
                         help="flag walkers whose distance or residual p-value is below P "
                              "(default: stored with the axes, 0.01)")
    predict.set_defaults(func=cmd_predict)
    return parser


def main(argv: list[str] | None = None, *, prog: str = "python -m analysis") -> int:
    """Run the command line (``prog`` names it in messages); returns the exit status."""
    args = build_parser(prog).parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # as typed, for the report
    setup_logging(args.verbose)
    return run_command(args, (RatingsError, WalkerSetError, TypeError, WorkerDied))
