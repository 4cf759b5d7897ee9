"""An installed hfdlab (not only the editable one) holds every package and data file."""

import tomllib
from fnmatch import fnmatch
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _rooms() -> dict[str, Path]:
    return {name: ROOT / folder for name, folder in _setuptools()["package-dir"].items()}


def test_every_package_folder_is_listed():
    listed = set(_setuptools()["packages"])
    for name, folder in _rooms().items():
        for init in folder.rglob("__init__.py"):
            parts = init.parent.relative_to(folder).parts
            assert ".".join((name, *parts)) in listed, f"{init.parent} is not packaged"


def test_every_data_file_is_package_data():
    data = _setuptools().get("package-data", {})
    for name, folder in _rooms().items():
        for path in folder.rglob("*"):
            if path.is_dir() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
                continue
            # The package that holds it (a data folder is a package of its own), and its
            # globs, relative to that package's folder.
            parts = path.relative_to(folder).parts
            shipped = False
            for cut in range(len(parts)):
                package = ".".join((name, *parts[:cut]))
                rel = "/".join(parts[cut:])
                shipped = shipped or any(fnmatch(rel, g) for g in data.get(package, []))
            assert shipped, f"{path} is not shipped"


def test_the_textual_internals_that_the_leak_fixes_rely_on_are_there():
    """tui/textual_leaks.py drops watchers Textual stores under `__watchers` and replaces
    the `lru_cache` on StylesCache.get_inner_outer; on a Textual that moved them the fixes
    would silently do nothing and memory would grow again (pyproject pins Textual 8)."""
    from importlib.metadata import version

    import textual.reactive
    from textual._styles_cache import StylesCache

    from hfdlab.tui import textual_leaks

    assert version("textual").split(".")[0] == "8", (
        f"textual {version('textual')}: tui/textual_leaks.py patches Textual 8's internals; "
        "check them (and benchmarks/library_leaks.py) before moving the pin")
    method = StylesCache.__dict__["get_inner_outer"]  # Textual's lru_cache, or ours over it
    assert hasattr(method, "__wrapped__") or textual_leaks._unpinned
    source = Path(textual.reactive.__file__).read_text()
    assert textual_leaks.WATCHERS in source, "textual.reactive no longer keeps __watchers"
