"""``hfdlab reproduce``: the paper's protocol over many demonstration sets, every claim
of the paper beside our measurement with its 95 % confidence interval and a verdict
under both readings of "initialise Q(s, a) arbitrarily" (Q₀ = 0, the default, and
Q₀ = −10), the measured effect of each open choice, the greedy evaluation, where the
late deficit comes from, how the default demonstration set ranks, the headline claims
for a second seed, and where we differ from the paper and why.

The demonstration set is the unit that varies: every interval is a two-stage
percentile bootstrap (sets, then sessions within each drawn set; see :mod:`.stats`)
and every per-episode test runs on the set means, unless a row says otherwise. This
module returns numbers; the words and the Markdown are the CLI's
(``hfdlab.tui.commands.reproduce``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import SplitMix64, derive_seed

from . import stats
from .demo_sets import DemoSet, make_set, stream_coverages
from .demonstrations import goal_distances, teacher_policy
from .experiment import STREAM_STARTS, Progress, Results, run_experiment
from .heuristics import covered_cells
from .params import ALGORITHMS, OPEN_CHOICES, PAPER_SETS, Experiment, Params
from .policy import reward_reach
from .study import demonstration_study

CHOICE_SETS = 5  # of them, the sets on which each open choice is measured
STREAM_SETS = 200  # teacher sets measured, none skipped, for the coverage claim
STUDY_SETS = 20  # sets per number of demonstrations in the study
SECOND_SEED_SETS = 10  # sets of the second seed's headline claims
# Q₀: the default, and about −1/(1 − γ) (no action looks better untried)
READINGS = OPEN_CHOICES["q0"]
CHECKPOINTS = (1, 10, 100, 500)  # the greedy evaluation, after this many episodes
PAPER_SECONDS = {"q": 3.5 * 3600, "haql": 33 * 60, "hfdaql": 5 * 60}
PAPER_TIMES = {"q": "3.5 h", "haql": "33 min", "hfdaql": "< 5 min"}
# The paper's two ratios of first-episode times: 3.5 h ÷ 33 min, and 33 min ÷ (< 5 min).
PAPER_RATIOS = {("q", "haql"): PAPER_SECONDS["q"] / PAPER_SECONDS["haql"],
                ("haql", "hfdaql"): PAPER_SECONDS["haql"] / PAPER_SECONDS["hfdaql"]}
VERDICTS = ("reproduced", "partly", "not reproduced", "by construction")


@dataclass(frozen=True)
class Reading:
    """One claim measured under one Q₀."""

    ours: str  # our measurement in words, intervals in brackets
    verdict: str  # one of VERDICTS
    numbers: dict[str, Any] = field(default_factory=dict)  # what the words say


@dataclass(frozen=True)
class Claim:
    """One claim of the paper beside our measurement under each reading of Q₀."""

    claim: str  # the paper's words
    paper: str  # what the paper reports
    readings: dict[float, Reading]  # by Q₀
    rule: str = ""  # how the verdict is decided
    how: str = ""  # how we measured it

    @property
    def depends(self) -> bool:
        """Whether the verdict depends on the reading of Q₀."""
        return len({r.verdict for r in self.readings.values()}) > 1


@dataclass(frozen=True)
class Choice:
    """One open choice: its default, the paper's words, and the measured effect."""

    choice: str
    default: str
    paper: str
    alternatives: str
    effect: str


@dataclass(frozen=True)
class TimeConversion:
    """Robot time from steps: the one seconds-per-action every time claim is judged by."""

    seconds_per_action: float  # fitted to the paper's two exact times (see _conversion)
    ideal: float  # our own robot's seconds per action (0.3 m/s, 45°/s), first episodes
    implied: dict[str, float]  # per algorithm: the s/action that would match the paper
    median_steps: dict[str, stats.Interval]  # episode 1, per algorithm
    ratios: dict[tuple[str, str], stats.Interval]  # of the median first-episode steps


@dataclass(frozen=True)
class Deficit:
    """The late episodes split by whether the start cell is covered by H."""

    q0: float
    late: int  # episodes counted, the last ones
    uncovered_share: float  # of the late episodes' starts, H = 0 in the start cell
    free_uncovered: float  # of the free cells, mean over the sets
    steps: dict[tuple[str, bool], float]  # (algorithm, covered): mean late steps
    mean: dict[str, float]  # per algorithm: mean late steps over every start
    ratio: dict[bool, stats.Interval]  # covered → HfDAQL ÷ HAQL from such starts
    overall: stats.Interval  # HfDAQL ÷ HAQL over all late episodes
    reach: int  # actions from the goal within which V can be > 0 (policy.reward_reach)


@dataclass(frozen=True)
class SetRank:
    """Where the default demonstration set (the first) ranks among the sets."""

    sets: int
    early: int  # rank by HAQL ÷ HfDAQL over the first episodes (1: best for HfDAQL)
    late: int  # by the same ratio over the last episodes
    early_ratio: float  # the default set's
    late_ratio: float
    early_range: tuple[float, float]  # the sets' least and most
    late_range: tuple[float, float]


