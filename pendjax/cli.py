"""The `pendjax` command line: `pendjax atlas build|info|plot|query|explore|export|envelope`,
`pendjax --version`.

Argument handling only: each subcommand is an `add_<name>(subparsers)` function that declares its
arguments and sets `func`, and a `run_<name>(args)` that calls the library and prints
(`ATLAS_COMMANDS` lists those of `pendjax atlas`). Errors the user can fix (a bad flag or spec, a
missing, foreign, damaged or incomplete file, an output that cannot be written, a build over
budget, a bad CSV row) print one line `pendjax: error: ...` to stderr, naming the file, flag or
field and how to proceed, and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import warnings

from . import conventions as cv
from ._outputs import same_file
from .atlas.report import undecided_warnings
from . import cli_envelope, cli_robust

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

class CliError(Exception):
    """A user error found by the command line itself (a flag, a path, a CSV row): one line."""


class _Parser(argparse.ArgumentParser):
    """An `ArgumentParser` whose errors are one line (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"pendjax: error: {message} (see {self.prog} --help)\n")


def _count(minimum: int):
    """An argparse type: an integer >= `minimum`."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value
    return parse


def _finite(text: str) -> float:
    """An argparse type: a finite number (no nan, no inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _output(path: pathlib.Path, flag: str, *inputs: pathlib.Path,
            makes_folder: bool = False) -> pathlib.Path:
    """`path` if a file can be written there: not a folder, in a folder that exists (unless the
    command `makes_folder`), not one of the command's `inputs` by any name (a symbolic or hard
    link to one counts: `_outputs.same_file`); else `CliError` naming `flag`."""
    if path.is_dir():
        raise CliError(f"{flag} {path}: is a folder; give a file name")
    if not makes_folder and not path.parent.is_dir():
        raise CliError(f"{flag} {path}: the folder {path.parent} does not exist; create it first")
    for source in inputs:
        if source is not None and same_file(path, source):
            raise CliError(f"{flag} {path}: is the input {source}; write the result elsewhere")
    return path


# -- atlas build -----------------------------------------------------------------------------------


def add_build(sub) -> None:
    p = sub.add_parser("build", help="compute an atlas from a TOML sweep spec",
                       description="Compute the stability atlas of SPEC into an HDF5 file. The file "
                       "is written as OUT.part and renamed to OUT when complete; an interrupted "
                       "build (by Ctrl-C, SIGTERM or SIGKILL) continues with --resume. While it "
                       "runs the build holds the lock OUT.lock, so a second build of OUT is refused. "
                       "A spec whose estimated memory or work exceeds the limits is refused before "
                       "any work (raise them with PENDJAX_MAX_MEMORY, PENDJAX_MAX_JOBS). Without "
                       "--dask or --workers, every chunk is computed in this process.")
    p.add_argument("spec", type=pathlib.Path, help="sweep specification (TOML, e.g. atlas/paper.toml)")
    p.add_argument("-o", "--output", type=pathlib.Path, default=None,
                   help="output file (default: SPEC with the suffix .h5)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted OUT.part")
    p.add_argument("--overwrite", action="store_true",
                   help="start afresh: discard OUT.part; an existing OUT is replaced once the new "
                   "file is complete")
    dist = p.add_mutually_exclusive_group()
    dist.add_argument("--dask", metavar="ADDRESS", help="run chunks on the Dask scheduler at ADDRESS")
    dist.add_argument("--workers", type=_count(1), metavar="N",
                      help="run chunks on a local Dask cluster of N worker processes")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress: neither the line saying that the programs compile nor the bar")
    p.set_defaults(func=run_build)


def run_build(args) -> int:
    import contextlib
    import signal
    import threading

    from .atlas import build_atlas, load_spec
    from ._interrupt import stop_as_ctrl_c
    from .atlas.build import check_build
    from .atlas.worker import use_spec_dtype
    from .cache import use_host_cores

    use_host_cores()  # one JAX CPU device per core: the work queue is sharded over them
    spec = load_spec(args.spec)
    use_spec_dtype(spec)
    out = check_build(spec, args.output or args.spec.with_suffix(".h5"))  # spares its inputs
    with contextlib.ExitStack() as stack:
        if threading.current_thread() is threading.main_thread():  # where Python runs handlers
            for signum in (signal.SIGTERM, signal.SIGINT):
                stack.callback(signal.signal, signum, signal.signal(signum, stop_as_ctrl_c))
        executor = None  # every job in this process
        if args.dask or args.workers:
            from .atlas.cluster import dask_executor

            try:
                executor = stack.enter_context(dask_executor(args.dask, args.workers))
            except (OSError, ValueError) as err:
                if args.dask is None:
                    raise
                raise CliError(f"--dask {args.dask}: cannot reach the Dask scheduler ({err}); check "
                               "the address and that the scheduler runs, or build without "
                               "--dask") from None
        report = build_atlas(spec, out, resume=args.resume, overwrite=args.overwrite,
                             executor=executor, progress=not args.quiet)
    if report.conditions == 0:
        print(f"{out}: already complete, nothing to do")
    else:
        computed = f"{report.conditions - report.delta_c} conditions" + (
            f" and {report.delta_c} δ_c points" if report.delta_c else "")
        print(f"{report.path}: {computed} in {report.seconds:.1f} s, "
              f"{report.path.stat().st_size / 1e6:.2f} MB")
    for line in undecided_warnings(report.path):
        print(line, file=sys.stderr)
    return 0


# -- atlas info ------------------------------------------------------------------------------------


def add_info(sub) -> None:
    p = sub.add_parser("info", help="describe an atlas file",
                       description="Axes, sizes, completeness, spec and a table of region area and "
                       "existence over each sweep.")
    p.add_argument("file", type=pathlib.Path)
    p.add_argument("--spec", action="store_true", help="also print the full spec text")
    p.add_argument("--rows", type=_count(1), default=12, help="rows per table (default 12)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead (file, format, completeness, sweeps with "
                   "their axes, units and sizes, counts, areas, delta_c; with --spec also 'spec_text')")
    p.set_defaults(func=run_info)


def run_info(args) -> int:
    from .atlas.report import describe, describe_json
    from .atlas.store import open_atlas

    with open_atlas(args.file) as atlas:
        if args.json:
            info = describe_json(atlas)
            if args.spec:
                info["spec_text"] = atlas.spec_text
            print(_json(info))
            return 0
        print(describe(atlas, rows=args.rows))
        if args.spec:
            print("\n--- spec ---")
            print(atlas.spec_text.rstrip())
    return 0


# -- atlas plot ------------------------------------------------------------------------------------


def add_plot(sub) -> None:
    p = sub.add_parser("plot", help="plot the stability surfaces of one-axis sweeps (Fig. 6)",
                       description="The surfaces r_lo(beta_r; p) and r_hi(beta_r; p) of each sweep "
                       "along one axis p (stable between them), written to the working directory "
                       "as FILE-STEM_SWEEP.png unless -o says otherwise. Styles: lines (r_hi solid, "
                       "r_lo dashed, one pair per p; the default), map (two colour maps over "
                       "(beta_r, p)), surface (the paper's 3-D pair).")
    p.add_argument("file", type=pathlib.Path)
    p.add_argument("--sweep", action="append", default=None, metavar="NAME",
                   help="a sweep with one varying axis (repeat for several; default: every such "
                   "sweep)")
    p.add_argument("-o", "--output", type=pathlib.Path, default=None,
                   help="the figure file, whose suffix picks the format (.png, .pdf, .svg; one "
                   "sweep), or an existing folder for the default names (default: the working "
                   "directory)")
    p.add_argument("--format", choices=("png", "pdf", "svg"), default="png",
                   help="format of the default file names (default png)")
    p.add_argument("--style", choices=("lines", "map", "surface"), default="lines",
                   help="curves (default), two colour maps, or the paper's two 3-D surfaces")
    p.add_argument("--dpi", type=_count(1), default=150,
                   help="resolution of PNG files (default 150)")
    p.add_argument("--sensitivity", action="store_true", help="draw the map of d r_hi / d p of "
                   "each parameter of a sensitivity sweep instead (FILE-STEM_SWEEP_d_r_hi.png)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_plot)


def run_plot(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from .atlas.plot import plot_atlas

    if args.output is not None and args.output.suffix:  # a file (a folder keeps default names)
        _output(args.output, "-o", args.file)
    try:
        written = plot_atlas(args.file, args.sweep, output=args.output, fmt=args.format,
                             style=args.style, dpi=args.dpi, progress=not args.quiet,
                             sensitivity=args.sensitivity)
    except ValueError as err:
        print(f"pendjax: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return 0


# -- atlas query -----------------------------------------------------------------------------------

QUERY_ARGS = tuple(a.name for a in cv.STATE_AXES) + cv.CONDITION_NAMES
"""The arguments (and CSV columns) of `pendjax atlas query`, those of `Lookup.classify`."""

ANGULAR = tuple(name for name in QUERY_ARGS if cv.AXES[name].units.startswith("rad"))
"""The arguments in rad or rad/s, given in degrees (deg/s) with `--deg`."""


def _help(axis: cv.Axis) -> str:
    """The help text of an axis's flag: its long name, and its unit unless dimensionless."""
    text = axis.long_name if axis.units == "1" else f"{axis.long_name}, {axis.units}"
    return text.replace("%", "%%")


def _param(text: str):  # (path, value) of --param PATH=X
    from .atlas.paxes import flag
    return flag(text)


def add_query(sub) -> None:
    p = sub.add_parser("query", help="classify states (STABLE / UNSTABLE_REGION_EXISTS / "
                       "NO_STABLE_REGION) from an atlas",
                       description="Label states (beta_r, r) at conditions by interpolating the "
                       "atlas's stability surfaces, with the signed margin in rad/s (positive "
                       "inside: the yaw-rate distance to the nearer surface), its error bound in "
                       "rad/s and whether the label is confident (|margin| > error; else flagged, "
                       "still with its best label), the sweep that "
                       "answered and the condition it answered at (an omitted axis that the sweep "
                       "varies is taken at the atlas's nominal value, and said so; a clipped "
                       "input too). One query from the flags, or a CSV of logged samples whose "
                       f"columns are named as the flags with '_' ({', '.join(QUERY_ARGS)}; other "
                       "columns, such as a time, are passed through unread); the output CSV adds "
                       "the columns " + ", ".join(ANSWER_COLUMNS) + " (SI units). Units are SI "
                       "(rad, rad/s, m/s, fractions) unless --deg.")
    p.add_argument("file", type=pathlib.Path, help="atlas file (HDF5)")
    for name in QUERY_ARGS:
        p.add_argument("--" + name.replace("_", "-"), dest=name, type=_finite, default=None,
                       metavar="X", help=_help(cv.AXES[name]))
    p.add_argument("--param", action="append", default=[], metavar="PATH=X", type=_param,
                   help="a parameter axis's value, e.g. tires.rear.mu=0.8 (repeatable)")
    p.add_argument("--csv", type=pathlib.Path, default=None, metavar="SAMPLES",
                   help="classify every row of this CSV file instead of one query (UTF-8, a "
                   "byte-order mark allowed; an empty or 'nan' cell is a missing value, labelled "
                   "INVALID)")
    p.add_argument("--out", type=pathlib.Path, default=None,
                   help="write the CSV result here (default: stdout; LF line endings)")
    p.add_argument("--deg", action="store_true",
                   help=f"{', '.join(ANGULAR)} in degrees or deg/s (flags and CSV columns); the "
                   "margin and the condition answered at stay in SI units")
    p.add_argument("--group", default=None, help="the sweep to use (default: chosen by coverage)")
    p.add_argument("--out-of-range", choices=("error", "clip", "nan"), default="error",
                   help="queries outside the atlas's axes: fail (default), clamp onto the axes (the "
                   "answer names what it clipped), or label INVALID")
    p.add_argument("--json", action="store_true",
                   help="JSON instead of text/CSV: one object {label, code, margin, margin_units, "
                   "error, confident, sweep, query, condition, clipped, nominal} for a single query; with --csv JSON "
                   "Lines, one object per row (its columns: query columns as numbers, others as "
                   "text; then label, code, margin, ...); margin null where not finite")
    cli_robust.add_flags(p)
    p.set_defaults(func=run_query)


ANSWER_COLUMNS = ("label", "margin", "error", "confident", "sweep", *(f"condition_{a}" for a in cv.CONDITION_NAMES),
                  "clipped", "nominal")
"""The columns `pendjax atlas query --csv` adds after the input's: the answer (label, margin, its
error bound in rad/s, and `true` where the label is confident, `false` where flagged), the sweep
that gave it, the condition it was computed at (SI), the inputs clipped onto the sweep and the axes
taken at the nominal value (names separated by spaces)."""


def run_query(args) -> int:
    import csv

    from .atlas.lookup import Label, Lookup
    from .atlas.report import query_json
    from .atlas.samples import read_samples

    scale = {k: (math.pi / 180 if args.deg and k in ANGULAR else 1.0) for k in QUERY_ARGS}
    flags = {k: getattr(args, k) for k in QUERY_ARGS if getattr(args, k) is not None}
    if args.csv is None and ("beta_r" not in flags or "r" not in flags):
        raise CliError("give --beta-r and --r (or --csv SAMPLES)")
    if args.csv is not None and flags:
        raise CliError(f"--csv takes its values from the file; drop --{next(iter(flags))}")
    if args.out is not None:
        _output(args.out, "--out", args.file, args.csv)
    lookup = Lookup.open(args.file)
    opts = dict(group=args.group, out_of_range=args.out_of_range, params=dict(args.param) or None)
    try:
        if args.csv is None:
            q = {k: v * scale[k] for k, v in flags.items()}
            answer = cli_robust.classify(lookup, args, q, opts)
            if args.json:
                print(_json(query_json(*answer, answer.sweep, q, condition=answer.condition,
                                       clipped=answer.clipped, nominal=answer.nominal,
                                       error=answer.error, confident=answer.confident)))
            else:
                print(f"{answer.label.name} margin {answer.margin:+.6g} rad/s, error "
                      f"{answer.error:.3g} rad/s, {'confident' if answer.confident else 'flagged'} "
                      f"({answer.where()})")
            return 0
        reserved = {*ANSWER_COLUMNS, *query_json(0, 0.0, "", {}, condition={})}
        header, rows, values = read_samples(args.csv, QUERY_ARGS, reserved)
        unread = [c for c in header if c not in QUERY_ARGS]
        if unread:
            print(f"pendjax: note: {args.csv}: column(s) {', '.join(unread)} are not query "
                  "arguments; passed through unread", file=sys.stderr)
        answer = cli_robust.classify(lookup, args, {c: values[c] * scale[c] for c in values}, opts)
    except (ValueError, TypeError) as err:  # TypeError: an unknown parameter path
        raise CliError(str(err)) from None
    condition = {k: v.tolist() for k, v in answer.condition.items()}
    moved = {k: v.tolist() for k, v in answer.moved.items()}
    clipped = [[k for k, mask in moved.items() if mask[i]] for i in range(len(rows))]
    out = open(args.out, "w", newline="") if args.out else sys.stdout
    try:
        labels, margins = answer.label.tolist(), answer.margin.tolist()
        errors, sure = answer.error.tolist(), answer.confident.tolist()
        if args.json:
            for i, row in enumerate(rows):
                given = {c: (values[c][i] if c in values else cell) for c, cell in zip(header, row)}
                given = {c: None if isinstance(v, float) and math.isnan(v) else v
                         for c, v in given.items()}
                at = {k: v[i] for k, v in condition.items()}
                out.write(_json({**given, **query_json(labels[i], margins[i], answer.sweep,
                                                       condition=at, clipped=clipped[i],
                                                       nominal=answer.nominal, error=errors[i],
                                                       confident=sure[i])}) + "\n")
            return 0
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(header + list(ANSWER_COLUMNS))
        for i, row in enumerate(rows):
            writer.writerow(row + [Label(labels[i]).name, repr(margins[i]), repr(errors[i]),
                                   "true" if sure[i] else "false", answer.sweep,
                                   *(repr(v[i]) for v in condition.values()),
                                   " ".join(clipped[i]), " ".join(answer.nominal)])
    finally:
        if args.out:
            out.close()
    return 0


# -- atlas explore ---------------------------------------------------------------------------------


def add_explore(sub) -> None:
    p = sub.add_parser("explore", help="the stable regions of an atlas in a browser (HTML page or "
                       "live app)",
                       description="Write one self-contained HTML page (opens offline from disk) "
                       "with a slider per varying condition axis of each sweep, the (beta_r, r) map "
                       "of the stability labels, the r_lo/r_hi envelope, the equilibria and the "
                       "label and margin under the pointer. With --live, serve instead a Bokeh app "
                       "whose sliders are continuous: each move computes the region with the engine "
                       "on a small grid (beside the nearest stored node when SOURCE is an atlas).")
    p.add_argument("source", type=pathlib.Path, metavar="SOURCE",
                   help="atlas file (HDF5); with --live also a sweep spec (TOML)")
    p.add_argument("-o", "--output", type=pathlib.Path, default=None,
                   help="HTML file (default: SOURCE with the suffix .html)")
    p.add_argument("--sweep", default=None, help="the sweep shown first (default: the first)")
    p.add_argument("--live", action="store_true", help="serve the live app instead of writing a page")
    p.add_argument("--host", default="127.0.0.1",
                   help="live: address to bind (default 127.0.0.1, this machine only; another "
                   "address makes the app reachable from the network)")
    p.add_argument("--port", type=_port, default=5006,
                   help="live: port, 0 to 65535 (default 5006; 0: any free port)")
    p.add_argument("--grid", type=_count(2), default=None, metavar="N",
                   help="live: grid points per axis of each computed region (default 48)")
    cli_envelope.add_envelope_flag(p, "drawn on the page's map beside the hand-built "
                                  "Beal-Gerdes envelope (the live map always shows both)")
    p.set_defaults(func=run_explore)


def _port(text: str) -> int:
    """An argparse type: a TCP port number, 0 to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port from 0 to 65535 (0: any free port), "
                                         f"got {value}")
    return value


def run_explore(args) -> int:
    import importlib.util

    if importlib.util.find_spec("bokeh") is None:
        raise CliError("the explorer needs Bokeh, an optional dependency: pip install 'pendjax[explorer]'")
    if not args.live:
        if args.grid is not None or args.host != "127.0.0.1" or args.port != 5006:
            print("pendjax: error: --host, --port and --grid are for --live", file=sys.stderr)
            return EXIT_USAGE
        from .explore.page import write_explorer

        out = _output(args.output or args.source.with_suffix(".html"), "-o", args.source,
                      makes_folder=True)
        path = write_explorer(args.source, out, sweep=args.sweep, envelope=args.envelope)
        print(f"{path}: {path.stat().st_size / 1e6:.2f} MB, open {path.resolve().as_uri()}")
        return 0
    if args.output is not None:
        print("pendjax: error: -o writes a page; --live serves an app instead", file=sys.stderr)
        return EXIT_USAGE
    import jax

    from .explore.live import LIVE_GRID, LiveSource, serve

    source = LiveSource(args.source)
    if source.spec.numerics.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    try:
        serve(source, host=args.host, port=args.port, grid=args.grid or LIVE_GRID, sweep=args.sweep)
    except OSError as err:
        print(f"pendjax: error: cannot serve on {args.host}:{args.port}: {err.strerror or err}",
              file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pendjax: live explorer stopped", file=sys.stderr)
    return 0


# -- atlas export ----------------------------------------------------------------------------------


def add_export(sub) -> None:
    p = sub.add_parser("export", help="the atlas as C99: a header and a source file",
                       description="Write the atlas's tables and its classifier as C99 into DIR: "
                       "PREFIX_atlas.h and PREFIX_atlas.c, whose PREFIX_classify answers as "
                       "pendjax.lookup.Lookup (no allocation, no mutable global state, <math.h> and "
                       "<stdint.h> only; docs/atlas-format.md documents the interface).")
    p.add_argument("file", type=pathlib.Path)
    p.add_argument("--c", type=pathlib.Path, required=True, metavar="DIR",
                   help="the folder to write the C files into (made if missing)")
    p.add_argument("--sweep", action="append", default=None, metavar="NAME",
                   help="a sweep to export (repeat for several; default: every sweep)")
    p.add_argument("--prefix", default="pjx",
                   help="the C identifier that starts every name and the file names (default pjx)")
    cli_envelope.add_envelope_flag(p, "its rows and PREFIX_envelope_contains in the C files")
    p.set_defaults(func=run_export)


def run_export(args) -> int:
    from .atlas.export_c import ExportError, export, file_names

    if args.c.exists() and not args.c.is_dir():
        raise CliError(f"--c {args.c}: is a file; give a folder")
    try:
        names = file_names(args.prefix)
        for name in names:
            _output(args.c / name, "--c", args.file, makes_folder=True)
        written = export(args.file, args.c, args.sweep, args.prefix, envelope=args.envelope)
    except ExportError as err:
        raise CliError(str(err)) from None
    for path in written:
        print(path)
    return 0


def add_envelope(sub) -> None:
    cli_envelope.add_envelope(sub, run_envelope)


def run_envelope(args) -> int:
    if args.json is not None:
        _output(args.json, "--json", args.file)
    return cli_envelope.run_envelope(args)


# -- the entry point -------------------------------------------------------------------------------

ATLAS_COMMANDS = [add_build, add_info, add_plot, add_query, add_explore, add_export, add_envelope]
"""The `pendjax atlas` subcommands: each adds its parser to the subparsers it is given."""


def version() -> str:
    """The installed package's version (its metadata; `pendjax.__version__` where not installed)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("pendjax")
    except importlib.metadata.PackageNotFoundError:
        from . import __version__

        return __version__


def _json(value) -> str:
    """`value` as JSON text (strict: no NaN or Infinity; the callers write None for those)."""
    import json

    return json.dumps(value, ensure_ascii=False, allow_nan=False, default=str)


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pendjax", description="Stable regions of a car's yaw/lateral motion. "
                     "Units are SI throughout.")
    parser.add_argument("--version", action="version", version=f"pendjax {version()}",
                        help="print the version of pendjax and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    atlas = sub.add_parser("atlas", help="precomputed stability surfaces over a sweep (HDF5)",
                           description="Build, inspect and plot stability atlases.")
    atlas_sub = atlas.add_subparsers(dest="atlas_command", required=True, metavar="SUBCOMMAND")
    for add in ATLAS_COMMANDS:
        add(atlas_sub)
    return parser


def _error(message: str) -> None:
    """Print `message` as one line `pendjax: error: ...` on stderr (an HDF5 message may hold
    newlines)."""
    print(f"pendjax: error: {' '.join(message.split())}", file=sys.stderr)


def _compiles(args) -> bool:
    """Whether the command compiles region programs (so wants the persistent caches): a build,
    or a live explorer."""
    return args.func is run_build or (args.func is run_explore and args.live)


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """Show a warning as one line `pendjax: warning: ...` on stderr (Python's own format takes
    two lines and names pendjax's source file)."""
    print(f"pendjax: warning: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv=None) -> int:
    """Run the `pendjax` command; returns the exit status."""
    args = make_parser().parse_args(argv)
    with warnings.catch_warnings():  # restores Python's own display on return
        warnings.showwarning = _warning_line
        return _run(args)


def _run(args) -> int:
    """Run the parsed command `args`: errors a user can cause become one line, never a traceback."""
    from .atlas.errors import AtlasError, SpecError
    from .atlas.samples import SamplesError
    from .budget import BudgetError
    from .cache import enable_compilation_cache

    try:
        if _compiles(args):  # reading or querying an atlas needs no cache and never waits for it
            enable_compilation_cache()  # a per-user persistent cache (pendjax.cache): compile once
    except ValueError as err:  # PENDJAX_CACHE_MAX_MB is not a size
        _error(str(err))
        return EXIT_USAGE
    try:
        return args.func(args) or 0
    except (AtlasError, SpecError, SamplesError, BudgetError, CliError) as err:
        _error(str(err))
        return EXIT_USAGE
    except OSError as err:  # a file the user named cannot be read or written
        _error(f"{err.filename}: {err.strerror or err}" if err.filename else str(err))
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pendjax: interrupted; continue with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
