"""``orbit-cosim campaign``: the command's arguments and its entry point (kept light: Dask loads on use)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    campaign = sub.add_parser("campaign", help="run a campaign file (grids, dispersions, seeds) on a Dask cluster")
    campaign.add_argument("file", type=Path, help="campaign TOML file or shipped campaign name")
    campaign.add_argument("--workers", type=int, default=None, help="local Dask workers (default: the cores)")
    campaign.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing scheduler, tcp://...")
    campaign.add_argument("--out", type=Path, default=Path("recordings/campaigns"), help="campaign folder root")
    campaign.add_argument("--retry-failed", action="store_true", help="rerun only the runs that failed")


def run(args: argparse.Namespace) -> int:
    raise NotImplementedError("campaigns are not implemented yet")
