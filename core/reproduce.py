"""``hfdlab reproduce``: the paper's protocol over many demonstration sets, every claim
of the paper beside our measurement with its 95 % confidence interval and a verdict,
the measured effect of each open choice, and where we differ from the paper and why.

Every interval is a percentile bootstrap (see :mod:`.stats`): over the sessions of
every demonstration set (stratified by set) unless a row says otherwise.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from hfdlab.sim.lab import Lab

from . import stats
from .demo_sets import DemoSet, make_set, stream_coverages
from .demonstrations import goal_distances, teacher_policy
from .experiment import Progress, Results, run_experiment
from .params import ALGORITHMS, OPEN_CHOICES, PAPER_SETS, Experiment, Params
from .study import demonstration_study

CHOICE_SETS = 5  # of them, the sets on which each open choice is measured
STREAM_SETS = 200  # teacher sets measured, none skipped, for the coverage claim
STUDY_SETS = 20  # sets per number of demonstrations in the study
PAPER_SECONDS = {"q": 3.5 * 3600, "haql": 33 * 60, "hfdaql": 5 * 60}
PAPER_TIMES = {"q": "3.5 h", "haql": "33 min", "hfdaql": "< 5 min"}
VERDICTS = ("reproduced", "partly", "not reproduced")


@dataclass(frozen=True)
class Claim:
    """One claim of the paper beside our measurement."""

    claim: str  # the paper's words
    paper: str  # what the paper reports
    ours: str  # our measurement, with its 95 % interval in brackets
    verdict: str  # one of VERDICTS
    how: str = ""  # how we measured it


@dataclass(frozen=True)
class Choice:
    """One open choice: its default, the paper's words, and the measured effect."""

    choice: str
    default: str
    paper: str
    alternatives: str
    effect: str


@dataclass
class Report:
    experiment: Experiment
    sets: list[DemoSet]
    claims: list[Claim]
    choices: list[Choice]
    differences: list[tuple[str, str]]
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)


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


# -- the claims ---------------------------------------------------------------------------------


def _fewer_steps(results: Results, other: str, test: str) -> Claim:
    r = stats.ratio(results, other, measure="all")
    counts = stats.significant_counts(results, test)[other]
    n = counts.episodes
    name = ALGORITHMS[other]
    ours = (f"{name} needs {r.format('.2f', '×')} HfDAQL's steps over {n} episodes; HfDAQL "
            f"needs significantly fewer in {counts.better_fdr} of {n} episodes "
            f"({counts.better} raw), more in {counts.worse_fdr} ({counts.worse} raw)")
    majority = counts.better_fdr > n / 2
    return Claim(
        f"HfDAQL needs fewer steps to learn than {name} (Fig. 3)",
        "HfDAQL's curve lies below", ours,
        _verdict(r.low > 1 and majority and counts.worse_fdr == 0, r.low > 1),
        f"ratio of the mean steps per episode over the runs; per-episode "
        f"{stats.TESTS[test]}, Benjamini-Hochberg over the episodes",
    )  # fmt: skip


def _striking_early(results: Results) -> Claim:
    parts, levels = [], []
    early, late = stats.run_scores(results, "early"), stats.run_scores(results, "late")
    algs = results.experiment.algorithms
    for other in (a for a in algs if a != "hfdaql"):
        x, y = algs.index(other), algs.index("hfdaql")

        def statistic(idx, x=x, y=y):
            with np.errstate(invalid="ignore", divide="ignore"):
                r_early = early[x, idx].mean(axis=-1) / early[y, idx].mean(axis=-1)
                r_late = late[x, idx].mean(axis=-1) / late[y, idx].mean(axis=-1)
            return (r_early / r_late)[None]

        low, high = stats.bootstrap_interval(statistic, results.demo_set())
        everything = np.arange(results.experiment.runs)
        gain = stats.Interval(float(statistic(everything)[0]), float(low[0]), float(high[0]))
        r_early = stats.ratio(results, other, measure="early")
        r_late = stats.ratio(results, other, measure="late")
        parts.append(f"{ALGORITHMS[other]}: {r_early.format('.1f', '×')} in episodes "
                     f"1-{stats.EARLY_EPISODES}, {r_late.format('.1f', '×')} in the last "
                     f"{stats.LATE_EPISODES}; early ÷ late {gain.format('.1f')}")
        levels.append(2 if gain.low > 1 else 1 if gain.estimate > 1 else 0)
    return Claim("The difference is more striking in the first episodes",
                 "HfDAQL much more efficient early", "; ".join(parts),
                 _verdict(bool(levels) and min(levels) == 2, any(levels)),
                 "the ratio of the other's steps to HfDAQL's (the gap on Fig. 3's log scale), "
                 "early against late")


