"""``orbit-cosim campaign``: the command's arguments and its entry point (kept light: Dask loads on use)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "run", "EXIT_RUNS_FAILED"]

# The campaign finished, but some runs failed or lost station (the summary lists them); 0 when all are ok
# (an infeasible draw, refused before flight, and a run that ended before arrival are no failures).
EXIT_RUNS_FAILED = 3


def add_parser(sub: argparse._SubParsersAction) -> None:
    campaign = sub.add_parser("campaign", help="run a campaign file (grids, dispersions, seeds) on a Dask cluster")
    campaign.add_argument("file", type=Path, help="campaign TOML file or shipped campaign name")
    campaign.add_argument("--workers", type=int, default=None, help="local Dask workers (default: the cores)")
    campaign.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing scheduler, tcp://...")
    campaign.add_argument("--out", type=Path, default=Path("recordings/campaigns"), help="campaign folder root")
    campaign.add_argument("--retry-failed", action="store_true", help="rerun only the runs that failed")


def run(args: argparse.Namespace) -> int:
    """Load and validate the campaign (exit 2 on any problem, all listed), run or resume it, print the summary.

    Returns 0 when every run kept station, 3 when some failed or lost station; SIGTERM and SIGHUP end it
    like Ctrl-C (the finished runs are kept; the same command resumes).
    """
    from cosim.campaign.execute import SUMMARY, reproduce_command, run_campaign
    from cosim.campaign.results import format_markdown_table
    from cosim.campaign.spec import CampaignError, load_campaign
    from cosim.master import signals

    if args.workers is not None and args.workers < 1:
        raise CampaignError("--workers", [f"--workers: {args.workers} must be at least 1"])
    if args.workers is not None and args.scheduler:
        raise CampaignError("--workers", ["--workers: the workers of --scheduler are the cluster's own"])
    campaign = load_campaign(args.file)
    with signals.handled():
        outcome = run_campaign(
            campaign,
            out_root=args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            retry_failed=args.retry_failed,
        )
    print(f"\ncampaign {campaign.name}: {outcome.folder}")
    print(format_markdown_table(outcome.summary) if outcome.summary else "(no finished runs)")
    by_id = {r.run_id: r for r in outcome.runs}
    bad = [r for r in outcome.rows if r["status"] != "ok"]
    for row in bad[:20]:
        print(f"{row['status']:>12s} {row['run_id']} {row['mode']}: {row['error']}")
        print(f"{'':>12s} reproduce: {reproduce_command(outcome.folder, by_id[row['run_id']], row['mode'])}")
    if len(bad) > 20:
        print(f"... and {len(bad) - 20} more in {outcome.folder / SUMMARY}")
    if outcome.runs:
        first = outcome.runs[0]
        command = reproduce_command(outcome.folder, first, campaign.mode_arg)
        print(f"\nreproduce a run alone: {command} (run {first.run_id}; any run: its runs/<run_id>/scenario.toml)")
    print(f"summary: {outcome.folder / SUMMARY}\nresults: {outcome.folder / 'results'}", file=sys.stdout)
    return 0 if outcome.all_ok else EXIT_RUNS_FAILED
