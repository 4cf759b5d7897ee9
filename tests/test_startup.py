"""Headless commands start without the terminal UI: `hfdlab train`, `sweep` and their
reports import no UI library (Textual, textual-plotext, and plotext unless a figure
is drawn), which would cost every run its import time; `train`'s summary imports no
scipy.stats (half a second or more)."""

import json
import os
import subprocess
import sys

import pytest

PROBE = """
import json, sys
from hfdlab.tui.cli import main
code = main(sys.argv[1:])
ui = sorted({m.split(".")[0] for m in sys.modules} & {"textual", "textual_plotext", "plotext"})
print(json.dumps({"code": code, "ui": ui, "scipy.stats": "scipy.stats" in sys.modules}))
"""


def imported(*argv: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True,
                         text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_trains_summary_imports_no_scipy_stats():
    probe = imported("train", "--episodes", "3", "--sessions", "2", "--quiet", "--no-plots")
    assert probe["code"] == 0
    assert not probe["scipy.stats"], "hfdlab train --quiet --no-plots imported scipy.stats"


@pytest.mark.parametrize("argv", [
    ["train", "--episodes", "3", "--sessions", "2", "--max-steps", "2000", "--quiet",
     "--no-plots"],
    ["train", "--episodes", "3", "--sessions", "2", "--max-steps", "2000"],
])  # fmt: skip
def test_train_imports_no_ui_library(argv):
    probe = imported(*argv)
    assert probe["code"] == 0
    ui = set(probe["ui"]) - ({"plotext"} if "--no-plots" not in argv else set())
    assert not ui, f"hfdlab {' '.join(argv)} imported {sorted(ui)}"


def test_a_sweep_and_its_report_import_no_ui_library(tmp_path):
    store = str(tmp_path / "s")
    probe = imported("sweep", "--grid", "tau=0.25,0.5", "--episodes", "3", "--sessions", "2",
                     "--algorithms", "hfdaql", "--store", store, "--quiet", "--no-plots",
                     "--workers", "1")  # fmt: skip
    assert (probe["code"], probe["ui"]) == (0, [])
    report = imported("sweep", "--report", store, "--no-plots")
    assert (report["code"], report["ui"]) == (0, [])


LIGHT = {
    # module: the heavy libraries it may import (each costs a start its import time)
    "hfdlab.core.limits": set(),  # read by every loader before any library
    "hfdlab.core.params": set(),  # the parameters and open choices, read by the CLI
    "hfdlab.sim.files": set(),  # the file rules, used before anything is parsed
    "hfdlab.sim.kernel_cache": set(),  # run at every start of the fast engine
    "hfdlab.sim.vocabulary": set(),  # the lab's words, read by engines, renderers and the CLI
    "hfdlab.core.warm": set(),  # make run checks it before opening the app
    "hfdlab.core.sweep": set(),  # a sweep is checked before numba is loaded
    "hfdlab.tui.cli": {"numpy", "rich"},  # the parsers: --help and bad flags answer at once
}
HEAVY = {"numpy", "numba", "scipy", "textual", "textual_plotext", "plotext", "pyarrow",
         "pymunk", "distributed", "dask", "gymnasium", "minari", "rich", "h5py"}


@pytest.mark.parametrize("module", sorted(LIGHT))
def test_the_modules_that_must_stay_light_import_no_heavy_library(module):
    probe = (f"import json, sys; import {module}; "
             "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    heavy = set(json.loads(out.stdout)) & HEAVY - LIGHT[module]
    assert not heavy, f"importing {module} imports {sorted(heavy)}"


COMPILED = """
import importlib._bootstrap_external as external, json, sys
from_source = []
to_code = external.SourceLoader.source_to_code
def counted(self, data, path, *, _optimize=-1):
    if "hfdlab" in getattr(self, "name", ""):
        from_source.append(self.name)
    return to_code(self, data, path, _optimize=_optimize)
external.SourceLoader.source_to_code = counted
import hfdlab.tui.cli, hfdlab.tui.train_view, hfdlab.core.stats, hfdlab.core.reproduce
print(json.dumps(from_source))
"""


def test_after_the_warm_up_no_module_of_hfdlab_is_compiled_at_start(tmp_path):
    # Where bytecode is not written (PYTHONDONTWRITEBYTECODE, as in many containers) an
    # editable install has none, and every start compiled hfdlab's modules afresh.
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "PYTHONPYCACHEPREFIX": str(tmp_path)}
    warm = subprocess.run([sys.executable, "-m", "hfdlab.core.warm"], env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert warm.returncode == 0, warm.stderr
    out = subprocess.run([sys.executable, "-c", COMPILED], env=env, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [], "compiled at start, with no .pyc after the warm-up"
