"""Regenerate the figures under docs/figures/: the paper's protocol (3 algorithms × 10
sessions × 500 episodes, seed 0, the scripted teacher's demonstrations) trained on the
fast engine, then Figures 3, 4 and 5 as the terminal shows them at 120 × 40 (Textual's
SVG, turned into PNG by rsvg-convert, Debian's librsvg2-bin) and as publication
figures (matplotlib, the `figures` extra).

    .venv/bin/python docs/make_figures.py [--out docs/figures]

It is what `hfdlab train --save s.hfd && hfdlab figures s.hfd --out DIR` writes, plus
the PNG renderings of the SVGs.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.saves.figures import publication_figures
from hfdlab.saves.session import Session
from hfdlab.sim.lab import Lab
from hfdlab.tui.screen_figures import screen_figures

TERMINAL = ("fig3-learning-curves", "fig4-t-statistics", "fig5-first-episodes")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).parent / "figures"))
    args = parser.parse_args()
    converter = shutil.which("rsvg-convert")
    if converter is None:
        print("rsvg-convert is missing: apt-get install librsvg2-bin", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lab = Lab.load()
    results = run_experiment(lab, Experiment())
    for name, svg in screen_figures(lab, results, (120, 40)).items():
        stem = name.removesuffix(".svg")
        if stem not in TERMINAL:
            continue
        with tempfile.TemporaryDirectory() as scratch:
            source = Path(scratch) / name
            source.write_text(svg)
            target = out / f"{stem}-terminal.png"
            subprocess.run([converter, "-o", str(target), str(source)], check=True)
            print(target)
    files, notes = publication_figures(Session.from_results(lab, results))
    for name, data in files.items():
        if name.endswith(".png"):
            (out / name).write_bytes(data)
            print(out / name)
    for note in notes:
        print(note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
