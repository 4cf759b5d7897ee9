"""The README's examples run as written: the Gymnasium and Minari section's commands
and both of its Python programs."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

from hfdlab.tui.cli import main

README = Path(__file__).resolve().parent.parent / "README.md"


def blocks(section: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block in one `## ` section of the README."""
    text = README.read_text(encoding="utf-8")
    start = text.index(f"## {section}\n")
    end = text.find("\n## ", start + 1)
    body = text[start:end if end > 0 else None]
    return re.findall(r"```(\w+)\n(.*?)```", body, flags=re.S)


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
