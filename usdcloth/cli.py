"""The ``usdcloth`` command line: ``simulate``, ``inspect``, ``report``, ``bench`` and ``import-obj``."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading

from .errors import UsdClothError
from .scene import SolverMethod
from .launch_plan import DEFAULT_BLOCK_DIM, MAX_BLOCK_DIM
from .reference import REFERENCE_PRECISIONS

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line (no usage dump)."""

    def error(self, message):
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _frame_range(text: str) -> tuple[int, int]:
    parts = text.split(":")
    try:
        first, last = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST whole frames, got {text!r}") from None
    if last <= first:
        raise argparse.ArgumentTypeError(f"the last frame must follow the first, got {text!r}")
    return first, last


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _strain(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a strain >= 0 (0.05 for 5%), got {text!r}") from None
    if not value >= 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite strain >= 0 (0.05 for 5%), got {text!r}")
    return value


def _comma_list(text: str, parse_item, what: str) -> list:
    """The items of a comma-separated list, each parsed by ``parse_item``. An empty list or an
    empty item (``1,,2``, a trailing comma) is refused rather than read as fewer items."""
    parts = [part.strip() for part in text.split(",")]
    if not all(parts):
        raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
    return [parse_item(part) for part in parts]


def _positive_ints(text: str) -> list[int]:
    return _comma_list(text, _positive_int, "whole numbers >= 1")


def _strains(text: str) -> list[float]:
    return _comma_list(text, _strain, "strains >= 0")


def _block_dims(text: str) -> list[int]:
    def block_dim(part: str) -> int:
        value = _positive_int(part)
        if value > MAX_BLOCK_DIM:
            raise argparse.ArgumentTypeError(f"a block holds at most {MAX_BLOCK_DIM} threads, got {part!r}")
        return value

    return _comma_list(text, block_dim, "block sizes")


def _grid_sizes(text: str) -> list[int]:
    sizes = _positive_ints(text)
    if any(size < 2 for size in sizes):
        raise argparse.ArgumentTypeError(f"a cloth needs at least 2 points a side, got {text!r}")
    return sizes


def _choices(*allowed):
    names = ", ".join(allowed)

    def allowed_name(name: str) -> str:
        if name not in allowed:
            raise argparse.ArgumentTypeError(f"expected some of {names}, got {name!r}")
        return name

    def parse(text: str) -> list[str]:
        return _comma_list(text, allowed_name, f"names from {names}")

    return parse


def _prim_paths(text: str) -> tuple[str, ...]:
    return tuple(_comma_list(text, str, "prim paths"))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="usdcloth", description="XPBD cloth simulation for USD stages (NVIDIA Warp).")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def add_stage_options(sub):
        sub.add_argument("input", metavar="IN", help="USD stage (.usda, .usdc, .usd)")
        sub.add_argument("--frames", type=_frame_range, metavar="A:B",
                         help="first and last frame (default: the stage's start and end time codes)")
        sub.add_argument("--substeps", type=_positive_int, metavar="N", help="substeps per frame")
        sub.add_argument("--iterations", type=_positive_int, metavar="N", help="constraint passes per substep")
        sub.add_argument("--solver", choices=SolverMethod.ALL, help="constraint solver")
        sub.add_argument("--no-contact-strain-limit", action="store_const", const=False, default=None,
                         dest="contact_strain_limit",
                         help="no stretch-limit pass and frictionless collisions after each substep's collisions "
                              "(cloth:contactStrainLimit, on by default: 1.15-2.1x the time a frame on a GPU, "
                              "1.25-1.4x on the CPU, for 1.2-3x less max strain on drapes)")
        sub.add_argument("--no-coarse-prolongation", action="store_const", const=False, default=None,
                         dest="coarse_prolongation",
                         help="a drape's coarse levels move their representative points only, not carried down "
                              "to the rest (cloth:coarseProlongation)")
        sub.add_argument("--max-strain", type=_strain, metavar="F",
                         help="run a frame again at 2x, 4x, then 8x the substeps while its max edge strain passes F "
                              "(0.05 for 5%%; 0 off; cloth:maxStrain)")
        sub.add_argument("--self-collision", action=argparse.BooleanOptionalAction, default=None,
                         help="keep every cloth off itself and off the others, or (--no-self-collision) none, "
                              "whatever each cloth's cloth:selfCollision says (default: what it says)")
        sub.add_argument("--prims", type=_prim_paths, metavar="PATHS",
                         help="comma-separated prim paths: compose only these subtrees (a population mask)")

    simulate = commands.add_parser("simulate", help="simulate the cloth of a stage into a cache layer")
    add_stage_options(simulate)
    simulate.add_argument("-o", "--output", required=True, metavar="OUT",
                          help="output layer (.usda text or .usdc binary); sublayers IN")
    simulate.add_argument("--device", metavar="D", help="cpu, cuda or cuda:N (default: cuda if present)")
    simulate.add_argument("--velocities", action="store_true", help="also write time-sampled velocities")
    simulate.add_argument("--writers", type=_positive_int, default=1, metavar="N",
                          help="write the cache with N processes, as value clips in OUT's folder "
                               "(<OUT name>.clips/) that OUT names: for large cloths, where writing bounds "
                               "the run (default 1: one layer)")
    simulate.add_argument("--metrics", metavar="JSON", help="also write per-frame accuracy metrics to this JSON file")
    simulate.add_argument("--no-progress", action="store_true", help="no progress bar")
    simulate.add_argument("--progress-lines", action="store_true",
                          help="report progress as 'progress DONE/TOTAL' lines on stderr (for DCC plugins)")

    inspect = commands.add_parser("inspect", help="list cloth, colliders and settings; report problems")
    add_stage_options(inspect)

    env = commands.add_parser("env", help="print the environment setting that lets usdview and other USD "
                                          "applications load the cloth schema")
    env.add_argument("--shell", choices=("sh", "fish", "powershell", "cmd"), default="sh",
                     help="the syntax to print (default sh)")

    show = commands.add_parser("preview", help="render a simulated stage headless to a .png or .gif")
    show.add_argument("input", metavar="OUT", help="a usdcloth cache (or any stage with ClothAPI meshes)")
    show.add_argument("-o", "--output", required=True, metavar="IMAGE", help="preview.png (last frame) or .gif")
    show.add_argument("--frames", type=_frame_range, metavar="A:B", help="frame range (default: the stage's)")
    show.add_argument("--every", type=_positive_int, default=1, metavar="N", help="every Nth frame in a GIF")
    show.add_argument("--size", default="480x360", metavar="WxH", help="image size in pixels (default 480x360)")
    show.add_argument("--device", metavar="D", help="cpu, cuda or cuda:N")

    report = commands.add_parser("report", help="speed against error for a sweep of substeps and iterations")
    report.add_argument("input", metavar="IN", help="USD stage with cloth")
    report.add_argument("--substeps", type=_positive_ints, default=[1, 2, 5, 10, 20], metavar="LIST",
                        help="comma-separated substep counts (default 1,2,5,10,20)")
    report.add_argument("--iterations", type=_positive_ints, default=[1, 2, 5], metavar="LIST",
                        help="comma-separated iteration counts (default 1,2,5)")
    report.add_argument("--max-strain", type=_strains,
                        default=[0.0], metavar="LIST", dest="max_strains",
                        help="max-strain targets to sweep too (0.03 for 3%%; 0, the default, runs every frame at "
                             "its substeps)")
    report.add_argument("--reference-substeps", type=_positive_int, metavar="N",
                        help="substeps of the reference (default 16 x the largest in --substeps, rounded up to "
                             "a common multiple of the counts swept)")
    report.add_argument("--reference-precision", choices=REFERENCE_PRECISIONS, default="auto",
                        help="float64: numpy on the host, cloth and pins only; float32: the solver itself on "
                             "--device (colliders and attachments too, ~25x faster on the CPU); auto (the "
                             "default): float64 where the stage allows it")
    report.add_argument("--frames", type=_frame_range, metavar="A:B", help="frame range (default: the stage's)")
    report.add_argument("--device", metavar="D", help="cpu, cuda or cuda:N")
    report.add_argument("-o", "--output", default="report", metavar="FOLDER",
                        help="where report.md, report.json and report.png go (default ./report)")

    bench = commands.add_parser("bench", help="time built-in scenes per stage, with their accuracy")
    bench.add_argument("--scene", type=_choices("hanging", "sphere", "mesh"), default=["hanging"], metavar="LIST",
                       help="comma-separated: hanging, sphere, mesh (default hanging)")
    bench.add_argument("--sizes", type=_grid_sizes, default=[32, 64, 128], metavar="LIST",
                       help="cloth points per side (default 32,64,128)")
    bench.add_argument("--collider-triangles", type=_positive_ints, default=[10000], metavar="LIST",
                       help="triangles of the mesh scene's collider (default 10000)")
    bench.add_argument("--block-dims", type=_block_dims, default=[DEFAULT_BLOCK_DIM], metavar="LIST",
                       help=f"CUDA threads per block (default {DEFAULT_BLOCK_DIM})")
    bench.add_argument("--order", type=_choices("rows", "morton", "sorted", "mixed", "by-direction"),
                       default=["rows"], metavar="LIST",
                       help="layout: rows (the grid's numbering), morton (a Z-order curve; constraints sorted by "
                            "point inside each colour), sorted (rows, constraints sorted by point inside each "
                            "colour), mixed / by-direction (rows, the grid's edges and hinges coloured with "
                            "their directions mixed / one direction at a time, for every cloth; rows does the "
                            "latter for pinned or attached cloth only); default rows")
    bench.add_argument("--launches", type=_choices("auto", "per-colour", "fused", "tiled", "one-block"),
                       default=["auto"],
                       metavar="LIST", help="a substep as a launch a colour (per-colour), the same with each "
                                            "stretch of small colours as one launch of one block (fused), fused "
                                            "with the mesh's colours solved inside tiles of neighbouring points "
                                            "in one launch (tiled), as one launch of one block (one-block), or as "
                                            "the solver picks (auto, the default)")
    bench.add_argument("--prolongation", type=_choices("on", "off"), default=["on"], metavar="LIST",
                       help="on: the coarse levels of a drape carry their moves down to every point (the "
                            "default); off: only their representatives move; on,off: both")
    bench.add_argument("--contact-strain-limit", type=_choices("on", "off"), default=["on"], metavar="LIST",
                       help="on (the default, as cloth:contactStrainLimit): after each substep's collisions, "
                            "limit stretch and collide again without friction (scenes with a collider); off: "
                            "not; off,on: both")
    bench.add_argument("--far-points", type=_choices("auto", "skip", "query"), default=["auto"], metavar="LIST",
                       help="skip: points far from a mesh collider skip its pass, leaving them as a full pass "
                            "would; query: every point queries every mesh in every pass; auto (the default): "
                            "skip on the CPU, query on a GPU, where skipping measured slower; query,skip: both")
    bench.add_argument("--substeps", type=_positive_ints, default=[10], metavar="LIST")
    bench.add_argument("--iterations", type=_positive_ints, default=[1], metavar="LIST")
    bench.add_argument("--frames", type=_positive_int, default=20, metavar="N", help="timed frames (default 20)")
    bench.add_argument("--writers", type=_positive_ints, default=[1], metavar="LIST",
                       help="cache writer processes of the with-output loop, as simulate --writers (default 1)")
    bench.add_argument("--device", metavar="D", help="cpu, cuda or cuda:N")
    bench.add_argument("--json", default="bench.json", metavar="PATH")
    bench.add_argument("--csv", metavar="PATH")
    bench.add_argument("--plot", metavar="PNG", help="also plot (needs matplotlib)")

    obj = commands.add_parser("import-obj", help="convert a Wavefront OBJ to a USD stage of meshes")
    obj.add_argument("input", metavar="IN.obj")
    obj.add_argument("-o", "--output", required=True, metavar="OUT", help="output stage (.usda or .usdc)")
    marks = obj.add_mutually_exclusive_group()
    marks.add_argument("--cloth", action="store_const", const="cloth", dest="mark", help="apply ClothAPI")
    marks.add_argument("--collider", action="store_const", const="collider", dest="mark",
                       help="apply ClothColliderAPI")
    obj.add_argument("--up-axis", choices=("Y", "Z"), default="Y", help="the stage's upAxis (default Y)")
    obj.add_argument("--meters-per-unit", type=float, default=1.0, metavar="F",
                     help="the stage's metersPerUnit: what one OBJ unit is in metres (default 1)")
    return parser