def _figure_4(results: Results) -> Claim:
    """The paper's Figure 4 as the paper drew it: Student's t over 10 sessions, so
    judged set by set (each set's sessions), then over the sets."""
    k = min(stats.EARLY_EPISODES, results.experiment.episodes)
    per_set = _per_set(results)
    parts, levels = [], []
    for other in (a for a in results.experiment.algorithms if a != "hfdaql"):
        raw, fdr = [], []
        for sub in per_set:
            c = stats.significant_counts(sub, "student", first=k).get(other)
            if c is None:
                continue
            raw.append(c.better / c.episodes)
            fdr.append(c.better_fdr / c.episodes)
        if not raw:
            continue
        strata = np.zeros(len(raw))
        raw_i = stats.interval(np.array(raw), strata, "mean")
        fdr_i = stats.interval(np.array(fdr), strata, "mean")
        majority = sum(v > 0.5 for v in fdr)
        parts.append(f"{ALGORITHMS[other]}: {raw_i.format('.0%')} of episodes 1-{k} above the "
                     f"line, {fdr_i.format('.0%')} after Benjamini-Hochberg; a majority after "
                     f"BH in {majority} of {len(fdr)} sets")
        levels.append(2 if fdr_i.low > 0.5 else 1 if raw_i.estimate > 0.5 else 0)
    return Claim(
        "In the first episodes the majority of the results are above the 5 % line (Fig. 4)",
        "most t above the upper bound", "; ".join(parts),
        _verdict(bool(levels) and min(levels) == 2, any(levels)),
        f"the paper's Student's t over each set's {results.experiment.sessions} sessions; the "
        f"share of episodes 1-{k} with t above the two-sided 5 % value, mean over the sets "
        f"(bootstrap over the sets)",
    )  # fmt: skip


def _first_times(results: Results) -> list[Claim]:
    seconds = stats.run_scores(results, "first_seconds")
    strata = results.demo_set()
    claims = []
    for a, name in enumerate(results.experiment.algorithms):
        v = seconds[a]
        med = stats.interval(v, strata, "median")
        lo, hi = np.percentile(v, [5, 95])
        fmt = stats.format_duration
        paper = PAPER_SECONDS[name]
        if name == "hfdaql":
            verdict = _verdict(med.high < paper, med.estimate < paper)
        else:
            verdict = _verdict(med.low <= paper <= med.high, lo <= paper <= hi)
        claims.append(Claim(
            f"{ALGORITHMS[name]} took {PAPER_TIMES[name]} in its first episode (Fig. 5)",
            PAPER_TIMES[name],
            f"median {fmt(med.estimate)} [{fmt(med.low)}, {fmt(med.high)}]; 90 % of first "
            f"episodes between {fmt(lo)} and {fmt(hi)}",
            verdict, "robot time of episode 1, median over the runs",
        ))  # fmt: skip
    steps = stats.run_scores(results, "first")
    order = [np.median(steps[results.experiment.algorithms.index(a)]) for a in ("q", "haql",
                                                                               "hfdaql")
             if a in results.experiment.algorithms]  # fmt: skip
    if len(order) == 3:
        ok = order[0] > order[1] > order[2]
        claims.append(Claim(
            "Q-learning's first episode is the longest, HfDAQL's the shortest", "3.5 h > 33 min "
            "> 5 min", f"median steps of episode 1: {order[0]:,.0f} > {order[1]:,.0f} > "
            f"{order[2]:,.0f}" if ok else f"medians {order}", _verdict(ok, False),
            "the order of the medians",
        ))  # fmt: skip
    return claims


