"""The docs' examples run as written, wherever they are (the README or a page under
docs/): the Gymnasium and Minari section's commands and both of its Python programs."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from hfdlab.tui.cli import main

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def blocks(section: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block in the section titled `section` (a page's
    `# ` title or a `## ` section), on whichever page holds it."""
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        found = re.search(rf"^(#{{1,2}}) {re.escape(section)}\n", text, flags=re.M)
        if found is None:
            continue
        level = len(found.group(1))
        end = re.search(rf"^#{{1,{level}}} ", text[found.end():], flags=re.M)
        body = text[found.start():found.end() + end.start() if end else None]
        return re.findall(r"```(\w+)\n(.*?)```", body, flags=re.S)
    raise AssertionError(f"no page has a section {section!r}")


def test_the_gymnasium_and_minari_examples_run(tmp_path, monkeypatch, capsys):
    found = blocks("Gymnasium and Minari")
    assert [lang for lang, _ in found] == ["python", "sh", "python"]
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    env = dict(os.environ)

    (_, agent), (_, commands), (_, reader) = found
    out = subprocess.run([sys.executable, "-c", agent], capture_output=True, text=True,
                         timeout=600, env=env, cwd=tmp_path, check=True).stdout  # fmt: skip
    lines = out.splitlines()
    assert len(lines) == 10 and all(re.fullmatch(r"episode \d+: [\d,]+ steps, (goal|truncated)",
                                                 line) for line in lines)  # fmt: skip
    assert "goal" in out

    for line in commands.strip().splitlines():
        argv = shlex.split(line)
        assert argv[0] == "hfdlab"
        assert main(argv[1:]) == 0, capsys.readouterr().err
    capsys.readouterr()

    out = subprocess.run([sys.executable, "-c", reader], capture_output=True, text=True,
                         timeout=600, env=env, cwd=tmp_path, check=True).stdout  # fmt: skip
    lines = out.splitlines()
    assert lines[0].startswith("hfdlab/FEILab-v0 5 episodes,")
    assert len(lines) == 6 and all("goal: True" in line for line in lines[1:])
