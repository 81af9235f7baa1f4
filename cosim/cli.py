"""The ``orbit-cosim`` command: a thin layer over :func:`cosim.run` and :func:`cosim.outputs.render.render_recording`.

orbit-cosim run [SCENARIO] [--mode adaptive|fixed|navigation-only|both|all] [--plant FMU] [--seed N]
    [--duration H] [--out DIR]
orbit-cosim render RECORDING.rrd --out PNG [--time SECONDS] [--tab NAME|all] [--width W --height H]
orbit-cosim report RUN_DIR [--out DIR] [--dpi N]
orbit-cosim events RUN_DIR [--key] [--kind PREFIX ...] [--mode MODE ...]
orbit-cosim scenarios
orbit-cosim keys [TABLE]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# Set before NumPy loads OpenBLAS. The per-step work multiplies matrices of 3 x 3 to 9 x 9, where OpenBLAS's
# worker threads add only wake-up latency, and the two modes (or a campaign's runs) already use the cores
# as processes. Measured on the 2-core machine: the default study 10.95-11.49 s against 11.45-12.88 s with
# the default threads, with identical metrics. A value the user set wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from cosim.campaign import cli as campaign_cli
from cosim.master import signals

__all__ = ["main", "build_parser", "parser_options"]

DEFAULT_SCENARIO = "vleo-250km"
# Exit statuses (the README's table): 0 success, 2 bad input or environment, 3 a mode lost station,
# 130 Ctrl-C, 128 + N stopped by signal N (143 SIGTERM, 129 SIGHUP).
EXIT_BAD_INPUT, EXIT_STATION_LOST, EXIT_INTERRUPTED = 2, 3, 130


def build_parser() -> argparse.ArgumentParser:
    """The ``orbit-cosim`` argument parser, with its subcommands (what :func:`main` parses with)."""
    parser = argparse.ArgumentParser(
        prog="orbit-cosim",
        description="Adaptive station-keeping co-simulation: truth FMU, GNSS navigation, SINDy and NMPC.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario and print the metrics table")
    run.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"shipped scenario name or TOML path (default: {DEFAULT_SCENARIO})",
    )
    run.add_argument(
        "--mode",
        choices=("adaptive", "fixed", "navigation-only", "both", "all"),
        default="both",
        help="adaptive, fixed, navigation-only (no identification: the filter's empirical acceleration in the "
        "NMPC), both (adaptive and fixed, the default) or all three",
    )
    run.add_argument(
        "--plant",
        type=Path,
        default=None,
        help="plant FMU (.fmu or unpacked directory); default: the built-in truth FMU (FMI 3.0)",
    )
    run.add_argument("--seed", type=int, default=None, help="override the scenario's random seed")
    run.add_argument("--duration", type=float, default=None, metavar="H", help="override the operations duration [h]")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="override one scenario key, validated like the file (repeatable); VALUE is TOML "
        "(3.0, true, [0, 10, 0]) or a bare string",
    )
    run.add_argument(
        "--out",
        type=Path,
        default=Path("recordings"),
        help="output directory for the .rrd recording and metrics.json (default: recordings/)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument(
        "--no-report", action="store_true", help="no report figures (series.npz is saved; `report` makes them later)"
    )

    report = sub.add_parser("report", help="(re)make a run folder's report (report.md and PNGs) from its saved series")
    report.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder (holding series.npz)")
    report.add_argument("--out", type=Path, default=None, help="where to write the report (default: RUN_DIR)")
    report.add_argument("--dpi", type=int, default=None, help="figure resolution (default: 80, 960 x 600 pixels)")

    render = sub.add_parser("render", help="screenshot a recording in the headless Rerun viewer")
    render.add_argument("recording", type=Path)
    render.add_argument("--out", type=Path, required=True, help="PNG file to write")
    render.add_argument(
        "--time",
        type=float,
        default=None,
        metavar="SECONDS",
        help="sim_time to show (default: the end of the recording)",
    )
    render.add_argument("--width", type=int, default=1600, help="image width in pixels (default: 1600)")
    render.add_argument("--height", type=int, default=900, help="image height in pixels (default: 900)")
    render.add_argument(
        "--palette",
        type=int,
        default=None,
        metavar="N",
        help="reduce the PNG to N colours (2-256), for a small file to commit (needs Pillow)",
    )
    render.add_argument(
        "--tab",
        default=None,
        metavar="NAME",
        help="the tab to show: tracking, cost, learning, trajectory, or 'all' for one PNG per tab "
        "(OUT-<tab>.png); default: the recording's first tab",
    )

    events = sub.add_parser("events", help="print a run's events as a table (from RUN_DIR/series.npz)")
    events.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder (holding series.npz)")
    events.add_argument(
        "--key",
        action="store_true",
        help="only the key events: model updates, transfer plans, the approach, storms, outages, errors",
    )
    events.add_argument(
        "--kind", action="append", default=[], metavar="PREFIX", help="only kinds that start with PREFIX (repeatable)"
    )
    events.add_argument("--mode", action="append", default=[], help="only this mode's events (repeatable)")
    events.add_argument("--width", type=int, default=110, help="cut each row to this many characters (default 110)")

    sub.add_parser("scenarios", help="list the shipped scenarios")
    keys = sub.add_parser("keys", help="list the scenario keys: type, default, unit, bounds, description")
    keys.add_argument("table", nargs="?", default=None, help="one table (orbit, sensor, ...); default: all")
    campaign_cli.add_parser(sub)
    return parser


class OverrideError(ValueError):
    """A ``--set`` override does not fit the scenario: every problem, each naming its ``--set`` argument."""

    def __init__(self, scenario_source: str | None, problems: list[str]):
        self.source, self.problems = scenario_source, list(problems)
        lines = "\n".join(f"  {p}" for p in self.problems)
        what = f"does not fit the scenario {scenario_source}" if scenario_source else "cannot be read"
        super().__init__(f"--set {what} ({len(self.problems)} problem(s)):\n{lines}")


def validated_overrides(scenario: str | Path, items: list[str]) -> dict[str, object]:
    """``--set`` items parsed and checked against the scenario, so that a typo on the command line is
    reported as the command line's (a problem of the file itself still names the file).

    Raises:
        OverrideError: an override that does not parse or does not validate, naming its ``--set`` argument.
    """
    from cosim.config import ScenarioError, load_scenario

    overrides = parse_overrides(items)
    if not overrides:
        return overrides
    sc = load_scenario(scenario)
    try:
        sc.replace(overrides)
    except ScenarioError as exc:
        given = {item.partition("=")[0].strip(): item for item in items}
        problems = []
        for problem in exc.problems:
            key, _, text = problem.partition(":")
            if key in given:
                problems.append(f"--set {given[key]}: {key}:{text}")
            else:  # a cross-check the overrides broke
                problems.append(f"{problem} (with --set {' '.join(given.values())})")
        raise OverrideError(sc.source, problems) from None
    return overrides


def parse_overrides(items: list[str]) -> dict[str, object]:
    """``["sensor.sigma_position_m=3", "reference.kind=circular"]`` -> a dict of TOML-typed values."""
    from cosim.config import tomllib
    from cosim.config.tomlfile import MAX_LINE_CHARS, nested_too_deep

    out: dict[str, object] = {}
    problems = []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            problems.append(f"--set {item[:80]!r}: expected TABLE.KEY=VALUE")
            continue
        if len(item) > MAX_LINE_CHARS:
            problems.append(f"--set {key.strip()[:80]}: the value is {len(text)} characters long")
            continue
        try:
            value: object = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word is a string (reference.kind=circular)
        except (RecursionError, ValueError, MemoryError) as exc:  # nested too deeply, too many digits
            reason = "nested too deeply" if isinstance(exc, RecursionError) else str(exc).split(";")[0]
            problems.append(f"--set {key.strip()[:80]}: not a usable value ({reason})")
            continue
        if nested_too_deep(value) is not None:
            problems.append(f"--set {key.strip()[:80]}: the value is nested too deeply")
            continue
        out[key.strip()] = value
    if problems:
        raise OverrideError(None, problems)
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    overrides = validated_overrides(args.scenario, args.overrides)
    if args.plant is not None:
        _check_plant_first(args, overrides)
    if not args.quiet:  # the imports below take seconds (CasADi, SciPy, Rerun): say so before they start
        print("orbit-cosim: loading the flight software and the solvers (CasADi, SciPy, Rerun) ...", file=sys.stderr,
              flush=True)  # fmt: skip
    from cosim.runner import run

    if not args.quiet:
        print(
            f"orbit-cosim: loaded in {time.perf_counter() - started:.1f} s; building the truth FMU (cached after the "
            "first run), checking the plant and assembling the mission; the lines below time from here",
            file=sys.stderr,
            flush=True,
        )
    result = run(
        args.scenario,
        mode=args.mode,
        plant=args.plant,
        seed=args.seed,
        duration_h=args.duration,
        overrides=overrides,
        out_dir=args.out,
        progress=not args.quiet,
        report=not args.no_report,
    )
    print(result.table())
    headline = result.headline()
    if headline:
        print(f"\n{headline}")
    print(f"\nrecording: {result.recording_path}\nmetrics:   {result.metrics_path}")
    if result.report_path is not None:
        print(f"report:    {result.report_path}")
    if result.stopped_by:
        folder = result.metrics_path.parent
        skipped = f" (no report: orbit-cosim report {folder} makes it)" if result.report_skipped else ""
        print(
            f"orbit-cosim: {result.stopped_by} came after the run had finished; its result is complete{skipped}",
            file=sys.stderr,
        )
    # Not judged (None: the run ended before arrival) is no failure: only a lost station exits 3.
    lost = [m for m, metrics in result.metrics.items() if metrics.station_kept is False]
    return EXIT_STATION_LOST if lost else 0


def _check_plant_first(args: argparse.Namespace, overrides: dict[str, object]) -> None:
    """A user's plant is checked against the scenario before the run's heavy imports (CasADi, Rerun, the
    navigation: seconds on a busy machine), so that a plant that does not fit is refused at once."""
    from cosim.config import load_scenario
    from cosim.world.plant_interface import check_plant

    sc = load_scenario(args.scenario).replace(overrides)
    check_plant(args.plant, sc.with_overrides(duration_h=args.duration, seed=args.seed))


def _cmd_render(args: argparse.Namespace) -> int:
    from cosim.outputs.render import TAB_NAMES, render_recording, render_tabs

    if args.tab == "all":
        out = Path(args.out)
        shots: dict[int | str | None, Path] = {
            name: out.with_name(f"{out.stem}-{name}{out.suffix or '.png'}") for name in TAB_NAMES
        }
        for png in render_tabs(args.recording, shots, sim_time_s=args.time, width=args.width, height=args.height):
            _reduce_palette(png, args.palette)
            print(f"wrote {png}")
        return 0
    png = render_recording(
        args.recording, args.out, sim_time_s=args.time, tab=args.tab, width=args.width, height=args.height
    )
    _reduce_palette(png, args.palette)
    print(f"wrote {png}")
    return 0


def _reduce_palette(png: Path, colors: int | None) -> None:
    if colors is None:
        return
    if not 2 <= colors <= 256:
        raise ValueError(f"--palette must be 2 to 256 colours, got {colors}")
    from PIL import Image

    with Image.open(png) as image:
        reduced = image.convert("RGB").quantize(colors)
    reduced.save(png, optimize=True)


def _cmd_report(args: argparse.Namespace) -> int:
    from cosim.outputs.report import write_report

    if not args.run_dir.is_dir():
        raise FileNotFoundError(f"no run folder at {args.run_dir}")
    report = write_report(args.run_dir, args.out, dpi=args.dpi)
    for figure in report.figures.values():
        print(f"wrote {figure.path}")
    print(f"wrote {report.path} ({report.elapsed_s:.2f} s)")
    return 0


def _cmd_events(args: argparse.Namespace) -> int:
    from cosim.outputs.events import format_events_table
    from cosim.outputs.series_io import SERIES_FILE, load_series

    if not args.run_dir.is_dir():
        raise FileNotFoundError(f"no run folder at {args.run_dir}")
    run = load_series(args.run_dir / SERIES_FILE)
    unknown = [m for m in args.mode if m not in (*run.modes, "scenario")]
    if unknown:
        print(
            f"orbit-cosim: error: --mode {', '.join(unknown)}: the run has the modes {', '.join(run.modes)} "
            "(and 'scenario')",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    print(
        format_events_table(
            run.events,
            windows=run.windows,
            key_only=args.key,
            kinds=args.kind,
            modes=args.mode,
            counts=run.event_counts,
            width=args.width,
        )
    )
    return 0


def _cmd_scenarios(_: argparse.Namespace) -> int:
    from cosim.config import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        sc = load_scenario(name)
        print(f"{name:22s} {sc.scenario.description}")
    return 0


def _cmd_keys(args: argparse.Namespace) -> int:
    from cosim.config.keys import UnknownTableError, format_keys

    try:
        print(format_keys(args.table))
    except UnknownTableError as exc:
        print(f"orbit-cosim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit status (see ``EXIT_*``: 2 bad input, 3 station lost, 130 Ctrl-C,
    128 + N stopped by signal N). SIGINT, SIGTERM and SIGHUP are handled from here on (:mod:`cosim.master.signals`)."""
    with signals.handled():
        try:
            from cosim.errors import USER_ERRORS

            handled: tuple[type[BaseException], ...] = (*USER_ERRORS, OverrideError)
            args = build_parser().parse_args(argv)
            commands = {"run": _cmd_run, "render": _cmd_render, "scenarios": _cmd_scenarios, "keys": _cmd_keys}
            commands.update({"campaign": campaign_cli.run, "report": _cmd_report, "events": _cmd_events})
            try:
                return commands[args.command](args)
            except handled as exc:
                with signals.deferred():
                    print(f"orbit-cosim: error: {exc}", file=sys.stderr)
                    for note in getattr(exc, "__notes__", []):
                        print(f"orbit-cosim: {note}", file=sys.stderr)
                return EXIT_BAD_INPUT
        except KeyboardInterrupt as exc:
            with signals.deferred():
                notes = " ".join(getattr(exc, "__notes__", [])) or "Nothing had been written yet."
                signum = getattr(exc, "signum", None)
                print(f"\norbit-cosim: {exc if signum else 'interrupted'}. {notes}", file=sys.stderr)
            return 128 + signum if signum else EXIT_INTERRUPTED


def parser_options(parser: argparse.ArgumentParser, subcommand: str | None = None) -> set[str]:
    """The option strings (``--mode``, ``-h``, ...) of ``parser``, or of its ``subcommand``'s parser.

    A documented hook for tools and tests (tests/test_docs_commands.py checks every documented option with
    it): argparse has no public way to list a parser's options or subcommands, so this is the one place that
    reads its internals. A subcommand the parser does not have is a ValueError naming the ones it has.
    """
    if subcommand is not None:
        choices: dict[str, argparse.ArgumentParser] = {}
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                choices.update(action.choices)
        if subcommand not in choices:
            raise ValueError(f"{parser.prog} has no subcommand {subcommand!r} (it has {', '.join(sorted(choices))})")
        parser = choices[subcommand]
    return set(parser._option_string_actions)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
