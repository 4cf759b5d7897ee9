"""The paper's figures as plotext text, for the command line."""

from __future__ import annotations

import os

import numpy as np
import plotext as plt

from hfdlab.core import stats
from hfdlab.core.experiment import ALGORITHMS, Results

COLORS = {"q": "red", "haql": "orange", "hfdaql": "green"}


def _start(title: str, width: int, height: int) -> None:
    plt.clear_figure()
    plt.plotsize(width, height)
    plt.title(title)
    if os.environ.get("NO_COLOR"):
        plt.theme("clear")


def learning_curves(results: Results, width: int = 100, height: int = 22) -> str:
    """Figure 3: mean steps per episode over sessions, log y."""
    _start("Figure 3 - mean steps per episode (log scale)", width, height)
    curves = stats.mean_curve(results)
    x = np.arange(1, curves.shape[1] + 1)
    for a, name in enumerate(results.experiment.algorithms):
        plt.plot(x.tolist(), np.maximum(curves[a], 1).tolist(), label=ALGORITHMS[name],
                 color=COLORS[name])  # fmt: skip
    plt.yscale("log")
    plt.xlabel("episode")
    return plt.build()


def t_statistics(results: Results, width: int = 100, height: int = 18) -> str | None:
    """Figure 4: per-episode t of each algorithm against HfDAQL and the 5% line."""
    curves = stats.t_curves(results)
    if not curves:
        return None
    crit = stats.critical_t(results.experiment.sessions)
    _start(f"Figure 4 - Student's t against HfDAQL (5% critical value {crit:.2f})", width,
           height)  # fmt: skip
    x = np.arange(1, results.experiment.episodes + 1).tolist()
    for name, t in curves.items():
        plt.plot(x, np.nan_to_num(t, nan=0.0).tolist(), label=f"{ALGORITHMS[name]} vs HfDAQL",
                 color=COLORS[name])  # fmt: skip
    plt.hline(crit, "blue")
    plt.xlabel("episode")
    return plt.build()