@dataclass
class Report:
    experiment: Experiment
    sets: list[DemoSet]
    claims: list[Claim]
    choices: list[Choice]
    differences: list[tuple[str, str]]
    conversion: TimeConversion | None = None
    deficits: dict[float, Deficit] = field(default_factory=dict)
    greedy: dict[float, list[stats.GreedyRow]] = field(default_factory=dict)
    checkpoints: tuple[int, ...] = ()
    rank: SetRank | None = None
    second_seed: list[Claim] = field(default_factory=list)
    second_experiment: Experiment | None = None
    resampling: str = ""  # how the intervals and tests were had, in words
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    def claim(self, start: str) -> Claim:
        """The claim whose words begin with `start`."""
        return next(c for c in self.claims if c.claim.startswith(start))


def _verdict(reproduced: bool, partly: bool) -> str:
    return VERDICTS[0] if reproduced else VERDICTS[1] if partly else VERDICTS[2]


def _subset(results: Results, runs: np.ndarray, sets: list[DemoSet]) -> Results:
    """The runs of some demonstration sets, as a Results of their own."""
    exp = replace(results.experiment, demo_sets=len(sets))
    return Results(exp, results.records[:, runs], results.done[:, runs], {}, sets)


def _per_set(results: Results) -> list[Results]:
    exp = results.experiment
    return [_subset(results, np.arange(d * exp.sessions, (d + 1) * exp.sessions), [s])
            for d, s in enumerate(results.sets)]  # fmt: skip


# -- the claims, each measured under one reading ---------------------------------------------

# (claim, paper, rule, how, Reading): one claim under one Q₀; `_merge` joins the readings.
Measured = tuple[str, str, str, str, Reading]


def _fewer_steps(results: Results, other: str, test: str) -> Measured:
    r = stats.ratio(results, other, measure="all")
    counts = stats.significant_counts(results, test)[other]
    n = counts.episodes
    name = ALGORITHMS[other]
    ours = (f"{name} needs {r.format('.2f', '×')} HfDAQL's steps over {n} episodes; HfDAQL "
            f"needs significantly fewer in {counts.better_fdr} of {n} episodes "
            f"({counts.better} raw), more in {counts.worse_fdr} ({counts.worse} raw)")
    majority = counts.better_fdr > n / 2
    return (
        f"HfDAQL needs fewer steps to learn than {name} (Fig. 3)", "HfDAQL's curve lies below",
        "reproduced: the ratio's interval lies above 1, HfDAQL is significantly better (BH) "
        "in a majority of the episodes and significantly worse in none; partly: the interval "
        "lies above 1; else not reproduced",
        f"ratio of the mean steps per episode; per-episode {stats.TESTS[test]} over "
        f"{_over(counts)}, Benjamini-Hochberg over the {n} episodes",
        Reading(ours, _verdict(r.low > 1 and majority and counts.worse_fdr == 0, r.low > 1),
                {"ratio": r, "better_fdr": counts.better_fdr, "worse_fdr": counts.worse_fdr,
                 "better": counts.better, "worse": counts.worse, "episodes": n}),
    )  # fmt: skip


def _over(tested) -> str:
    return f"the {tested.unit}' means" if tested.unit == "sets" else f"the {tested.unit}"


def _striking_early(results: Results) -> Measured:
    parts, levels, numbers = [], [], {}
    early, late = stats.run_scores(results, "early"), stats.run_scores(results, "late")
    algs = results.experiment.algorithms
    k = min(stats.EARLY_EPISODES, results.experiment.episodes)
    late_n = min(stats.LATE_EPISODES, results.experiment.episodes)
    for other in (a for a in algs if a != "hfdaql"):
        x, y = algs.index(other), algs.index("hfdaql")

        def statistic(idx, x=x, y=y):
            r_early = early[x, idx].mean(axis=-1) / early[y, idx].mean(axis=-1)
            r_late = late[x, idx].mean(axis=-1) / late[y, idx].mean(axis=-1)
            return (r_early / r_late)[None]

        low, high = stats.bootstrap_interval(statistic, results.demo_set())
        everything = np.arange(results.experiment.runs)
        gain = stats.Interval(float(statistic(everything)[0]), float(low[0]), float(high[0]))
        r_early = stats.ratio(results, other, measure="early")
        r_late = stats.ratio(results, other, measure="late")
        parts.append(f"{ALGORITHMS[other]}: {r_early.format('.1f', '×')} in episodes "
                     f"1-{k}, {r_late.format('.2f', '×')} in the last "
                     f"{late_n}; early ÷ late {gain.format('.1f')}")
        levels.append(2 if gain.low > 1 else 1 if gain.estimate > 1 else 0)
        numbers[other] = {"early": r_early, "late": r_late, "gain": gain}
    return ("The difference is more striking in the first episodes",
            "HfDAQL much more efficient early",
            "reproduced: for every other algorithm the interval of (early ratio ÷ late "
            "ratio) lies above 1; partly: its estimate does for one; else not reproduced",
            f"the ratio of the other's steps to HfDAQL's (the gap on Fig. 3's log scale) in "
            f"the first {k} episodes against the last {late_n}",
            Reading("; ".join(parts), _verdict(bool(levels) and min(levels) == 2, any(levels)),
                    numbers))  # fmt: skip


