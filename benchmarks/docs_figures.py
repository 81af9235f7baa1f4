"""The committed pictures and the README's table, made by one command from one run of the default study.

``python -m benchmarks.docs_figures`` runs ``orbit-cosim run`` (the shipped ``vleo-250km``, both modes) into a
temporary folder, or takes an existing run folder (``--run DIR``), and writes:

* ``docs/report-tracking.png``: the run's tracking figure (``orbit-cosim report RUN --dpi 60``). Its titles,
  with the mean and max error after the approach of each mode, are in the PNG's ``Description`` text chunk
  (:func:`cosim.outputs.figures.draw`);
* ``docs/tab-learning.png``: the recording's learning tab (``orbit-cosim render --tab learning``);
* ``docs/figures.json``: what made them (the run folder's name, scenario, seed, the command), each picture's
  SHA-256, the tracking figure's titles and the run's table as ``orbit-cosim run`` prints it (Markdown);
* the README's table of the default study, between its ``default-study-table`` markers.

``tests/test_docs_figures.py`` then checks, without a run, that the README's table is the recorded one, that
its error rows read the numbers written in the committed figure's title, and that the pictures are the ones
recorded (a picture replaced by hand, or a table edited by hand, fails it).

Run: ``python -m benchmarks.docs_figures [--run RUN_DIR] [--docs docs] [--readme README.md]`` (about 2 min).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORD = "figures.json"
TRACKING, LEARNING_TAB = "report-tracking.png", "tab-learning.png"
BEGIN, END = "<!-- default-study-table:begin -->", "<!-- default-study-table:end -->"
COMMAND = "python -m benchmarks.docs_figures"


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def png_description(path: Path) -> list[str]:
    """The titles :func:`cosim.outputs.figures.draw` wrote into a PNG's ``Description`` text chunk, one a line."""
    from PIL import Image

    with Image.open(path) as image:
        return str(image.text.get("Description", "")).split("\n")


def readme_table(text: str) -> list[str]:
    """The lines between the README's default-study-table markers."""
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    return [line for line in text[start:end].strip().splitlines() if line.strip()]


def replace_table(text: str, table: list[str]) -> str:
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    return text[:start] + "\n" + "\n".join(table) + "\n" + text[end:]


def _run_default_study(out: Path) -> Path:
    """``orbit-cosim run --out OUT`` as a user runs it; the run folder it wrote."""
    subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--out", str(out)], check=True)
    (folder,) = [p for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")]
    return folder


def make(run_dir: Path, docs: Path, readme: Path) -> dict:
    """Write the pictures, the record and the README's table from ``run_dir``; returns the record."""
    from cosim.cli import main as cli
    from cosim.outputs.metrics import format_markdown_table, metrics_from_json

    metrics_doc = json.loads((run_dir / "metrics.json").read_text())
    metrics = metrics_from_json(metrics_doc)
    with tempfile.TemporaryDirectory(prefix="docs-figures-") as tmp:
        if cli(["report", str(run_dir), "--out", tmp, "--dpi", "60"]) != 0:
            raise SystemExit("orbit-cosim report failed")
        shutil.copyfile(Path(tmp) / "tracking.png", docs / TRACKING)
    render = ["render", str(run_dir / "recording.rrd"), "--tab", "learning", "--width", "1200", "--height", "675"]
    if cli([*render, "--palette", "64", "--out", str(docs / LEARNING_TAB)]) != 0:
        raise SystemExit("orbit-cosim render failed (the headless viewer needs mesa-vulkan-drivers)")
    table = format_markdown_table(metrics).splitlines()
    info = metrics_doc.get("run", {})
    record = {
        "command": COMMAND,
        "run": run_dir.name,
        "scenario": info.get("scenario"),
        "seed": info.get("seed"),
        "pictures": {
            f"docs/{TRACKING}": {"sha256": sha256(docs / TRACKING), "titles": png_description(docs / TRACKING)},
            f"docs/{LEARNING_TAB}": {"sha256": sha256(docs / LEARNING_TAB)},
        },
        "table": table,
    }
    (docs / RECORD).write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    readme.write_text(replace_table(readme.read_text(encoding="utf-8"), table), encoding="utf-8")
    return record


def error_titles(titles: list[str]) -> dict[str, tuple[str, str]]:
    """mode -> (mean, max) as written in the tracking figure's titles ``MODE: RTN error ... (mean X m, max Y m)``."""
    out = {}
    for title in titles:
        found = re.match(r"(\S+): RTN error after the approach \(mean (\S+) m, max (\S+) m\)", title)
        if found:
            out[found.group(1)] = (found.group(2), found.group(3))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="an existing run folder of the default study (default: run it)")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs", help="where the pictures go (default docs/)")
    parser.add_argument("--readme", type=Path, default=ROOT / "README.md", help="the README whose table to write")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="docs-run-") as tmp:
        run_dir = args.run or _run_default_study(Path(tmp))
        record = make(run_dir, args.docs, args.readme)
    print(f"from {record['run']}: " + ", ".join(record["pictures"]) + f", {args.docs / RECORD}, {args.readme}")
    for mode, (mean, peak) in error_titles(record["pictures"][f"docs/{TRACKING}"]["titles"]).items():
        print(f"  {mode}: mean {mean} m, max {peak} m after the approach")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