def _read_options(args):
    from .reader import ReadOptions

    return ReadOptions(frames=args.frames, substeps=args.substeps, iterations=args.iterations,
                       method=args.solver, contact_strain_limit=args.contact_strain_limit,
                       max_strain=args.max_strain, coarse_prolongation=args.coarse_prolongation,
                       self_collision=args.self_collision, prim_paths=args.prims)


class _Progress:
    """A progress bar on a terminal: tqdm when installed, else a plain counter; or, for
    a plugin reading stderr, one 'progress DONE/TOTAL' line a frame (and 'progress 0/TOTAL'
    once the stage is read)."""

    def __init__(self, enabled: bool, lines: bool = False):
        self.lines = lines
        self.enabled = enabled and sys.stderr.isatty() and not lines
        self.bar = None

    def __call__(self, done: int, total: int):
        if self.lines:
            # One write with its newline: print() writes the end apart, and a SIGTERM between
            # the two left the stop message on the progress line (a plugin reads lines).
            sys.stderr.write(f"progress {done}/{total}\n")
            sys.stderr.flush()
            return
        if not self.enabled:
            return
        if self.bar is None:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, unit="frame", leave=False)
            except ImportError:
                self.bar = False
        if self.bar:
            self.bar.update(done - self.bar.n)  # from 0: shown while the model builds
        else:
            sys.stderr.write(f"\rframe {done}/{total}")
            sys.stderr.flush()

    def close(self):
        if self.bar:
            self.bar.close()
        elif self.bar is False:
            sys.stderr.write("\r\033[K")