def _figure_4(results: Results) -> Measured:
    """The paper's Figure 4 as the paper drew it: Student's t over each set's sessions
    in the first episodes, judged set by set with the paper's own criterion (a
    majority of those episodes above the line), raw and with Benjamini–Hochberg over
    that window only; then counted over the sets."""
    k = min(stats.EARLY_EPISODES, results.experiment.episodes)
    per_set = _per_set(results)
    parts, levels, numbers = [], [], {}
    for other in (a for a in results.experiment.algorithms if a != "hfdaql"):
        raw = fdr = counted = 0
        for sub in per_set:
            c = stats.significant_counts(sub, "student", first=k, unit="sessions",
                                         fdr_over_first=True).get(other)  # fmt: skip
            if c is None:
                continue
            counted += 1
            raw += c.better > c.episodes / 2
            fdr += c.better_fdr > c.episodes / 2
        if not counted:
            continue
        parts.append(f"{ALGORITHMS[other]}: a majority of episodes 1-{k} above the line in "
                     f"{raw} of {counted} sets (raw, the paper's criterion), {fdr} of "
                     f"{counted} after Benjamini-Hochberg over those {k} episodes")
        levels.append(2 if fdr > counted / 2 else 1 if raw > counted / 2 else 0)
        numbers[other] = {"raw_sets": raw, "fdr_sets": fdr, "sets": counted}
    return (
        "In the first episodes the majority of the results are above the 5 % line (Fig. 4)",
        "most t above the upper bound",
        "reproduced: against every other algorithm a majority of the sets has a majority of "
        "the first episodes above the line after BH; partly: a majority of the sets has one "
        "raw against at least one algorithm; else not reproduced",
        f"the paper's Student's t over each set's {results.experiment.sessions} sessions in "
        f"episodes 1-{k} (the first episodes of every output), t above the two-sided 5 % "
        f"value; BH over those {k} episodes; counted over the sets",
        Reading("; ".join(parts), _verdict(bool(levels) and min(levels) == 2, any(levels)),
                numbers),
    )  # fmt: skip


def _median_steps(results: Results) -> dict[str, stats.Interval]:
    """Each algorithm's median steps of episode 1, with its interval (one bootstrap)."""
    steps = stats.run_scores(results, "first")
    low, high = stats.bootstrap_interval(lambda idx: np.median(steps[:, idx], axis=-1),
                                         results.demo_set())  # fmt: skip
    return {a: stats.Interval(float(np.median(steps[n])), float(low[n]), float(high[n]))
            for n, a in enumerate(results.experiment.algorithms)}  # fmt: skip


def _conversion(results: Results) -> TimeConversion | None:
    """One seconds-per-action for all three time claims: fitted to the paper's two
    exact times (Q-learning's 3.5 h and HAQL's 33 min), the geometric mean of the
    seconds per action each implies, so that no claim passes under a conversion
    that fails another; HfDAQL's "< 5 min" is a bound, and judged by it."""
    algs = results.experiment.algorithms
    if not all(a in algs for a in ("q", "haql", "hfdaql")):
        return None
    medians = _median_steps(results)
    implied = {a: PAPER_SECONDS[a] / medians[a].estimate for a in algs}
    fitted = float(np.sqrt(implied["q"] * implied["haql"]))
    secs, steps = results.field("robot_seconds")[:, :, 0], results.field("steps")[:, :, 0]
    ratios = {}
    first = stats.run_scores(results, "first")
    for x, y in PAPER_RATIOS:
        a, b = first[algs.index(x)], first[algs.index(y)]

        def ratio(idx, a=a, b=b):
            return (np.median(a[idx], axis=-1) / np.median(b[idx], axis=-1))[None]

        low, high = stats.bootstrap_interval(ratio, results.demo_set())
        ratios[(x, y)] = stats.Interval(float(np.median(a) / np.median(b)), float(low[0]),
                                        float(high[0]))  # fmt: skip
    return TimeConversion(fitted, float(secs.sum() / max(steps.sum(), 1)), implied, medians,
                          ratios)  # fmt: skip


