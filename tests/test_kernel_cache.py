"""The compiled code is cached under a name of the sources it was built from, so a
changed kernel (or a constant it reads from another file) is never run stale."""

import os
import re
import subprocess
import sys
from pathlib import Path

from hfdlab.sim import kernel_cache

ROOT = Path(kernel_cache.__file__).resolve().parent.parent


def test_every_file_that_compiles_code_names_the_cache():
    sources = set(kernel_cache.kernel_sources())
    for path in [*ROOT.joinpath("sim").rglob("*.py"), *ROOT.joinpath("core").glob("*.py")]:
        if re.search(r"\bnjit\b|\bhot_loop\b", path.read_text()):
            assert path in sources, path
    assert ROOT / "core" / "params.py" in sources  # read by the heuristics' kernel
    assert ROOT / "core" / "stats.py" not in sources  # a change there compiles nothing


def test_the_engine_compiles_into_the_folder_of_its_sources(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    shown = subprocess.run(
        [sys.executable, "-c", "import os; from hfdlab.sim import engine; "
         "print(os.environ['NUMBA_CACHE_DIR'])"],
        capture_output=True, text=True, env=env, timeout=300, check=True).stdout.strip()
    assert Path(shown) == kernel_cache.cache_dir()
    assert Path(shown).name == f"numba-{kernel_cache.sources_hash()}"
    env["NUMBA_CACHE_DIR"] = str(tmp_path)  # the user's choice wins
    shown = subprocess.run(
        [sys.executable, "-c", "import os; from hfdlab.sim import engine; "
         "print(os.environ['NUMBA_CACHE_DIR'])"],
        capture_output=True, text=True, env=env, timeout=300, check=True).stdout.strip()
    assert shown == str(tmp_path)
