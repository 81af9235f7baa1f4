"""The ``orbit-cosim`` command: a thin layer over :func:`cosim.run` and :func:`cosim.render.render_recording`.

orbit-cosim run [SCENARIO] [--mode adaptive|fixed|both] [--plant FMU] [--seed N] [--duration H] [--out DIR]
orbit-cosim render RECORDING.rrd --out PNG [--time SECONDS]
orbit-cosim scenarios
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim.campaign import cli as campaign_cli

__all__ = ["main"]

DEFAULT_SCENARIO = "vleo-250km"
# Exit statuses (the README's table): 0 success, 2 bad input or environment, 3 a mode lost station,
# 130 Ctrl-C, 128 + N stopped by signal N (143 SIGTERM, 129 SIGHUP).
EXIT_BAD_INPUT, EXIT_STATION_LOST, EXIT_INTERRUPTED = 2, 3, 130


def _parser() -> argparse.ArgumentParser:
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
    run.add_argument("--mode", choices=("adaptive", "fixed", "both"), default="both")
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

    sub.add_parser("scenarios", help="list the shipped scenarios")
    campaign_cli.add_parser(sub)
    return parser


def parse_overrides(items: list[str]) -> dict[str, object]:
    """``["sensor.sigma_position_m=3", "reference.kind=circular"]`` -> a dict of TOML-typed values."""
    from cosim.scenario import ScenarioError, tomllib

    out: dict[str, object] = {}
    problems = []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            problems.append(f"--set {item!r}: expected TABLE.KEY=VALUE")
            continue
        try:
            value: object = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word is a string (reference.kind=circular)
        out[key.strip()] = value
    if problems:
        raise ScenarioError("--set", problems)
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.runner import run

    result = run(
        args.scenario,
        mode=args.mode,
        plant=args.plant,
        seed=args.seed,
        duration_h=args.duration,
        overrides=parse_overrides(args.overrides),
        out_dir=args.out,
        progress=not args.quiet,
    )
    print(result.table())
    print(f"\nrecording: {result.recording_path}\nmetrics:   {result.metrics_path}")
    lost = [m for m, metrics in result.metrics.items() if not metrics.station_kept]
    return EXIT_STATION_LOST if lost else 0


def _cmd_render(args: argparse.Namespace) -> int:
    from cosim.render import render_recording

    png = render_recording(args.recording, args.out, sim_time_s=args.time)
    print(f"wrote {png}")
    return 0


def _cmd_scenarios(_: argparse.Namespace) -> int:
    from cosim.scenario import load_scenario, shipped_scenarios

    for name in shipped_scenarios():
        sc = load_scenario(name)
        print(f"{name:22s} {sc.scenario.description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit status (see ``EXIT_*``: 2 bad input, 3 station lost, 130 Ctrl-C)."""
    from cosim.errors import USER_ERRORS

    args = _parser().parse_args(argv)
    commands = {"run": _cmd_run, "render": _cmd_render, "scenarios": _cmd_scenarios, "campaign": campaign_cli.run}
    try:
        return commands[args.command](args)
    except KeyboardInterrupt as exc:
        notes = "\n".join(getattr(exc, "__notes__", []))
        signum = getattr(exc, "signum", None)
        print(f"\norbit-cosim: {exc if signum else 'interrupted'}. {notes}", file=sys.stderr)
        return 128 + signum if signum else EXIT_INTERRUPTED
    except USER_ERRORS as exc:
        print(f"orbit-cosim: error: {exc}", file=sys.stderr)
        for note in getattr(exc, "__notes__", []):
            print(f"orbit-cosim: {note}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