def _first_times(results: Results, conversion: TimeConversion | None) -> list[Measured]:
    if conversion is None:
        return []
    first = stats.run_scores(results, "first")
    fmt = stats.format_duration
    per = conversion.seconds_per_action
    out = []
    medians = _median_steps(results)
    for n, name in enumerate(results.experiment.algorithms):
        med = medians[name]
        lo, hi = np.percentile(first[n], [5, 95])
        paper = PAPER_SECONDS[name]
        if name == "hfdaql":
            verdict = _verdict(med.high * per < paper, med.estimate * per < paper)
        else:
            verdict = _verdict(med.low * per <= paper <= med.high * per,
                               lo * per <= paper <= hi * per)  # fmt: skip
        ours = (f"median {med.format(',.0f')} steps = {fmt(med.estimate * per)} "
                f"[{fmt(med.low * per)}, {fmt(med.high * per)}] at {per:.2f} s an action; 90 % "
                f"of first episodes {fmt(lo * per)}-{fmt(hi * per)}; the paper's time means "
                f"{conversion.implied[name]:.2f} s an action")  # fmt: skip
        out.append((
            f"{ALGORITHMS[name]} took {PAPER_TIMES[name]} in its first episode (Fig. 5)",
            PAPER_TIMES[name],
            "under the one conversion: reproduced when the paper's time lies in the interval "
            "of the median (for HfDAQL's bound, when the whole interval is below 5 min); "
            "partly when it lies within the middle 90 % of first episodes (HfDAQL: the "
            "median below 5 min); else not reproduced. The conversion is fitted to "
            "Q-learning's and HAQL's times, so for those two the verdict says only that one "
            "conversion fits both; HfDAQL's is the test",
            "steps of episode 1, median over the runs, turned into time by the one "
            "conversion (see below the table)",
            Reading(ours, verdict, {"median_steps": med, "minutes": med.estimate * per / 60}),
        ))  # fmt: skip
    ratios = conversion.ratios
    q_haql, haql_hf = ratios[("q", "haql")], ratios[("haql", "hfdaql")]
    ok = medians["q"].estimate > medians["haql"].estimate > medians["hfdaql"].estimate
    out.append((
        "Q-learning's first episode is the longest, HfDAQL's the shortest",
        f"3.5 h > 33 min > 5 min (ratios {PAPER_RATIOS[('q', 'haql')]:.1f}× and ≥ "
        f"{PAPER_RATIOS[('haql', 'hfdaql')]:.1f}×)",
        "reproduced: the medians fall in that order and both ratios' intervals hold the "
        "paper's (the second: reach it); partly: the order holds; else not reproduced",
        "the medians of episode 1's steps and their ratios",
        Reading(f"median steps {medians['q'].estimate:,.0f} > {medians['haql'].estimate:,.0f} > "
                f"{medians['hfdaql'].estimate:,.0f}; Q-learning ÷ HAQL "
                f"{q_haql.format('.1f', '×')}, HAQL ÷ HfDAQL {haql_hf.format('.1f', '×')}",
                _verdict(ok and PAPER_RATIOS[("q", "haql")] in q_haql
                         and haql_hf.high >= PAPER_RATIOS[("haql", "hfdaql")], ok),
                {"q/haql": q_haql, "haql/hfdaql": haql_hf, "order": ok}),
    ))  # fmt: skip
    return out


def _coverage(exp: Experiment, sets: list[DemoSet], coverages: np.ndarray) -> Measured:
    target, tol = 0.64, exp.coverage_tolerance
    mean = stats.interval(coverages, np.zeros(len(coverages)), "mean")
    within = float(np.mean(np.abs(coverages - target) <= tol + 1e-12))
    chosen = [s.coverage for s in sets if s.coverage is not None]
    ours = (f"the {len(chosen)} sets used: {min(chosen):.1%}-{max(chosen):.1%}, selected for "
            f"it; a teacher set unselected covers {mean.format('.1%')} on average, "
            f"{coverages.min():.0%}-{coverages.max():.0%} (sd {coverages.std(ddof=1):.0%}), "
            f"{within:.0%} of them within 64 ± {tol:.0%}")  # fmt: skip
    return (
        "5 suboptimal demonstrations cover 64 % of the free area", "64 %",
        "by construction: the sets are selected within 64 ± 2 % and the spreading radius was "
        "chosen to reach it; the natural coverage beside it is a measurement, not a verdict",
        f"the first {len(coverages)} sets of 5 of the teacher stream, none skipped (natural); "
        f"radius {exp.params.radius} (README)",
        Reading(ours, VERDICTS[3], {"natural": mean, "within": within,
                                    "selected": (min(chosen), max(chosen))}),
    )  # fmt: skip


def _quality(verdict) -> Measured:
    return (
        "The influence of the demonstrations is more related to the quality (coverage) and "
        "less to the quantity", "quality over quantity",
        "reproduced: |ρ quality| − |ρ quantity| has an interval above 0 and ρ quality's "
        "lies below 0; partly: undecided with ρ quality below 0; else not reproduced",
        "hfdlab study: partial Spearman ρ of the early steps, cluster bootstrap over the sets",
        Reading(verdict.words, _verdict(verdict.outcome == "quality",
                                        verdict.outcome == "undecided"
                                        and verdict.quality.high < 0),
                {"quality": verdict.quality, "quantity": verdict.quantity,
                 "difference": verdict.difference}),
    )  # fmt: skip


def _merge(by_reading: dict[float, list[Measured]]) -> list[Claim]:
    """One Claim per claim, its readings side by side (the claims come in the same
    order under every reading)."""
    first = next(iter(by_reading.values()))
    out = []
    for n, (claim, paper, rule, how, _) in enumerate(first):
        out.append(Claim(claim, paper, {q0: m[n][4] for q0, m in by_reading.items()}, rule,
                         how))  # fmt: skip
    return out


# -- the late deficit, the greedy policy, the default set's rank --------------------------------


def start_cells(lab: Lab, exp: Experiment) -> np.ndarray:
    """(runs, episodes) the cell (j·nx + i) each training episode of each run starts
    from: the start stream replayed as the engines draw it (a cell, then a heading),
    the same for every algorithm of a run and every Q₀."""
    from hfdlab.sim.reference import ReferenceEngine

    cells = np.asarray(ReferenceEngine(lab).start_cells)
    out = np.zeros((exp.runs, exp.episodes), dtype=np.int64)
    for g in range(exp.runs):
        rng = SplitMix64(derive_seed(exp.seed, g, STREAM_STARTS))
        for e in range(exp.episodes):
            out[g, e] = cells[rng.below(len(cells))]
            rng.below(16)  # the heading
    return out


