"""The figures as files: `hfdlab figures` writes what the screen shows (SVG) and the
publication figures (PNG, PDF) of a saved session, refuses bad input in one line
without writing anything, and the numbers the figures show are core's."""

import html
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hfdlab.core import figures, stats
from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.core.params import Params
from hfdlab.saves.session import Session, save_session
from hfdlab.tui.cli import main

FIGURES = ("fig3-learning-curves", "fig4-t-statistics", "fig5-first-episodes")


@pytest.fixture(scope="module")
def trained(lab, tmp_path_factory):
    """A session file of 3 algorithms × 3 sessions × 12 episodes, and its results."""
    exp = Experiment(episodes=12, sessions=3, params=Params(max_steps=20_000))
    results = run_experiment(lab, exp)
    path = tmp_path_factory.mktemp("figures") / "small.hfd"
    save_session(path, Session.from_results(lab, results))
    return path, results


def figures_cli(capsys, *argv):
    code = main(["figures", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def svg_text(path: Path) -> str:
    """The text a Textual screenshot shows, spaces and entities decoded."""
    return html.unescape(re.sub(r"<[^>]+>", "", path.read_text())).replace("\xa0", " ")


def test_figures_writes_the_screens_svgs_and_publication_pngs_and_pdfs(capsys, trained,
                                                                       tmp_path):  # fmt: skip
    path, results = trained
    out = tmp_path / "figs"
    code, printed, err = figures_cli(capsys, path, "--out", out)
    assert code == 0, err
    for name in (*FIGURES, "summary"):
        assert (out / f"{name}.svg").stat().st_size > 1000
        assert (out / f"{name}.svg").read_text().lstrip().startswith("<svg")
    for name in FIGURES:
        with Image.open(out / f"{name}.png") as image:
            image.verify()
        with Image.open(out / f"{name}.png") as image:
            assert image.width > 1000 and image.height > 400
        pdf = (out / f"{name}.pdf").read_bytes()
        assert pdf.startswith(b"%PDF-") and pdf.rstrip().endswith(b"%%EOF")
    assert "Fig. 3" in svg_text(out / "fig3-learning-curves.svg")
    assert "HfDAQL" in svg_text(out / "summary.svg")
    # The summary as numbers, the same as core's.
    rows = (out / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("algorithm,label,first_steps")
    for line, row in zip(rows[1:], stats.summary(results), strict=True):
        cells = line.split(",")
        assert cells[0] == row.algorithm and float(cells[2]) == row.first_steps
    assert f"wrote {len(list(out.iterdir()))} files to {out}" in " ".join(printed.split())
    assert not list(tmp_path.glob(".hfdlab-figures-*")), "no scratch folder left behind"


def test_without_matplotlib_it_writes_the_svgs_and_says_how_to_get_the_rest(
    capsys, trained, tmp_path, monkeypatch
):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if the extra were missing
    out = tmp_path / "figs"
    code, printed, err = figures_cli(capsys, trained[0], "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{n}.svg" for n in (*FIGURES, "summary")] + ["summary.csv"])  # fmt: skip
    hints = [line for line in printed.splitlines() if "need matplotlib" in line]
    assert len(hints) == 1, printed
    (hint,) = hints
    assert "pip install 'hfdlab[figures]'" in hint


def test_writing_into_a_folder_replaces_its_figures_and_keeps_the_rest(
    capsys, trained, tmp_path, monkeypatch
):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # the SVGs are enough here
    out = tmp_path / "figs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "fig3-learning-curves.svg").write_text("old")
    code, _, err = figures_cli(capsys, trained[0], "--out", out, "--size", "80x24")
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "fig3-learning-curves.svg").read_text() != "old"
    assert not list(out.glob(".hfdlab-figures-*"))


@pytest.mark.parametrize("case", ["not a session", "no results", "out is a file",
                                  "no parent", "cannot write", "bad session", "bad size"])
def test_bad_input_is_one_line_exit_2_and_nothing_is_written(capsys, trained, tmp_path, lab,
                                                             case):  # fmt: skip
    source, out = trained[0], tmp_path / "figs"
    extra: list = []
    if case == "not a session":
        source = tmp_path / "notes.hfd"
        source.write_text("hello")
    elif case == "no results":
        source = tmp_path / "lab.hfd"
        save_session(source, Session(lab, Experiment()))
    elif case == "out is a file":
        out.write_text("keep me")
    elif case == "no parent":
        out = tmp_path / "missing" / "figs"
    elif case == "cannot write":
        out = Path("/proc/hfdlab-figures")
    elif case == "bad session":
        extra = ["--session", "4"]
    elif case == "bad size":
        extra = ["--size", "wide"]
    before = sorted(p.name for p in tmp_path.iterdir())
    code, printed, err = figures_cli(capsys, source, "--out", out, *extra)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "nothing written"
    if case == "out is a file":
        assert out.read_text() == "keep me"


def test_a_drawing_that_fails_leaves_the_folder_as_it_was(trained, tmp_path, monkeypatch):
    from hfdlab.saves import figures as saves_figures

    def broken(*args, **kwargs):
        raise RuntimeError("a bug while drawing")

    monkeypatch.setattr(saves_figures, "publication_figures", broken)
    out = tmp_path / "figs"
    out.mkdir()
    (out / "fig3-learning-curves.svg").write_text("old")
    with pytest.raises(RuntimeError):
        main(["figures", str(trained[0]), "--out", str(out)])
    assert [p.name for p in out.iterdir()] == ["fig3-learning-curves.svg"]
    assert (out / "fig3-learning-curves.svg").read_text() == "old"


# -- the numbers behind the figures ----------------------------------------------------------


def test_the_counts_under_figure_4_are_those_of_the_t_curves(trained):
    results = trained[1]
    curves = stats.t_curves(results)  # the paired t, Figure 4's default
    crit, df = stats.critical_line(results)
    assert df == results.experiment.runs - 1
    sentence = figures.exceedance_sentence(curves, crit, results.experiment.episodes)
    for name, t in curves.items():
        above = int(sum(1 for v in t[: figures.EARLY] if v > crit))
        assert f"{above} of" in sentence and f"({figures.SHORT[name]})" in sentence
    first = next(iter(curves))
    # The first episodes (figures.EARLY, the one window of every output) of the 12.
    assert sentence.startswith(
        f"t > t* in {int((curves[first][: figures.EARLY] > crit).sum())} of the first "
        f"{figures.EARLY} episodes ({figures.SHORT[first]})"
    )


def test_the_moving_mean_looks_back_only_and_keeps_the_length():
    y = np.array([1.0, 3.0, 5.0, 7.0, 100.0])
    smooth = figures.moving_mean(y, 3)
    np.testing.assert_allclose(smooth, [1.0, 2.0, 3.0, 5.0, 112 / 3])
    np.testing.assert_array_equal(figures.moving_mean(y, 1), y)


def test_visits_count_every_action_and_buckets_double(trained, lab):
    results = trained[1]
    path = results.paths[(0, 0)]
    counts = figures.visits(lab, path)
    assert counts.sum() == len(path) - 1 == results.field("steps")[0, 0, 0]
    buckets = figures.visit_buckets(np.array([0, 1, 2, 3, 4, 7, 8, 15, 16, 1000]))
    assert buckets.tolist() == [-1, 0, 1, 1, 2, 2, 3, 3, 4, 4]