def _coverage(lab: Lab, exp: Experiment, coverages: np.ndarray) -> Claim:
    target, tol = 0.64, exp.coverage_tolerance
    mean = stats.interval(coverages, np.zeros(len(coverages)), "mean")
    within = float(np.mean(np.abs(coverages - target) <= tol + 1e-12))
    return Claim(
        "5 suboptimal demonstrations cover 64 % of the free area", "64 %",
        f"{mean.format('.1%')} on average, {coverages.min():.0%}-{coverages.max():.0%} "
        f"(sd {coverages.std(ddof=1):.0%}); {within:.0%} of sets within 64 ± {tol:.0%}",
        _verdict(target in mean, coverages.min() <= target <= coverages.max()),
        f"the first {len(coverages)} sets of 5 of the teacher stream, none skipped; the "
        f"spreading radius {exp.params.radius} was chosen when 20 sets gave this mean "
        f"64 % (README)",
    )  # fmt: skip


def _quality(verdict) -> Claim:
    return Claim(
        "The influence of the demonstrations is more related to the quality (coverage) and "
        "less to the quantity", "quality over quantity", verdict.words,
        _verdict(verdict.outcome == "quality",
                 verdict.outcome == "undecided" and verdict.quality.high < 0),
        "hfdlab study: partial Spearman ρ of the early steps, cluster bootstrap over the sets",
    )  # fmt: skip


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


def _choices(lab: Lab, base: Results, n_sets: int, test: str,
             status: Callable[[str], None]) -> list[Choice]:  # fmt: skip
    exp, p = base.experiment, base.experiment.params
    n_sets = min(n_sets, exp.demo_sets)
    on = f"(the first {n_sets} sets, {n_sets * exp.sessions} sessions, variant ÷ default)"
    algs = exp.algorithms
    choices = []

    status("measuring Q₀ = -10 …")
    v = _variant(lab, base, replace(p, q0=-10.0), algs, n_sets)
    choices.append(Choice("Q₀, the initial Q", f"{p.q0:g} (SPEC §5)",
                          "\"Initialize Q(s, a) arbitrarily\"", "--q0 -10",
                          f"Q₀ = -10 {on}: {_effects(base, v)}"))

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


def _differences(lab: Lab, results: Results) -> list[tuple[str, str]]:
    exp = results.experiment
    algs = exp.algorithms
    secs, steps = results.field("robot_seconds")[:, :, 0], results.field("steps")[:, :, 0]
    per_action = float(secs.sum() / max(steps.sum(), 1))
    times = {a: float(np.median(secs[n])) for n, a in enumerate(algs)}
    ratios = ""
    if "q" in times and "haql" in times:
        ratios = (f" The ratios agree better than the minutes: Q-learning's first episode "
                  f"took {PAPER_SECONDS['q'] / PAPER_SECONDS['haql']:.1f}× HAQL's in the paper "
                  f"and {times['q'] / times['haql']:.1f}× (medians) here.")
    gamma = exp.params.gamma
    horizon = math.log(1 / 1000) / math.log(gamma)
    late = stats.aggregates(results, "late", intervals=False)
    late_text = ", ".join(f"{ALGORITHMS[a]} {late[a].iqm.estimate:,.0f}" for a in late)
    demo_steps = [len(d) for d in results.demonstrations]
    teacher = (f", against {np.mean(demo_steps):.0f} actions for a teacher's demonstration"
               if demo_steps else "")
    lead = ""
    if "hfdaql" in late and "haql" in late:
        r = stats.ratio(results, "hfdaql", "haql", "late")
        lead = (f" H never fades, so it keeps steering HfDAQL: in the last "
                f"{stats.LATE_EPISODES} episodes HfDAQL needs {r.format('.2f', '×')} HAQL's "
                f"steps.")
    return [
        ("An invented furniture layout",
         f"the paper shows its lab only in a figure; our desks and lockers are placed by hand "
         f"after it ({lab.map.name}: {int(lab.free.sum())} free cells, "
         f"{lab.free.mean():.1%} of the room). The free area, and so what 64 % means, the "
         f"paths and every step count depend on that layout."),
        ("Ideal robot timing",
         f"our robot time is the actions' own durations at 0.3 m/s and 45°/s, "
         f"{per_action:.2f} s an action on average in the first episodes, with no controller "
         f"latency, acceleration or simulator overhead. Player/Stage ran its Pioneer with all "
         f"of those, so the paper's hours are longer per action than ours; compare steps, "
         f"not minutes.{ratios}"),
        ("γ = 0.9's horizon",
         f"the goal's +1000 discounted by {gamma:g}ⁿ falls below one action's -1 after "
         f"n ≈ {horizon:.0f} actions: farther away Q learns nothing of the goal, only the "
         f"cost of moving, so after 500 episodes the late episodes stay long for all three "
         f"(last {stats.LATE_EPISODES} episodes, IQM: {late_text}{teacher}).{lead}"),
    ]