def deficit(lab: Lab, results: Results, starts: np.ndarray) -> Deficit | None:
    """HfDAQL ÷ HAQL over the last episodes, from starts H covers and from the others."""
    exp = results.experiment
    algs = exp.algorithms
    if not ("haql" in algs and "hfdaql" in algs):
        return None
    n = min(stats.LATE_EPISODES, exp.episodes)
    late = slice(exp.episodes - n, exp.episodes)
    covered_sets = [covered_cells(lab, s.heuristic).reshape(-1) for s in results.sets]
    covered = np.stack([covered_sets[g // exp.sessions][starts[g, late]]
                        for g in range(exp.runs)])  # fmt: skip
    steps = results.field("steps")[:, :, late]
    means, ratio = {}, {}
    for a in ("q", "haql", "hfdaql"):
        if a not in algs:
            continue
        for cov in (True, False):
            mask = covered == cov
            means[(a, cov)] = float((steps[algs.index(a)] * mask).sum() / max(mask.sum(), 1))
    overall = {a: float(steps[algs.index(a)].mean()) for a in ("q", "haql", "hfdaql")
               if a in algs}  # fmt: skip
    strata = results.demo_set()
    for cov in (True, False):
        # Pooled over each resample's runs (a run may lack one kind of start).
        mask = covered == cov
        hf = (steps[algs.index("hfdaql")] * mask).sum(axis=1)  # (runs,): each run's sum
        ha = (steps[algs.index("haql")] * mask).sum(axis=1)

        def pooled(idx, hf=hf, ha=ha):
            return (hf[idx].sum(axis=-1) / ha[idx].sum(axis=-1))[None]

        low, high = stats.bootstrap_interval(pooled, strata)
        ratio[cov] = stats.Interval(float(hf.sum() / ha.sum()), float(low[0]), float(high[0]))
    free = float(np.mean([1 - s.coverage for s in results.sets if s.coverage is not None]))
    return Deficit(exp.params.q0, n, float(1 - covered.mean()), free, means, overall, ratio,
                   stats.ratio(results, "hfdaql", "haql", "late"),
                   reward_reach(exp.params.gamma))  # fmt: skip


def set_rank(results: Results) -> SetRank | None:
    """The first set's rank among the sets by HAQL ÷ HfDAQL, early and late."""
    exp = results.experiment
    if exp.demo_sets < 2 or not {"haql", "hfdaql"} <= set(exp.algorithms):
        return None
    h, f = exp.algorithms.index("haql"), exp.algorithms.index("hfdaql")
    out = {}
    for m in ("early", "late"):
        scores = stats.run_scores(results, m).reshape(len(exp.algorithms), exp.demo_sets, -1)
        r = scores[h].mean(axis=1) / scores[f].mean(axis=1)
        out[m] = (int((r > r[0]).sum()) + 1, float(r[0]), (float(r.min()), float(r.max())))
    return SetRank(exp.demo_sets, out["early"][0], out["late"][0], out["early"][1],
                   out["late"][1], out["early"][2], out["late"][2])  # fmt: skip


# -- the open choices ---------------------------------------------------------------------------


def _variant(lab: Lab, base: Results, params: Params, algorithms: tuple[str, ...],
             n_sets: int, progress: Progress | None = None) -> Results:  # fmt: skip
    """The first `n_sets` sets' runs again with `params`, for `algorithms` only (the
    same seeds, so that every run pairs with the default's)."""
    exp = replace(base.experiment, algorithms=algorithms, params=params, demo_sets=n_sets)
    sets = [make_set(lab, params, s.demonstrations, s.index, s.origin, "hfdaql" in algorithms)
            for s in base.sets[:n_sets]]  # fmt: skip
    return run_experiment(lab, exp, sets=sets, progress=progress)


def _effects(base: Results, variant: Results, measures=("early", "middle", "late")) -> str:
    """Per algorithm, variant ÷ default of each measure over the same runs."""
    n = variant.experiment.runs
    strata = base.demo_set()[:n]
    names = {"early": f"ep. 1-{stats.EARLY_EPISODES}", "middle": "51-100",
             "late": f"last {stats.LATE_EPISODES}"}  # fmt: skip
    if base.experiment.episodes < 100:
        measures = tuple(m for m in measures if m != "middle")
    parts = []
    for a, name in enumerate(variant.experiment.algorithms):
        b = base.experiment.algorithms.index(name)
        cells = []
        for m in measures:
            r = stats.paired_ratio(stats.run_scores(variant, m)[a],
                                   stats.run_scores(base, m)[b, :n], strata)  # fmt: skip
            cells.append(f"{names[m]} ×{r.format('.2f')}")
        parts.append(f"{ALGORITHMS[name]} " + ", ".join(cells))
    return "; ".join(parts)


def _teacher_agreement(lab: Lab, sets: list[DemoSet], params: Params) -> float:
    """The share of covered states (free cells, any heading with H > 0) where the
    teacher's own action is among the argmax of H."""
    policy = teacher_policy(lab, goal_distances(lab)).reshape(-1)
    hits = total = 0
    for s in sets:
        h = make_set(lab, params, s.demonstrations, s.index).heuristic
        covered = (h.max(axis=1) > 0) & np.repeat(lab.free.reshape(-1), 16)
        best = h[covered] == h[covered].max(axis=1, keepdims=True)
        hits += int(best[np.arange(best.shape[0]), policy[covered]].sum())
        total += int(covered.sum())
    return hits / max(total, 1)


def _blocked_share(lab: Lab, sets: list[DemoSet]) -> float:
    pairs = [lab.decode(s) for d in sets for demo in d.demonstrations for s in demo.states]
    return float(np.mean([not lab.free[j, i] for i, j, _ in pairs])) if pairs else 0.0


def _choices(lab: Lab, base: Results, n_sets: int, test: str, status: Callable[[str], None],
             lowered: Results | None = None) -> list[Choice]:  # fmt: skip
    """Each open choice measured on the first `n_sets` sets; Q₀'s from `lowered` (the
    whole protocol at the other reading of Q₀) when given."""
    exp, p = base.experiment, base.experiment.params
    n_sets = min(n_sets, exp.demo_sets)
    on = f"(the first {n_sets} sets, {n_sets * exp.sessions} sessions, variant ÷ default)"
    algs = exp.algorithms
    choices = []

    status("measuring Q₀ = -10 …")
    other = READINGS[1] if p.q0 == READINGS[0] else READINGS[0]
    if lowered is not None:
        v = _subset(lowered, np.arange(n_sets * exp.sessions), lowered.sets[:n_sets])
    else:
        v = _variant(lab, base, replace(p, q0=other), algs, n_sets)
    choices.append(Choice("Q₀, the initial Q", f"{p.q0:g} (SPEC §5)",
                          "\"Initialize Q(s, a) arbitrarily\"", f"--q0 {other:g}",
                          f"Q₀ = {other:g} {on}: {_effects(base, v)}; every claim under both "
                          f"readings is in the claims table"))  # fmt: skip

    if "haql" in algs:
        effects = []
        for reading in OPEN_CHOICES["adhoc_reading"][1:]:
            status(f"measuring the ad hoc reading {reading!r} …")
            v = _variant(lab, base, replace(p, adhoc_reading=reading), ("haql",), n_sets)
            effects.append(f"{reading} {_effects(base, v)}")
        choices.append(Choice(
            "HAQL's \"east or south-east\"", f"{p.adhoc_reading} (bins "
            f"{', '.join(map(str, p.adhoc_headings))})",
            "\"move forward when the robot is going to east or southeast\"",
            "--adhoc-reading points (14, 0) | wide (13, 14, 15, 0, 1)",
            f"{on}: " + "; ".join(effects),
        ))  # fmt: skip

    if "hfdaql" in algs:
        status("measuring the turn-back spreading …")
        other = "turn_back" if p.spread_rule == "same_action" else "same_action"
        v = _variant(lab, base, replace(p, spread_rule=other), ("hfdaql",), n_sets)
        agree = {rule: _teacher_agreement(lab, base.sets[:n_sets], replace(p, spread_rule=rule))
                 for rule in OPEN_CHOICES["spread_rule"]}  # fmt: skip
        choices.append(Choice(
            "Which action a pair spreads to at the other headings", p.spread_rule,
            "\"H(x, u) = H(s, a) σ(s, a, x, u)\", connectivity \"considering action a₀ₜ\"",
            f"--spread-rule {other}",
            f"argmax H is the teacher's own action in {agree['same_action']:.0%} of the covered "
            f"states with same_action, {agree['turn_back']:.0%} with turn_back; {other} {on}: "
            f"{_effects(base, v)}",
        ))  # fmt: skip

        status("measuring the spreading from cells that are not free …")
        v = _variant(lab, base, replace(p, spread_blocked=not p.spread_blocked), ("hfdaql",),
                     n_sets)  # fmt: skip
        before = float(np.mean([s.coverage for s in base.sets[:n_sets]]))
        after = float(np.mean([s.coverage for s in v.sets]))
        cover = (f"spreading them too covers {after:.1%} instead of {before:.1%}"
                 if abs(after - before) > 5e-4 else
                 f"spreading them too covers no more cells ({after:.1%}): their free "
                 f"neighbours are covered already")  # fmt: skip
        choices.append(Choice(
            "Whether pairs in cells that are not free spread", str(p.spread_blocked).lower(),
            "(silent: \"spread H(s, a) to the similar state-action pairs\")",
            "--spread-blocked",
            f"{_blocked_share(lab, base.sets):.0%} of the demonstrated pairs lie in cells that "
            f"are not free; {cover}. {on[1:-1].capitalize()}: {_effects(base, v)}",
        ))  # fmt: skip

        status("measuring the coverage rules …")
        by_rule = {}
        for rule in OPEN_CHOICES["coverage_rule"]:
            q = replace(p, coverage_rule=rule)
            by_rule[rule] = np.mean([make_set(lab, q, s.demonstrations, s.index).coverage
                                     for s in base.sets])  # fmt: skip
        choices.append(Choice(
            "What coverage counts", f"{p.coverage_rule} (H > 0)",
            "\"5 suboptimal examples of paths were used to cover 64% of the free area\"",
            "--coverage-rule strong (ξH ≥ 1) | visited",
            f"the {exp.demo_sets} sets drawn at 64 % (any) cover {by_rule['strong']:.0%} by "
            f"strong and {by_rule['visited']:.0%} by visited: 'any' ignores τ and η",
        ))  # fmt: skip

        status("checking that ξ and η act only as their product …")
        one = replace(exp, algorithms=("hfdaql",), demo_sets=1, sessions=2, episodes=20)
        a = run_experiment(lab, one, sets=base.sets[:1])
        q = replace(p, xi=p.xi * 2, eta=p.eta / 2)
        b = run_experiment(lab, replace(one, params=q),
                           sets=[make_set(lab, q, base.sets[0].demonstrations)])
        same = bool(np.array_equal(a.records, b.records))
        choices.append(Choice(
            "ξ and η", f"ξ = {p.xi:g}, η = {p.eta:g}",
            "\"η was defined as 10, following ... Bianchi et al. (2008)\"", "--xi, --eta",
            f"they enter eq. (4) only as ξ·η: (ξ, η) = ({q.xi:g}, {q.eta:g}) gives "
            f"{'the same episodes bit for bit' if same else 'different episodes'} as "
            f"({p.xi:g}, {p.eta:g})",
        ))  # fmt: skip

    counts = {t: stats.significant_counts(base, t) for t in stats.TESTS}
    other = "haql" if "haql" in algs else next((a for a in algs if a != "hfdaql"), None)
    if other is not None and "hfdaql" in algs:
        cells = [f"{stats.TESTS[t]} {c[other].better} raw / {c[other].better_fdr} BH"
                 for t, c in counts.items()]  # fmt: skip
        choices.append(Choice(
            "The per-episode test", f"{stats.TESTS[test]} (the design is paired)",
            "\"a Student T-test\"", "--test welch | student",
            f"episodes where HfDAQL needs significantly fewer steps than "
            f"{ALGORITHMS[other]}, of {exp.episodes}: " + ", ".join(cells),
        ))  # fmt: skip
    return choices


def _differences(lab: Lab, results: Results, report: Report) -> list[tuple[str, str]]:
    """Where we differ and why, from the report's numbers."""
    conv = report.conversion
    out = [
        ("An invented furniture layout",
         f"the paper shows its lab only in a figure; our desks and lockers are placed by hand "
         f"after it ({lab.map.name}: {int(lab.free.sum())} free cells, "
         f"{lab.free.mean():.1%} of the room). The free area, and so what 64 % means, the "
         f"paths and every step count depend on that layout."),
    ]  # fmt: skip
    if conv is not None:
        implied = ", ".join(f"{ALGORITHMS[a]} {v:.2f} s" for a, v in conv.implied.items())
        out.append((
            "Robot time",
            f"our robot time is the actions' own durations at 0.3 m/s and 45°/s, "
            f"{conv.ideal:.2f} s an action in the first episodes, with no controller latency "
            f"or simulator overhead, so we compare steps. The paper's three times mean "
            f"different seconds per action ({implied}): no one conversion matches all three. "
            f"The time claims are judged under one, {conv.seconds_per_action:.2f} s an action "
            f"(the geometric mean of the two exact times' own); Q-learning ÷ HAQL is "
            f"{conv.ratios[('q', 'haql')].format('.1f', '×')} here against "
            f"{PAPER_RATIOS[('q', 'haql')]:.1f}× in the paper, HAQL ÷ HfDAQL "
            f"{conv.ratios[('haql', 'hfdaql')].format('.1f', '×')} against ≥ "
            f"{PAPER_RATIOS[('haql', 'hfdaql')]:.1f}×: HfDAQL's first episode is not as short "
            f"beside HAQL's as the paper's."),
        )  # fmt: skip
    d = report.deficits.get(READINGS[0])
    d10 = report.deficits.get(READINGS[1])
    if d is not None:
        text = (
            f"with Q₀ = {d.q0:g} HfDAQL needs {d.overall.format('.2f', '×')} HAQL's steps in the "
            f"last {d.late} episodes: {d.ratio[False].format('.2f', '×')} from the starts H "
            f"does not cover ({d.uncovered_share:.0%} of the late starts; "
            f"{d.free_uncovered:.0%} of the free cells), {d.ratio[True].format('.2f', '×')} from "
            f"covered ones. Where H = 0 HfDAQL is plain Q-learning, and Q₀ = 0 is optimistic "
            f"(every step costs −1, so an untried action looks best and the robot wanders), "
            f"while HAQL's east/south-east bias acts in every cell. γ = "
            f"{results.experiment.params.gamma:g} lets the goal's +1000 reach only {d.reach} "
            f"actions back (V > 0 there: policy.reward_reach), so far from the goal only H or "
            f"the bias steers.")  # fmt: skip
        if d10 is not None:
            text += (f" With Q₀ = {d10.q0:g} (about −1/(1 − γ): no untried action looks "
                     f"better) HfDAQL needs {d10.overall.format('.2f', '×')} HAQL's late "
                     f"steps (uncovered starts {d10.ratio[False].format('.2f', '×')}, covered "
                     f"{d10.ratio[True].format('.2f', '×')}).")  # fmt: skip
        out.append(("The late episodes", text))
    return out


def _claims(lab: Lab, results: Results, test: str, conversion: TimeConversion | None,
            coverages: np.ndarray | None, study_verdict) -> list[Measured]:  # fmt: skip
    """Every claim measured on one run of the protocol (one reading of Q₀)."""
    exp = results.experiment
    out = [_fewer_steps(results, a, test) for a in exp.algorithms if a != "hfdaql"]
    if "hfdaql" in exp.algorithms:
        out += [_striking_early(results), _figure_4(results)]
    out += _first_times(results, conversion)
    if coverages is not None:
        out.append(_coverage(exp, results.sets, coverages))
    if study_verdict is not None:
        out.append(_quality(study_verdict))
    return out


def reproduce(lab: Lab, exp: Experiment | None = None, choice_sets: int = CHOICE_SETS,
              study_sets: int = STUDY_SETS, test: str = stats.DEFAULT_TEST,
              progress: Progress | None = None,
              status: Callable[[str], None] | None = None,
              second_seed_sets: int = SECOND_SEED_SETS) -> Report:  # fmt: skip
    """Run everything and set every claim beside our measurement, under Q₀ = 0 and
    Q₀ = −10 (`exp`'s own Q₀ first, if it is neither)."""
    exp = exp or Experiment(demo_sets=PAPER_SETS)
    status = status or (lambda _: None)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    readings = tuple(dict.fromkeys((exp.params.q0, *READINGS)))[:2]
    checkpoints = tuple(c for c in CHECKPOINTS if c <= exp.episodes)
    runs: dict[float, Results] = {}
    for q0 in readings:
        mark = time.perf_counter()
        status(f"training at Q₀ = {q0:g}: {exp.demo_sets} demonstration sets × "
               f"{exp.sessions} sessions …")  # fmt: skip
        e = replace(exp, params=replace(exp.params, q0=q0))
        # The teacher's sets do not depend on Q₀: the second reading reuses the first's.
        sets = next(iter(runs.values())).sets if runs else None
        runs[q0] = run_experiment(lab, e, progress=progress, sets=sets, checkpoints=checkpoints)
        timings[f"protocol Q₀ = {q0:g}"] = time.perf_counter() - mark
    base = runs[readings[0]]

    mark = time.perf_counter()
    coverages = None
    if "hfdaql" in exp.algorithms:
        status("measuring the teacher stream's coverage …")
        coverages = stream_coverages(lab, exp.params, exp.seed, exp.demos, STREAM_SETS)
    verdicts = {q0: None for q0 in readings}
    if "hfdaql" in exp.algorithms and study_sets:
        for q0 in readings:
            status(f"the demonstration study at Q₀ = {q0:g} …")
            study = demonstration_study(lab, range(1, 11), study_sets, 5, stats.EARLY_EPISODES,
                                        exp.seed, replace(exp.params, q0=q0))  # fmt: skip
            verdicts[q0] = study.verdict()
        timings["study"] = time.perf_counter() - mark
    mark = time.perf_counter()
    conversion = _conversion(base)
    claims = _merge({q0: _claims(lab, r, test, conversion, coverages, verdicts[q0])
                     for q0, r in runs.items()})  # fmt: skip
    starts = start_cells(lab, exp) if "hfdaql" in exp.algorithms else None
    deficits = {}
    if starts is not None:
        for q0, r in runs.items():
            d = deficit(lab, r, starts)
            if d is not None:
                deficits[q0] = d
    greedy = {q0: stats.greedy_summary(r, checkpoints=checkpoints) for q0, r in runs.items()}
    timings["claims"] = time.perf_counter() - mark

    second, second_exp = [], None
    if second_seed_sets and "hfdaql" in exp.algorithms:
        mark = time.perf_counter()
        second_exp = replace(exp, seed=exp.seed + 1, demo_sets=min(second_seed_sets,
                                                                   exp.demo_sets))
        status(f"the headline claims for seed {second_exp.seed} …")
        other = run_experiment(lab, second_exp, progress=progress)
        second = _merge({exp.params.q0: [_fewer_steps(other, a, test) for a in
                                         exp.algorithms if a != "hfdaql"]
                         + [_striking_early(other)]})  # fmt: skip
        timings["second seed"] = time.perf_counter() - mark

    mark = time.perf_counter()
    lowered = runs.get(READINGS[1]) if readings[0] == READINGS[0] else None
    choices = (_choices(lab, base, choice_sets, test, status, lowered) if choice_sets
               else [])  # fmt: skip
    timings["open choices"] = time.perf_counter() - mark
    report = Report(exp, base.sets, claims, choices, [], conversion, deficits, greedy,
                    checkpoints, set_rank(base), second, second_exp,
                    stats.resampling_note(base))  # fmt: skip
    report.differences = _differences(lab, base, report)
    report.seconds = time.perf_counter() - start
    report.timings = timings
    return report