def _env_line(shell: str) -> str:
    from ._plugin import plugin_dir

    folder = str(plugin_dir())
    variable = "PXR_PLUGINPATH_NAME"
    return {
        "sh": f'export {variable}="{folder}${{{variable}:+:${variable}}}"',
        "fish": f'set -gx {variable} "{folder}" ${variable}',
        "powershell": f'$env:{variable} = "{folder};" + $env:{variable}',
        "cmd": f'set "{variable}={folder};%{variable}%"',
    }[shell]


def _image_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsdClothError(f"--size must be WIDTHxHEIGHT, got {text!r}") from None
    if not (8 <= width <= 8192 and 8 <= height <= 8192):
        raise UsdClothError(f"--size must be between 8x8 and 8192x8192, got {text!r}")
    return width, height


def _run(args) -> int:
    if args.command == "preview":
        from .preview import preview

        width, height = _image_size(args.size)
        times = preview(args.input, args.output, frames=args.frames, every=args.every, width=width,
                        height=height, device=args.device)
        print(f"rendered {len(times)} frame{'s' if len(times) != 1 else ''} -> {args.output}")
        return 0
    if args.command == "env":
        print(_env_line(args.shell))
        return 0
    if args.command == "bench":
        from .bench import PLOT_SUFFIXES, run_bench, write_bench
        from .warp_runtime import resolve_device
        from .writer import check_output_path

        device = resolve_device(args.device)
        for path, suffixes, what in ((args.json, (".json",), "--json"), (args.csv, (".csv",), "--csv"),
                                     (args.plot, PLOT_SUFFIXES, "--plot")):
            if path:  # said before the scenes run, not after
                check_output_path(path, None, suffixes, what)

        def show(row):
            stages = ", ".join(f"{stage} {ms:.3f}" for stage, ms in row.stage_ms.items())
            print(f"{row.scene} {row.points} points, {row.collider_triangles} collider triangles, "
                  f"{row.substeps}x{row.iterations}, block {row.block_dim}, {row.order}, {row.launches}"
                  f"{', prolonged' if row.prolongation else ''}"
                  f"{', contact strain limit' if row.contact_strain_limit else ''}"
                  f"{', far points skip' if row.far_points_skip else ''}: "
                  f"{row.ms_per_frame:.3f} ms/frame "
                  f"({row.ms_per_frame_with_output:.3f} with output"
                  f"{f' by {row.writers} writers' if row.writers > 1 else ''}, {100 * row.output_share:.0f}% of wall); "
                  f"{stages} ms; max strain {100 * row.strain_max:.2f}% (mean {100 * row.strain_mean:.2f}%), "
                  f"{row.penetration_count} inside; "
                  f"{row.device_bytes_per_point:.0f} B/point", flush=True)

        rows = run_bench(args.scene, args.sizes, args.collider_triangles, args.block_dims, args.substeps,
                         args.iterations, device=device, frames=args.frames, progress=show, orders=args.order,
                         launches=args.launches, prolongations=[value == "on" for value in args.prolongation],
                         contact_strain_limits=[value == "on" for value in args.contact_strain_limit],
                         far_points=[None if value == "auto" else value == "skip" for value in args.far_points],
                         writers=args.writers)
        written = write_bench(rows, args.json, args.csv, args.plot)
        if written:
            print("wrote " + ", ".join(written))
        return 0
    if args.command == "report":
        from .report import markdown_table, run_report, write_report
        from .writer import check_output_folder

        check_output_folder(args.output, "the report's folder")  # before the sweep, which may take minutes
        results, facts = run_report(args.input, args.substeps, args.iterations, device=args.device,
                                    reference_substeps=args.reference_substeps, frames=args.frames,
                                    max_strains=args.max_strains, reference_precision=args.reference_precision,
                                    progress=lambda line: print(line, file=sys.stderr))
        written = write_report(results, facts, args.output)
        print(markdown_table(results, facts), end="")
        print("wrote " + ", ".join(str(p) for p in written))
        return 0
    if args.command == "import-obj":
        from .obj_import import import_obj

        paths = import_obj(args.input, args.output, mark=args.mark, up_axis=args.up_axis,
                           meters_per_unit=args.meters_per_unit)
        print(f"wrote {len(paths)} mesh{'es' if len(paths) != 1 else ''} ({', '.join(paths)}) -> {args.output}")
        return 0
    if args.command == "inspect":
        from .inspection import inspect_report

        report, ok = inspect_report(args.input, _read_options(args))
        print(report)
        return 0 if ok else 1
    from .simulate import simulate

    progress = _Progress(not args.no_progress, args.progress_lines)
    try:
        result = simulate(args.input, args.output, options=_read_options(args), device=args.device,
                          write_velocities=args.velocities, progress=progress,
                          warn=lambda message: print(f"usdcloth: warning: {message}", file=sys.stderr),
                          metrics_path=args.metrics, writers=args.writers)
    finally:
        progress.close()
    print(result.summary())
    return 0


