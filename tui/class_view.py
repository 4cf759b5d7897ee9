"""The class table and the class's study, as words: what the teacher's tab shows and
``hfdlab class report`` prints, from the class store's rows."""

from __future__ import annotations

import math

from hfdlab.saves.class_store import ClassStore, JobStatus, Row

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


def study_words(rows: list[Row], resamples: int = 1_999) -> str:
    """The class's answer to "quality or quantity?", or why there is none yet."""
    study = class_study(rows)
    trained = sum(r.status == "done" and not r.pooled for r in rows)
    if study is None:
        return (f"The class's study (quality against quantity) comes with {MIN_STUDY_SETS} "
                f"trained sets ({trained} so far).")  # fmt: skip
    verdict = study.verdict(resamples)
    if not all(math.isfinite(v) for v in (verdict.quality.estimate, verdict.quantity.estimate)):
        return (f"The class's {trained} sets do not vary enough in coverage and number to "
                "separate the two (a correlation is undefined).")  # fmt: skip
    return f"On the class's {trained} sets: {verdict.words}"


def scatter_points(rows: list[Row]) -> list[tuple[float, float, int]]:
    """(coverage, HfDAQL's early steps, demonstrations) of each trained set."""
    return [(float(r.coverage), r.summary["early"]["hfdaql"][0], r.demos) for r in rows
            if r.status == "done" and not r.pooled]  # fmt: skip
