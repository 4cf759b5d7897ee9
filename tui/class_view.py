"""The class table and the class's study, as words: what the teacher's tab shows and
``hfdlab class report`` prints, from the class store's rows."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hfdlab.core.stats import Interval
from hfdlab.saves.class_store import ClassStore, JobStatus, Row, Scripted
from hfdlab.saves.class_training import scripted_study

HEADERS = ("student", "demos", "actions", "coverage", "HfDAQL early steps", "HAQL early",
           "Q early", "HAQL ÷ HfDAQL", "rank", "status")  # fmt: skip
MIN_STUDY_SETS = 4  # trained sets before the class's partial correlations mean anything


def ranks(rows: list[Row]) -> dict[int, int]:
    """Each trained student's rank: 1 for the fewest early steps of HfDAQL (ties share
    the better rank)."""
    trained = sorted((r.summary["early"]["hfdaql"][0], r.student) for r in rows
                     if r.status == "done" and not r.pooled)  # fmt: skip
    out, previous, rank = {}, None, 0
    for n, (steps, student) in enumerate(trained, 1):
        if steps != previous:
            rank, previous = n, steps
        out[student] = rank
    return out


def _interval(values: list[float], spec: str = ",.0f") -> str:
    estimate, low, high = values
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{estimate:{spec}}"
    return f"{estimate:{spec}} [{low:{spec}}, {high:{spec}}]"


def status(row: Row, store: ClassStore | None = None) -> str:
    if row.status == JobStatus.QUEUED and store is not None and row.job is not None:
        ahead = store.queue_position(row.job)
        return "queued" + (f" ({ahead} ahead)" if ahead else " (next)")
    if row.status == JobStatus.RUNNING:
        return f"training {row.progress:.0%}"
    if row.status == JobStatus.FAILED:
        return "failed: " + (row.error or "")[:60]
    return row.status


def cells(row: Row, rank: int | None, store: ClassStore | None = None,
          name: str | None = None) -> list[str]:  # fmt: skip
    """The row's cells under HEADERS (`name` instead of the student's own)."""
    s = row.summary
    done = s is not None
    return [
        row.name if name is None else name,
        str(row.demos) if row.submission else "",
        f"{row.actions:,}" if row.submission else "",
        f"{row.coverage:.1%}" if row.coverage is not None else "",
        _interval(s["early"]["hfdaql"]) if done else "",
        _interval(s["early"]["haql"]) if done else "",
        _interval(s["early"]["q"]) if done else "",
        "×" + _interval(s["ratio"]["haql"], ".2f") if done else "",
        str(rank) if rank else "",
        status(row, store),
    ]


def class_study(rows: list[Row]):
    """The demonstration study on the class's own sets (core.study.Study): HfDAQL's
    early steps per session against each set's coverage and number of demonstrations;
    None with fewer than MIN_STUDY_SETS trained sets."""
    from hfdlab.core.study import Study, StudyRow

    trained = [r for r in rows if r.status == "done" and not r.pooled]
    if len(trained) < MIN_STUDY_SETS:
        return None
    lengths = {len(r.summary["sessions"]) for r in trained}
    if len(lengths) != 1:  # sets trained under different protocols: not one study
        return None
    study_rows = [StudyRow(r.demos, r.student, s, float(r.coverage), float(v))
                  for r in trained for s, v in enumerate(r.summary["sessions"])]  # fmt: skip
    return Study(study_rows, trained[0].summary["episodes"], lengths.pop(), 1)


@dataclass(frozen=True)
class StudyFigures:
    """One side of the study: the class's sets or the scripted teacher's. The three
    intervals are None when there is no figure at all, their bounds NaN when there is
    an estimate without an interval; `note` then says why, in words."""

    who: str  # "the class" or "the scripted teacher"
    over: str  # what the figures are over, e.g. "12 students' sets, 10 sessions each"
    sets: int
    quality: Interval | None = None  # partial ρ of early steps with coverage | count
    quantity: Interval | None = None  # partial ρ of early steps with count | coverage
    difference: Interval | None = None  # |quality| − |quantity|
    outcome: str | None = None  # core.study.Verdict's, when the intervals exist
    note: str = ""

    @property
    def has_interval(self) -> bool:
        return self.quality is not None and all(
            math.isfinite(v) for i in (self.quality, self.quantity, self.difference)
            for v in (i.low, i.high))  # fmt: skip


def _figures(who: str, over: str, sets: int, verdict, study=None) -> StudyFigures:
    """The figures of a core.study.Verdict (of `study`), with a note when some cannot be
    had."""
    if not all(math.isfinite(i.estimate) for i in (verdict.quality, verdict.quantity)):
        return StudyFigures(who, over, sets, note="the sets do not vary enough in coverage "
                            "and number of demonstrations to separate the two (a "
                            "correlation is undefined)")  # fmt: skip
    figures = StudyFigures(who, over, sets, verdict.quality, verdict.quantity,
                           verdict.difference, verdict.outcome)  # fmt: skip
    if figures.has_interval:
        return figures
    share = "some" if study is None else f"{max(study.undefined_share(), 0.01):.0%}"
    why = (f"no interval yet: about {share} of the bootstrap's draws of these {sets} sets rank "
           "coverage and count alike (or one does not vary), and no partial correlation "
           "exists there; more sets give one, sooner if sets of one size differ in coverage")
    return replace(figures, outcome=None, note=why)


def class_figures(rows: list[Row], resamples: int = 1_999) -> StudyFigures:
    """The study on the class's own sets: its figures, or why there are none (yet)."""
    trained = sum(r.status == "done" and not r.pooled for r in rows)
    handed = sum(r.submission is not None and not r.pooled for r in rows)
    study = class_study(rows)
    sessions = study.sessions if study is not None else 0
    over = (f"{trained} student{'s' * (trained != 1)}' sets"
            + (f", {sessions} sessions each" if sessions else ""))  # fmt: skip
    if study is None:
        so_far = f"{trained} trained" + (f", {handed} handed in" if handed != trained else "")
        why = (f"needs ≥ {MIN_STUDY_SETS} trained sets; {so_far}"
               if trained < MIN_STUDY_SETS else "the sets were trained under different "
               "protocols")  # fmt: skip
        return StudyFigures("the class", over, trained, note=why)
    return _figures("the class", over, trained, study.verdict(resamples), study)