def reproduce(lab: Lab, exp: Experiment | None = None, choice_sets: int = CHOICE_SETS,
              study_sets: int = STUDY_SETS, test: str = stats.DEFAULT_TEST,
              progress: Progress | None = None,
              status: Callable[[str], None] | None = None) -> Report:  # fmt: skip
    """Run everything and set every claim beside our measurement."""
    exp = exp or Experiment(demo_sets=PAPER_SETS)
    status = status or (lambda _: None)
    timings: dict[str, float] = {}
    start = time.perf_counter()
    status(f"training: {exp.demo_sets} demonstration sets × {exp.sessions} sessions …")
    results = run_experiment(lab, exp, progress=progress)
    timings["protocol"] = time.perf_counter() - start

    mark = time.perf_counter()
    claims = [_fewer_steps(results, a, test) for a in exp.algorithms if a != "hfdaql"]
    if "hfdaql" in exp.algorithms:
        claims.append(_striking_early(results))
        claims.append(_figure_4(results))
    claims += _first_times(results)
    if "hfdaql" in exp.algorithms:
        status("measuring the teacher stream's coverage …")
        coverages = stream_coverages(lab, exp.params, exp.seed, exp.demos, STREAM_SETS)
        claims.append(_coverage(lab, exp, coverages))
    timings["claims"] = time.perf_counter() - mark

    if "hfdaql" in exp.algorithms and study_sets:
        mark = time.perf_counter()
        status("the demonstration study …")
        study = demonstration_study(lab, range(1, 11), study_sets, 5, stats.EARLY_EPISODES,
                                    exp.seed, exp.params)  # fmt: skip
        claims.append(_quality(study.verdict()))
        timings["study"] = time.perf_counter() - mark

    mark = time.perf_counter()
    choices = _choices(lab, results, choice_sets, test, status) if choice_sets else []
    timings["open choices"] = time.perf_counter() - mark
    report = Report(exp, results.sets, claims, choices, _differences(lab, results))
    report.seconds = time.perf_counter() - start
    report.timings = timings
    return report


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(report: Report, command: str = "hfdlab reproduce") -> str:
    """The report as Markdown: the claims table, the open choices, the differences."""
    exp = report.experiment
    covs = [s.coverage for s in report.sets if s.coverage is not None]
    lines = [
        "# The paper's claims, reproduced", "",
        f"`{command}`: the paper's protocol ({', '.join(ALGORITHMS[a] for a in exp.algorithms)}; "
        f"{exp.episodes} episodes, {exp.sessions} sessions, {exp.demos} teacher demonstrations) "
        f"over {exp.demo_sets} demonstration sets (teacher stream of seed {exp.seed}, the first "
        f"{exp.demo_sets} sets within 64 ± 2 % coverage"
        + (f": {min(covs):.1%}-{max(covs):.1%}" if covs else "") + f"), "
        f"{exp.runs} sessions in all, in {report.seconds:.0f} s on this machine "
        f"({', '.join(f'{k} {v:.0f} s' for k, v in report.timings.items())}).", "",
        "Intervals in brackets are 95 % percentile bootstrap intervals.", "",
        "| claim of the paper | the paper | ours [95 % CI] | verdict |",
        "|---|---|---|---|",
    ]  # fmt: skip
    for c in report.claims:
        lines.append(f"| {_cell(c.claim)} | {_cell(c.paper)} | {_cell(c.ours)} | "
                     f"**{c.verdict}** |")
    lines += ["", "How each was measured:", ""]
    lines += [f"- {_cell(c.claim)}: {c.how}." for c in report.claims if c.how]
    if report.choices:
        lines += ["", "## The open choices", "",
                  "| choice | default | the paper's words | alternative | effect measured |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for c in report.choices:
            lines.append(f"| {_cell(c.choice)} | {_cell(c.default)} | {_cell(c.paper)} | "
                         f"`{_cell(c.alternatives)}` | {_cell(c.effect)} |")
    lines += ["", "## Where we differ from the paper, and why", ""]
    lines += [f"- **{title}**: {text}" for title, text in report.differences]
    return "\n".join(lines) + "\n"
