"""Command line of the stimuli package: ``python -m stimuli {fit,render,viewer,import,merge,…}``."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .cliutils import (
    CommandError,
    command_parser,
    components,
    parameter,
    run_command,
    seed,
    setup_logging,
    whole_number,
)
from .linear import fit_walkers, linear_table
from .outputs import Manifest, check_output_file, check_output_folder, is_picture, write_folder
from .render import (
    FORMATS,
    STILL_FORMATS,
    VECTOR_FORMATS,
    check_frame_memory,
    check_mp4_writer,
    render_walker,
)
from .space import EigenwalkerSpace, default_components
from .synthesis import scramble
from .vector import read_walker_vector, split_vector
from .walkerset import (
    WalkerSet,
    WalkerSetError,
    merge_walker_sets,
    read_walker_set,
    write_walker_set,
)

logger = logging.getLogger("stimuli")

FIT_OUTPUTS = ("linear_walkers.csv", "eigenwalkers.npz", "summary.json", "fit-run.json")


def fit_manifest(details: dict | None = None) -> Manifest:
    """``fit-run.json``: the files ``fit`` wrote, so that ``--overwrite`` replaces only those."""
    return Manifest("fit-run.json", "eigenwalkers-fit-run", "eigenwalkers fit", "fit",
                    details or {})


# ----------------------------------------------------------------------------------------------
def cmd_fit(args: argparse.Namespace) -> int:
    out = check_output_folder(args.out, inputs=(args.set_dir,), overwrite=args.overwrite,
                              manifest=fit_manifest())
    walker_set = read_walker_set(args.set_dir, lazy=True)  # read as they are fitted, in chunks
    linear = fit_walkers(walker_set, progress=sys.stderr.isatty())
    table = linear_table(linear)
    vectors = np.array([lw.vector for lw in linear])
    k = args.components if args.components is not None else default_components(len(walker_set))
    try:
        space = EigenwalkerSpace(k, normalise_size=args.normalise_size).fit(
            vectors, walker_ids=walker_set.ids)
    except ValueError as err:
        raise CommandError(f"--components: {err}") from err

    residual = table["residual_power"]
    worst = int(np.argmax(residual.to_numpy()))
    cumulative = np.cumsum(space.explained_variance_ratio_)
    summary = {
        "walker_set": str(Path(args.set_dir)),
        "n_walkers": len(walker_set),
        "n_components": space.n_components_,
        "explained_variance_ratio": space.explained_variance_ratio_.round(6).tolist(),
        "cumulative_explained_variance": cumulative.round(6).tolist(),
        "residual_power_median": float(residual.median()),
        "residual_power_max": float(residual.max()),
        "residual_power_max_walker": str(table["walker_id"].iloc[worst]),
        "frequency_hz_median": float(table["frequency_hz"].median()),
        "frequency_hz_range": [float(table["frequency_hz"].min()),
                               float(table["frequency_hz"].max())],
        **({"size_normalisation": {"reference_height_mm": space.reference_height_,
                                   "factor_range": [float(space.size_factors_.min()),
                                                    float(space.size_factors_.max())]}}
           if args.normalise_size else {}),
        "space_checksum": space.checksum(),
        "software_version": __version__,
    }

    def write(folder: Path) -> None:
        table.to_csv(folder / "linear_walkers.csv", index=False, float_format="%.10g")
        space.save(folder / "eigenwalkers.npz")
        (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n",
                                             encoding="utf-8")

    write_folder(out, write, manifest=fit_manifest({"software_version": __version__}),
                 overwrite=args.overwrite, what="the fit", shown=args.out)

    print(f"{len(walker_set)} walkers from {args.set_dir}")
    print(f"gait frequency: median {summary['frequency_hz_median']:.3f} Hz "
          f"(range {summary['frequency_hz_range'][0]:.3f} to "
          f"{summary['frequency_hz_range'][1]:.3f} Hz)")
    print(f"residual power of the Fourier fit: median {100 * residual.median():.2f}%, "
          f"largest {100 * residual.max():.2f}% ({summary['residual_power_max_walker']})")
    print("component  variance  cumulative")
    for k in range(space.n_components_):
        print(f"{k + 1:9d}  {100 * space.explained_variance_ratio_[k]:7.2f}%  "
              f"{100 * cumulative[k]:9.2f}%")
    if args.normalise_size:
        print(f"size normalised: every walker scaled to {space.reference_height_:.0f} mm "
              f"head-to-ankle height (factors {space.size_factors_.min():.3f} to "
              f"{space.size_factors_.max():.3f})")
    print(f"wrote {', '.join(str(Path(args.out) / n) for n in FIT_OUTPUTS)}")
    return 0


def _render_vector(args: argparse.Namespace) -> tuple[np.ndarray, str]:
    sources = [s for s in (args.walkers, args.space, args.vector, args.axes) if s]
    if len(sources) != 1:
        raise CommandError("Give exactly one of --walkers SET_DIR, --space NPZ, --vector JSON or "
                           "--axes AXES_JSON.")
    if args.axes:
        from .axes import read_axes

        document = read_axes(args.axes)
        if args.axis is None:
            return document.space.mean_, "mean walker"
        try:
            vector = document.synthesize({args.axis: args.alpha}, direction=args.direction)
        except KeyError as err:
            raise CommandError(f"--axis: {err.args[0]}") from None
        except ValueError as err:
            raise CommandError(f"--direction {args.direction}: {err}") from None
        axis = document[args.axis]
        along = "" if args.direction == "filter" else " along its pattern"
        span = axis.training_range(args.direction)
        if span is not None and not span[0] <= args.alpha <= span[1]:
            what = "discriminant" if args.direction == "filter" else "pattern"
            logger.warning("--alpha %+g lies beyond every training walker along the %s of %s "
                           "(they lie from %+.2f to %+.2f %s): this walker extrapolates the "
                           "linear model.", args.alpha, what, args.axis, *span, axis.alpha_word)
        return vector, f"axis {args.axis}{along}, {args.alpha:+g} {axis.alpha_word}"
    if args.axis is not None:
        raise CommandError("--axis needs --axes AXES_JSON.")
    if args.direction != "filter":
        raise CommandError("--direction needs --axes AXES_JSON and --axis NAME.")
    if args.walkers:
        walker_set = read_walker_set(args.walkers, lazy=True)  # only the walker drawn is read
        walker_id = args.walker or walker_set.ids[0]
        try:
            walker = walker_set[walker_id]
        except KeyError as err:
            raise CommandError(f"--walker: {err.args[0]}") from None
        return fit_walkers([walker])[0].vector, walker_id
    if args.space:
        space = EigenwalkerSpace.load(args.space)
        if args.component is None:
            return space.mean_, "mean walker"
        k = args.component
        if not 1 <= k <= space.n_components_:
            raise CommandError(f"--component must lie in [1, {space.n_components_}], got {k}.")
        scores = np.zeros(space.n_components_)
        scores[k - 1] = args.alpha * np.sqrt(space.explained_variance_[k - 1])
        return space.inverse_transform(scores), f"eigenwalker {k}, {args.alpha:+g} SD"
    vector, document = read_walker_vector(args.vector)
    return vector, document.get("label") or Path(args.vector).stem


RENDER_FORMATS = (*FORMATS, *VECTOR_FORMATS)
"""What ``render --out`` writes: stills (:data:`stimuli.render.STILL_FORMATS`) and animations."""


def cmd_render(args: argparse.Namespace) -> int:
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in RENDER_FORMATS:
        raise CommandError(f"--out {out}: the suffix chooses the format, one of "
                           f"{', '.join(RENDER_FORMATS)}; got {out.suffix or 'none'!r}.")
    if suffix in STILL_FORMATS and args.duration is not None:
        raise CommandError(f"--duration {args.duration:g} makes an animation, but --out {out} "
                           f"is a still ({', '.join(STILL_FORMATS)}: one frame, chosen with "
                           "--time); give --out a .gif or .mp4 name, or leave out --duration.")
    check_output_file(out, inputs=(args.walkers, args.space, args.vector, args.axes),
                      overwrite=args.overwrite, recognise=lambda p: is_picture(p, suffix),
                      what="'eigenwalkers render'")
    if out.suffix.lower() == ".mp4":
        check_mp4_writer()  # before the walkers are read and linearised
    vector, label = _render_vector(args)
    if args.scramble is not None:
        vector = scramble(vector, seed=args.scramble)
        label += ", scrambled"
    options = {"fps": args.fps, "panel_px": args.size, "style": args.style,
               "inverted": args.inverted, "dot_px": args.dot_size, "overwrite": args.overwrite,
               "progress": sys.stderr.isatty()}
    if suffix in STILL_FORMATS:
        if not math.isfinite(args.time):
            raise CommandError(f"--time must be a finite number of seconds, got {args.time:g}.")
        options["times"] = np.array([args.time])
    elif args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise CommandError(f"--duration must be a positive number of seconds, got "
                               f"{args.duration:g}.")
        n_frames = max(1, int(round(args.duration * args.fps))) if math.isfinite(args.fps) else 0
        check_frame_memory(n_frames, 1, 1, args.size)  # before the times are made
        options["times"] = np.arange(n_frames) / args.fps
    path = render_walker(vector, out, azimuth_deg=args.azimuth, elevation_deg=args.elevation,
                         **options)
    _, frequency = split_vector(vector)
    print(f"wrote {path}: {label}, azimuth {args.azimuth:g}°, elevation {args.elevation:g}°, "
          f"gait frequency {float(frequency):.3f} Hz")
    if args.axes and args.axis is not None:
        _print_axis_changes(args)
    return 0


def _print_axis_changes(args: argparse.Namespace) -> None:
    """What changes most along the rendered direction (from its stored description), so that the
    gait frequency is not read as what the axis is about."""
    from .axes import leading_changes, read_axes

    axis = read_axes(args.axes)[args.axis]
    description = (axis.description if args.direction == "filter" or axis.pattern is None
                   else axis.pattern.description)
    what = "the discriminant" if args.direction == "filter" else "the pattern"
    changes = leading_changes(description or {}, args.alpha, unit=axis.alpha_word)
    if changes:
        print(f"largest changes along {what} of {args.axis}, {changes}")
    report = Path(args.axes).with_name("report.html")  # beside the axes of an 'analysis run'
    if report.is_file():
        print(f"(every feature, along the discriminant and along the pattern, which can disagree: "
              f"the {args.axis} axis's 'in words' tables in {report})")


def cmd_viewer(args: argparse.Namespace) -> int:
    from .viewer import is_viewer_page, set_name, write_viewer

    out = check_output_file(args.out, inputs=(args.walkers, args.axes), overwrite=args.overwrite,
                            recognise=is_viewer_page, what="'eigenwalkers viewer'")
    walker_set = read_walker_set(args.walkers, lazy=True)  # read as they are fitted, in chunks
    components = args.components
    if args.axes:
        from .axes import read_axes

        trained = read_axes(args.axes).space
        if list(trained.walker_ids_) != walker_set.ids:
            raise CommandError(
                f"{args.axes} was made from {trained.n_walkers_} walkers "
                f"({', '.join(map(str, trained.walker_ids_[:3]))}, …), but {args.walkers} has "
                f"{len(walker_set)} ({', '.join(walker_set.ids[:3])}, …); give the walker set the "
                "axes were made with.")
        components = components or trained.n_components_
        normalise = trained.reference_height_ is not None
    else:
        normalise = False
    vectors = np.array([lw.vector for lw in fit_walkers(walker_set, progress=sys.stderr.isatty())])
    k = components if components is not None else default_components(len(walker_set))
    try:
        space = EigenwalkerSpace(k, normalise_size=normalise).fit(vectors,
                                                                  walker_ids=walker_set.ids)
    except ValueError as err:
        raise CommandError(f"--components: {err}") from err
    if args.eigenwalkers is None:
        args.eigenwalkers = min(5, space.n_components_)
    elif args.eigenwalkers > space.n_components_:
        raise CommandError(f"--eigenwalkers {args.eigenwalkers}: the space has "
                           f"{space.n_components_} eigenwalkers, so 0 to {space.n_components_} "
                           "can have sliders (--components sets how many the space has).")
    path = write_viewer(out, space, axes_path=args.axes, n_eigenwalkers=args.eigenwalkers,
                        source=f"{len(walker_set)} walkers of the set '{set_name(args.walkers)}'",
                        overwrite=args.overwrite)
    print(f"wrote {path}: open it in a web browser (it needs no network)")
    return 0


def _new_set_folder(path: str | Path, inputs=()) -> Path:
    """A walker set's destination: a new or empty folder, apart from the inputs (nothing is ever
    written over)."""
    check_output_folder(path, inputs=inputs, what="a walker set")
    return Path(path)


def cmd_import_bmwalker(args: argparse.Namespace, out: Path) -> int:
    from .importers.bmwalker import CREDIT, LICENCE, convert_bmwalker, read_bmwalker, write_bmwalker

    if len(args.files) != 1:
        raise CommandError(f"import bmwalker takes one FILE (BMWalker.js or a JSON of its five "
                           f"arrays), got {len(args.files)}.")
    given = [flag for flag, value in (("--attributes", args.attributes), ("--markers", args.markers),
                                      ("--asf", args.asf)) if value]
    if given:
        raise CommandError(f"{', '.join(given)} do not apply to import bmwalker.")
    model = convert_bmwalker(read_bmwalker(args.files[0]), args.files[0])
    written = write_bmwalker(model, out, alphas=args.alphas or ())
    print(f"BMWalker.js mean walker: gait period {model.period_frames:.2f} frames at 120 Hz "
          f"({120 / model.period_frames:.3f} Hz), speed {model.speed_m_s:.2f} m/s (not used: the "
          f"walkers walk in place); phase shifted by {math.degrees(model.phase_rad):.0f}° to this "
          "project's t = 0 (right ankle furthest in front)")
    print(f"axes sex, weight, nervous, happy: alpha = the attribute value of BMWalker.js "
          f"(linearised gait frequency: at most {100 * model.omega_error:.2f}% off at ±6)")
    for path in written:
        print(f"wrote {path}")
    print(f"Licence of this data: {LICENCE}. Credit: {CREDIT} Non-commercial use only; share "
          "what you make from it under the same licence.")
    return 0


def _alphas(text: str) -> tuple[float, ...]:
    values = []
    for cell in text.split(","):
        try:
            value = float(cell)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{cell.strip()!r} is not a number (give numbers "
                                             "separated by commas, e.g. -2,2)") from None
        if not -6 <= value <= 6:
            raise argparse.ArgumentTypeError(f"{value:g} is outside BMWalker.js's range [-6, 6]")
        values.append(value)
    return tuple(values)


def _min_cycles_hint(failures: list) -> str:
    from .importers import TooFewCyclesError
    from .importers.errors import floor_text

    short = [err.cycles for err in failures if isinstance(err, TooFewCyclesError)]
    if not short:
        return ""
    held = (f"walk holds {floor_text(short[0])}" if len(short) == 1 else
            f"walks hold {floor_text(min(short))} to {floor_text(max(short))}")
    return (f" A walk of fewer gait cycles is accepted with a lower --min-cycles (the refused "
            f"{held}; e.g. --min-cycles {floor_text(min(short), 1)}).")


def cmd_import(args: argparse.Namespace) -> int:
    from .attributes import attach_attributes, read_attribute_table
    from .importers import SUBJECT_PATTERN, ImportFailures, import_walker_set

    out = _new_set_folder(args.out, (*args.files, args.attributes, args.markers, args.asf))
    if args.format == "bmwalker":
        return cmd_import_bmwalker(args, out)
    if args.alphas:
        raise CommandError("--alphas applies to import bmwalker only.")
    given = read_attribute_table(args.attributes) if args.attributes else None
    options = {"rate_out": args.rate, "turns": args.turns, "max_turn_deg": args.max_turn,
               "min_cycles": args.min_cycles, "unit": args.unit, "joint_map": args.markers}
    if args.up:
        options["up"] = args.up
    if args.format == "c3d":
        options["max_gap_s"] = args.max_gap
    if args.format == "amc":
        options["asf"] = args.asf
        options["rate_hz"] = args.source_rate
    elif args.asf or args.source_rate != 120.0:
        raise CommandError("--asf and --source-rate apply to amc files only.")
    try:
        walker_set, reports = import_walker_set(args.format, args.files, skip_bad=args.skip_bad,
                                                subject_pattern=args.subject_pattern
                                                or SUBJECT_PATTERN,
                                                progress=sys.stderr.isatty(), **options)
    except ImportFailures as err:
        raise CommandError(f"{err}\nNothing was written. --skip-bad leaves these files out and "
                           f"imports the others.{_min_cycles_hint(err.failures)}") from None
    match = None
    if given is not None:
        match = attach_attributes(walker_set.attributes, given, origin=args.attributes,
                                  replace=True)
        walker_set = WalkerSet(match.table, list(walker_set))
    write_walker_set(walker_set, out, compress=args.compress)
    print(f"{'walker':<16} {'frames':>6} {'cycles':>6} {'gait Hz':>7} {'speed m/s':>9} "
          f"{'turn °':>6} {'residual':>8}")
    for report in reports:
        if not report.frames:
            print(f"{report.walker_id:<16} left out\n    {report.notes[-1]}")
            continue
        print(f"{report.walker_id:<16} {report.frames:6d} {report.n_cycles:6.2f} "
              f"{report.frequency_hz:7.3f} {report.speed_m_s:9.2f} "
              f"{report.heading_change_deg:6.0f} {100 * report.residual_power:7.2f}%")
        for note in report.notes:
            print(f"    {note}")
    if match is not None:
        print(match.summary())
    n = len(walker_set)
    print(f"wrote {n} walker{'' if n == 1 else 's'} ({args.rate:g} Hz, mm, walking in place along "
          f"+y) to {out}")
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from .attributes import attach_attributes, read_attribute_table

    out = _new_set_folder(args.out, (*args.sets, args.attributes))
    given = read_attribute_table(args.attributes) if args.attributes else None
    sets = [read_walker_set(folder) for folder in args.sets]
    merged = merge_walker_sets(sets)
    match = None
    if given is not None:
        match = attach_attributes(merged.attributes, given, origin=args.attributes,
                                  replace=args.replace)
        merged = WalkerSet(match.table, list(merged))
    write_walker_set(merged, out, compress=args.compress)
    left = [str(ws.path) for ws in sets if ws.path and (ws.path / "latent_traits.csv").exists()]
    if left:
        print(f"note: latent_traits.csv of {', '.join(left)} is not copied (it describes a "
              "generated population, not the merged set)")
    if match is not None:
        print(match.summary())
    print(f"wrote {len(merged)} walkers from {len(sets)} sets to {out}")
    return 0


def cmd_attributes(args: argparse.Namespace) -> int:
    from .attributes import read_attribute_table, update_set_attributes

    given = read_attribute_table(args.from_csv)
    read_walker_set(args.set_dir)  # the whole set must be sound before its table changes
    match, backup = update_set_attributes(args.set_dir, given, origin=args.from_csv,
                                          replace=args.replace, dry_run=args.dry_run)
    if not match.matched:
        raise CommandError(f"{match.summary()} No row of {args.from_csv} names a walker of "
                           f"{args.set_dir}, so nothing was changed; the set's walkers are e.g. "
                           f"{', '.join(map(str, match.table['walker_id'][:3]))}.")
    print(match.summary())
    verb = "would " if args.dry_run else ""
    if match.added_columns:
        print(f"{verb}add column{'s' * (len(match.added_columns) > 1)} "
              f"{', '.join(match.added_columns)}")
    if match.filled:
        print(f"{verb}fill {len(match.filled)} empty cell{'s' * (len(match.filled) > 1)}")
    for wid, column, old, new in match.changed:
        print(f"{verb}change {wid} {column}: {old} → {new}")
    if args.dry_run and match.changed and not args.replace:
        n = len(match.changed)
        print(f"{'this change replaces a value' if n == 1 else f'these {n} changes replace values'}"
              " already filled in: without --dry-run, give --replace too (otherwise the command "
              "refuses and changes nothing)")
    if backup is not None:
        print(f"wrote {Path(args.set_dir) / 'walkers.csv'} (the previous version is kept as "
              f"{backup}); the trajectories are unchanged")
    elif args.dry_run:
        print("nothing was written (--dry-run)")
    else:
        print(f"{args.from_csv} changes nothing in {args.set_dir}; nothing was written")
    return 0


def cmd_make_default(args: argparse.Namespace) -> int:
    from .population import (
        DEFAULT_SEED,
        MAX_WALKERS,
        MIN_WALKERS,
        ensure_default_set,
        make_population,
        write_population,
    )

    started = time.monotonic()
    if args.bundled:
        if args.out or args.seed is not None or args.walkers is not None:
            raise CommandError("--bundled writes the bundled set of 80 walkers with the default "
                               "seed; give either --bundled or --out [--seed] [--walkers N].")
        folder, made = ensure_default_set()
        status = "generated" if made else "already present, checked"
        print(f"default walker set {folder}: {status} ({time.monotonic() - started:.1f} s)")
        if args.report:
            _print_population_report(folder)
        return 0
    if not args.out:
        raise CommandError("give --out SET_DIR (or --bundled for the default set: "
                           "data/walkers/default of a checkout, else the user data folder).")
    seed = DEFAULT_SEED if args.seed is None else args.seed
    out = _new_set_folder(args.out)
    n = 80 if args.walkers is None else args.walkers
    if not MIN_WALKERS <= n <= MAX_WALKERS:
        raise CommandError(f"--walkers {n}: the generator makes {MIN_WALKERS} to {MAX_WALKERS} "
                           "walkers (fewer could not keep the planted attribute and trait effects "
                           "apart).")
    population = make_population(seed=seed, n_female=(n + 1) // 2, n_male=n // 2)
    write_population(population, out)
    counts = population.walker_set.attributes["sex"].value_counts()
    print(f"wrote {len(population.walker_set)} synthetic walkers ({counts.get('female', 0)} "
          f"female, {counts.get('male', 0)} male; seed {seed}) and latent_traits.csv to {out} "
          f"in {time.monotonic() - started:.1f} s")
    if args.report:
        _print_population_report(out)
    return 0


def _print_population_report(folder: Path) -> None:
    import pandas as pd

    from .population import load_cmu_gait
    from .population_report import population_report

    metadata = json.loads((folder / "population.json").read_text(encoding="utf-8"))
    traits = pd.read_csv(folder / "latent_traits.csv")
    print()
    print(population_report(read_walker_set(folder), traits, metadata, load_cmu_gait()))


# ----------------------------------------------------------------------------------------------
def build_parser(prog: str = "python -m stimuli") -> argparse.ArgumentParser:
    parser, commands = command_parser(
        prog,
        "Walker sets, the linear motion model (eigenwalkers) and rendering.",
        __version__)

    fit = commands.add_parser(
        "fit", help="linearise a walker set and fit its eigenwalker space",
        description="Linearise every walker of SET_DIR (second-order Fourier fit, phase "
                    "alignment) and fit the eigenwalker space. Writes linear_walkers.csv, "
                    "eigenwalkers.npz and summary.json into OUT_DIR.")
    fit.add_argument("set_dir", metavar="SET_DIR", help="walker set folder")
    fit.add_argument("--out", required=True, metavar="OUT_DIR", help="output folder")
    fit.add_argument("--components", type=components, metavar="K",
                     help="eigenwalkers kept: a number (default 15, or one fewer than the "
                          "walkers of a smaller set) or a fraction of variance")
    fit.add_argument("--normalise-size", action="store_true",
                     help="scale every walker to the set's mean height before the PCA (the "
                          "display scales walkers to one size too); the factors are stored")
    fit.add_argument("--overwrite", action="store_true",
                     help="replace earlier outputs of this command in OUT_DIR")
    fit.set_defaults(func=cmd_fit)

    render = commands.add_parser(
        "render", help="draw a walker to PNG, SVG, PDF, GIF or MP4",
        description="Draw one walker as a point-light display or stick figure: a walker of a "
                    "set (linearised), the mean walker or an eigenwalker of a fitted space, or a "
                    "walker-vector JSON file. The --out suffix chooses a still (PNG, or SVG or "
                    "PDF with vector dots, for papers) or an animation (GIF or MP4).")
    source = render.add_argument_group("what to draw (one of)")
    source.add_argument("--walkers", metavar="SET_DIR", help="a walker set")
    source.add_argument("--walker", metavar="ID", help="walker id in --walkers (default: first)")
    source.add_argument("--space", metavar="NPZ", help="eigenwalkers.npz from 'fit'")
    source.add_argument("--component", type=int, metavar="K",
                        help="with --space: draw eigenwalker K (1-based) instead of the mean")
    source.add_argument("--alpha", type=float, default=3.0, metavar="SD",
                        help="with --component or --axis: position along it in SD, or in the "
                             "axis's own unit (BMWalker.js units for imported axes); default 3")
    source.add_argument("--vector", metavar="JSON", help="a walker-vector JSON file")
    source.add_argument("--axes", metavar="AXES_JSON",
                        help="axes.json from 'eigenwalkers analyse' (the mean walker, or with "
                             "--axis a walker along an axis)")
    source.add_argument("--axis", metavar="NAME",
                        help="with --axes: the axis to move along (e.g. sex, weight_kg, happy)")
    source.add_argument("--direction", choices=("filter", "pattern"), default="filter",
                        help="with --axis: along its discriminant (filter, the seed's eq. 6; "
                             "default) or its pattern (what differs between walkers along it)")
    render.add_argument("--out", required=True, metavar="FILE",
                        help="a still (.png, .svg, .pdf) or an animation (.gif, .mp4)")
    render.add_argument("--azimuth", type=float, default=0.0, metavar="DEG",
                        help="0 frontal (default), 90 profile from the walker's right")
    render.add_argument("--elevation", type=float, default=0.0, metavar="DEG",
                        help="viewer above the walker (default 0)")
    render.add_argument("--style", choices=("points", "sticks"), default="points",
                        help="point-light dots (default) or a stick figure")
    render.add_argument("--inverted", action="store_true", help="upside down")
    render.add_argument("--scramble", type=seed, metavar="SEED",
                        help="spatially scrambled with this seed")
    render.add_argument("--time", type=float, default=0.0, metavar="S",
                        help="a still's time in s (default 0)")
    parameter(render.add_argument("--duration", type=float, metavar="S",
                                  help="animation length in s (default: two gait cycles, a "
                                       "seamless loop); not for a still"), "times")
    render.add_argument("--fps", type=float, default=25.0,
                        help="animation frames per second (default 25; a GIF at most 50, and its "
                             "frames last whole centiseconds, alternating so that the timing is "
                             "right)")
    parameter(render.add_argument("--size", type=int, default=400, metavar="PX",
                                  help="picture size"), "panel_px")
    parameter(render.add_argument("--dot-size", type=float, default=6.0, metavar="PX",
                                  help="dot diameter in pixels (default 6)"), "dot_px")
    render.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    render.set_defaults(func=cmd_render)

    viewer = commands.add_parser(
        "viewer", help="write the interactive walker viewer (one HTML page)",
        description="Write one self-contained HTML page with the mean walker of SET_DIR and a "
                    "slider for every axis of AXES.json and for the first eigenwalkers, plus "
                    "viewpoint, speed, points or stick figure, inversion, and a button that "
                    "downloads the current walker as JSON for 'eigenwalkers render --vector'.")
    viewer.add_argument("--walkers", required=True, metavar="SET_DIR", help="walker set folder")
    viewer.add_argument("--axes", metavar="AXES_JSON", help="axes.json from 'eigenwalkers analyse'")
    viewer.add_argument("--out", required=True, metavar="HTML", help="the page to write")
    viewer.add_argument("--components", type=components, metavar="K",
                        help="eigenwalkers of the space (default: as in --axes, else 15)")
    viewer.add_argument("--eigenwalkers", type=whole_number(0), metavar="N",
                        help="sliders for the first N eigenwalkers (default 5, or all if fewer)")
    viewer.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    viewer.set_defaults(func=cmd_viewer)

    imp = commands.add_parser(
        "import", help="import motion capture (C3D, BVH, ASF/AMC) into a walker set",
        description="Import walks recorded with motion capture into a new walker set: joints "
                    "from markers (C3D) or by forward kinematics (BVH, ASF/AMC), resampled, "
                    "turned to walk along +y, translation removed (walking in place), cut to "
                    "whole gait cycles, in mm. One walker per file; its id is the file's stem.")
    imp.add_argument("format", choices=("c3d", "bvh", "amc", "bmwalker"),
                     help="the files' format (bmwalker: your copy of BMWalker.js's data, written "
                          "as axes.json and viewer.html)")
    imp.add_argument("files", nargs="+", metavar="FILE", help="one walk per file")
    imp.add_argument("--out", required=True, metavar="SET_DIR", help="new walker-set folder")
    imp.add_argument("--attributes", metavar="CSV",
                     help="walker_id and any of sex, age_years, weight_kg, height_cm, source, …")
    imp.add_argument("--markers", metavar="MAP.toml",
                     help="marker (C3D) or joint (BVH, ASF) map; default: a built-in map "
                          "(Plug-in Gait; CMU BVH; CMU ASF)")
    imp.add_argument("--asf", metavar="ASF", help="amc: the skeleton (default: beside the file)")
    imp.add_argument("--source-rate", type=float, default=120.0, metavar="HZ",
                     help="amc: the files' frame rate (default 120, as CMU)")
    parameter(imp.add_argument("--rate", type=float, default=120.0, metavar="HZ",
                               help="frame rate of the walkers (default 120)"), "rate_out")
    imp.add_argument("--unit", choices=("auto", "mm", "cm", "m", "inch"), default="auto",
                     help="length unit of the files (default: from the file or the leg length)")
    imp.add_argument("--up", choices=("y", "z"),
                     help="vertical axis of the files (default: z for C3D, y for BVH and AMC)")
    imp.add_argument("--max-gap", type=float, default=0.1, metavar="S",
                     help="c3d: longest marker gap that is interpolated (default 0.1 s)")
    imp.add_argument("--turns", choices=("trim", "refuse"), default="trim",
                     help="a walk that turns: keep its longest straight stretch (default) or "
                          "refuse it")
    parameter(imp.add_argument("--max-turn", type=float, default=20.0, metavar="DEG",
                               help="largest change of direction of a straight walk (default 20)"),
              "max_turn_deg")
    imp.add_argument("--min-cycles", type=float, default=2.0, metavar="N",
                     help="fewest gait cycles of steady, straight walking a walk must hold "
                          "(default 2; at least 1, e.g. 1.5); each walk is cut to its whole "
                          "cycles, or kept whole if that would leave fewer than N")
    imp.add_argument("--compress", action="store_true", help="write .csv.gz trajectories")
    parameter(imp.add_argument(
        "--subject-pattern", metavar="REGEX",
        help="how a walker id (the file's stem) names its subject, the person: the first group "
             r"of this regular expression, matched to the whole id (default '(\d+)_\d+', CMU's "
             "07_03 -> 07); a 'subject' column of --attributes wins"), "subject_pattern")
    imp.add_argument("--alphas", type=_alphas, metavar="A,B,…",
                     help="bmwalker: also write walkers/, the mean walker and walkers at these "
                          "attribute values along each axis (e.g. --alphas=-2,2; the = lets the "
                          "list start with a minus)")
    imp.add_argument("--skip-bad", action="store_true",
                     help="leave out files that cannot be imported (listed) and import the "
                          "others; without it such a file stops the import and nothing is "
                          "written")
    imp.set_defaults(func=cmd_import)

    merge = commands.add_parser(
        "merge", help="combine walker sets into one",
        description="Combine several walker sets (e.g. imports of C3D, BVH and AMC files) into a "
                    "new walker set. Walker ids must be unique across the sets; attribute columns "
                    "are united.")
    merge.add_argument("sets", nargs="+", metavar="SET_DIR", help="walker sets to combine")
    merge.add_argument("--out", required=True, metavar="SET_DIR", help="new walker-set folder")
    merge.add_argument("--compress", action="store_true", help="write .csv.gz trajectories")
    merge.add_argument("--attributes", metavar="CSV",
                       help="a table of attributes (walker_id, sex, age_years, …) for the merged "
                            "walkers; rows for other walkers are left alone")
    merge.add_argument("--replace", action="store_true",
                       help="with --attributes: let its values replace values the sets already "
                            "have (refused by default)")
    merge.set_defaults(func=cmd_merge)

    attributes = commands.add_parser(
        "attributes", help="add or change attribute columns of a walker set",
        description="Add or change attribute columns (sex, age_years, weight_kg, a rating, any "
                    "column) of SET_DIR's walkers.csv from a table with a walker_id column. Rows "
                    "for walkers not in the set are left alone; empty cells change nothing; a "
                    "value that would change one already filled in is refused unless --replace. "
                    "walkers.csv is rewritten in one step and its previous version kept in "
                    "SET_DIR/walkers-history/; the trajectories are never touched.")
    attributes.add_argument("set_dir", metavar="SET_DIR", help="walker set folder")
    attributes.add_argument("--from", dest="from_csv", required=True, metavar="CSV",
                            help="the attributes table (walker_id and the columns to set)")
    attributes.add_argument("--replace", action="store_true",
                            help="let values of CSV replace values already filled in")
    attributes.add_argument("--dry-run", action="store_true",
                            help="show what would change and write nothing")
    attributes.set_defaults(func=cmd_attributes)

    default = commands.add_parser(
        "make-default", help="generate the synthetic default population of 80 walkers",
        description="Generate the default walker population: 80 synthetic walkers (40 female, "
                    "40 male) built from anthropometric proportions and the joint-angle "
                    "kinematics of real CMU walks, with latent traits in latent_traits.csv. See "
                    "data/walkers/default/README.md. The same seed gives the same bytes. With "
                    "--out, --walkers N makes a larger (or smaller) set of the same population.")
    default.add_argument("--out", metavar="SET_DIR", help="new or empty folder")
    default.add_argument("--seed", type=seed, help="random seed (default: the bundled set's)")
    default.add_argument("--walkers", type=whole_number(0), metavar="N",
                         help="walkers to make with --out, half female, half male (default 80)")
    default.add_argument("--bundled", action="store_true",
                         help="generate the default set if it is not there yet: in "
                              "data/walkers/default of a checkout, else in the user data folder "
                              "(e.g. ~/.local/share/eigenwalkers; EIGENWALKERS_DATA_DIR overrides)")
    default.add_argument("--report", action="store_true",
                         help="print what the generator planted and what the set shows")
    default.set_defaults(func=cmd_make_default)
    return parser


def main(argv: list[str] | None = None, *, prog: str = "python -m stimuli") -> int:
    """Run the command line (``prog`` names it in messages); returns the exit status."""
    args = build_parser(prog).parse_args(argv)
    setup_logging(args.verbose)
    return run_command(args, (WalkerSetError, TypeError))