class _Stopped(BaseException):
    """The process was asked to stop (SIGTERM, SIGHUP): raised in the main thread so that,
    like Ctrl-C's KeyboardInterrupt, it unwinds the run and removes its temporary files."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _stop_signals_unwind():
    """While inside, SIGTERM and SIGHUP raise ``_Stopped`` instead of ending the process
    at once: a farm's job timeout, a closed terminal and the Blender add-on's Esc
    (``Popen.terminate``) would otherwise leave a streamed cache's hidden temporary file
    beside the output. A second signal during the unwinding is ignored."""
    if threading.current_thread() is not threading.main_thread():  # signal.signal works there only
        yield
        return

    def stop(signum, _frame):
        signal.signal(signum, signal.SIG_IGN)
        raise _Stopped(signum)

    previous = {number: signal.signal(number, stop)
                for number in (getattr(signal, name, None) for name in ("SIGTERM", "SIGHUP")) if number is not None}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def main(argv=None) -> int:
    """Entry point of the ``usdcloth`` console script; returns the exit status (128 + the
    signal's number when stopped by one, as a shell reports it)."""
    args = build_parser().parse_args(argv)
    try:
        with _stop_signals_unwind():
            return _run(args)
    except UsdClothError as exc:
        print(f"usdcloth: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("usdcloth: interrupted; no output written", file=sys.stderr)
        return 128 + signal.SIGINT
    except _Stopped as stopped:
        print(f"usdcloth: stopped by {signal.Signals(stopped.signum).name}; no output written", file=sys.stderr)
        return 128 + stopped.signum


if __name__ == "__main__":
    sys.exit(main())