def scripted_figures(scripted: Scripted | None) -> StudyFigures:
    """The scripted teacher's study as the store keeps it, or where it is."""
    from hfdlab.core.study import Verdict

    who, over = "the scripted teacher", "the scripted teacher's sets"
    if scripted is None:
        return StudyFigures(who, over, 0, note="not computed yet (the class's server "
                            "computes it in its training pool)")  # fmt: skip
    if scripted.status != "done":
        return StudyFigures(who, over, 0, note={
            "queued": "waiting for a worker of the class's training pool",
            "running": "being computed in the class's training pool",
        }.get(scripted.status, f"could not be computed: {scripted.error or 'see workers.log'}"))
    s = scripted.study
    low, high = s["counts"]
    over = (f"{s['sets']} scripted sets ({low}–{high} demonstrations, {s['per_count']} of "
            f"each), {s['sessions']} sessions each")  # fmt: skip
    verdict = Verdict(*(Interval(*s[k]) for k in ("quality", "quantity", "difference")),
                      s["outcome"])  # fmt: skip
    return _figures(who, over, s["sets"], verdict, scripted_study(s))


OUTCOMES = {"quality": "quality matters more", "quantity": "quantity matters more",
            "undecided": "cannot tell which matters more"}  # fmt: skip


def _rho(interval: Interval) -> str:
    return interval.format("+.2f") if math.isfinite(interval.low) else f"{interval.estimate:+.2f}"


def figure_cells(f: StudyFigures) -> list[str]:
    """`f` under STUDY_HEADERS."""
    if f.quality is None:
        return [f.who, f.over, "", "", "", "", f.note]
    return [f.who, f.over, _rho(f.quality), _rho(f.quantity), _rho(f.difference),
            OUTCOMES[f.outcome] if f.outcome else "", f.note]  # fmt: skip


STUDY_HEADERS = ("", "over", "quality ρ (coverage | count)", "quantity ρ (count | coverage)",
                 "|quality| − |quantity|", "verdict", "note")  # fmt: skip
STUDY_TITLE = ("Quality against quantity: partial Spearman ρ of HfDAQL's early steps with "
               "the coverage given the count, and with the count given the coverage; 95 % "
               "cluster-bootstrap intervals over the sets (as `hfdlab study`)")


def figure_line(f: StudyFigures) -> str:
    """One side of the study on one line, e.g. "the class, over 12 students' sets, 10
    sessions each: quality ρ −0.52 [−0.80, −0.10] · quantity ρ +0.10 [−0.30, +0.40] ·
    quality matters more"."""
    head = f"{f.who}, over {f.over}"
    if f.quality is None:
        return f"{head}: {f.note}"
    line = f"{head}: quality ρ {_rho(f.quality)} · quantity ρ {_rho(f.quantity)}"
    if f.outcome:
        line += f" · {OUTCOMES[f.outcome]}"
    return line + (f" ({f.note})" if f.note else "")


def study_words(rows: list[Row], scripted: Scripted | None = None,
                resamples: int = 1_999) -> str:  # fmt: skip
    """The study on the class's sets beside the scripted teacher's, as lines of words."""
    sides = (class_figures(rows, resamples), scripted_figures(scripted))
    return "\n".join([STUDY_TITLE + ":", *("  " + figure_line(f) for f in sides)])


def scripted_points(scripted: Scripted | None) -> list[tuple[float, float]]:
    """(coverage, mean early steps over its sessions) of each scripted set."""
    if scripted is None or scripted.study is None:
        return []
    return [(s.coverage, s.early_steps) for s in scripted_study(scripted.study).by_set()]


def scatter_points(rows: list[Row]) -> list[tuple[float, float, int]]:
    """(coverage, HfDAQL's early steps, demonstrations) of each trained set."""
    return [(float(r.coverage), r.summary["early"]["hfdaql"][0], r.demos) for r in rows
            if r.status == "done" and not r.pooled]  # fmt: skip
