"""``hfdlab explain``: the learning loop one action at a time, as text for handouts and
for checking eq. (1) by hand (the one-step inspector of :mod:`hfdlab.core.inspector`)."""

from __future__ import annotations

import argparse

from hfdlab.core.params import ALGORITHMS, Experiment

from . import UsageError, add_map, console, options, seed, whole

MAX_STEPS_SHOWN = 1_000_000


def add(commands) -> None:
    exp = Experiment()
    explain = commands.add_parser(
        "explain", help="print the learning loop step by step, every number of eq. (1)-(4)",
        description="Run one session of one algorithm exactly as `hfdlab train` does and print "
        "each action: the state and its index, the draw q against ε, Q, ξ·H and Q + ξH of the "
        "three actions, why the action was chosen, the reward, s′ and the update of eq. (1) "
        "with its numbers, in a form that redoes by hand.",
    )  # fmt: skip
    add_map(explain)
    explain.add_argument("--algorithm", choices=tuple(ALGORITHMS), default="hfdaql",
                         help="q, haql or hfdaql (default hfdaql)")
    explain.add_argument("--session", type=whole(1, 10_000), default=1,
                         help="the training session, from 1 (its seeds; default 1)")
    explain.add_argument("--episode", type=whole(1, 1_000_000), default=1,
                         help="the first episode shown, from 1; the ones before it are learnt "
                         "unseen (default 1)")  # fmt: skip
    explain.add_argument("--steps", type=whole(1, MAX_STEPS_SHOWN), default=10,
                         help="how many actions to print (default 10); the episodes that end "
                         "on the way are followed by the next")  # fmt: skip
    explain.add_argument("--seed", type=seed, default=exp.seed)
    explain.add_argument("--demos", type=int, default=exp.demos,
                         help="scripted teacher demonstrations for HfDAQL")
    options.add_params(explain)
    explain.add_argument("--exact", action="store_true",
                         help="print every number in full (shortest exact decimal) instead of "
                         "4 decimals: float arithmetic then redoes each update bit for bit")
    explain.set_defaults(run=run)


def _check(args: argparse.Namespace) -> Experiment:
    exp = Experiment(algorithms=(args.algorithm,), demos=args.demos, seed=args.seed,
                     params=options.params_from(args))  # fmt: skip
    return options.checked(exp, "explain")


def run(args: argparse.Namespace) -> int:
    exp = _check(args)
    from rich.text import Text

    from hfdlab.core import explain, heuristics
    from hfdlab.core.demo_sets import NoSetError
    from hfdlab.core.experiment import default_demonstrations
    from hfdlab.core.inspector import Inspector
    from hfdlab.sim.lab import Lab

    from ..safe_text import printable

    lab = Lab.load(args.map)
    try:
        demos = default_demonstrations(lab, exp) if args.algorithm == "hfdaql" else []
    except NoSetError as exc:
        raise UsageError(f"hfdlab explain: {exc}") from None
    inspector = Inspector.for_session(lab, exp, args.algorithm, args.session, demos)

    def say(line: str, style: str = "") -> None:
        console.print(Text(line, style=style), soft_wrap=True, highlight=False)

    p = exp.params
    say(f"hfdlab explain: {ALGORITHMS[args.algorithm]}, session {args.session} of seed "
        f"{args.seed}, from episode {args.episode}, {explain.plural(args.steps, 'action')}",
        "bold")  # fmt: skip
    say(f"map {printable(lab.map.name)}: {lab.nx} × {lab.ny} cells × 16 headings = "
        f"{lab.n_states:,} states, s = (j·{lab.nx} + i)·16 + k")  # fmt: skip
    say(f"α = {p.alpha:g}, γ = {p.gamma:g}, ε = {p.epsilon:g}, ξ = {p.xi:g}; "
        f"{_heuristic_line(lab, args.algorithm, p, demos, inspector.h, heuristics)}")
    say("rewards: −1 an action, −50 one that ended in a back-off, +1000 the goal (terminal)")
    if args.episode > 1:
        done = inspector.run_episodes(args.episode - 1)
        say(f"episodes 1–{args.episode - 1} learnt unseen by the compiled loop "
            f"({explain.plural(sum(e.steps for e in done), 'action')}); Q is what they "
            f"left")  # fmt: skip
    else:
        say(f"Q(s,a) = Q₀ = {explain.num(p.q0)} for every state and action before the "
            "first step")
    say("numbers: every digit (--exact)" if args.exact else
        "numbers rounded to 4 decimals (--exact prints every digit)")  # fmt: skip
    for _ in range(args.steps):
        record = inspector.step()
        say("")
        lines = explain.step_block(record, args.exact)
        say(lines[0], "bold")
        for line in lines[1:]:
            say(line, "cyan" if line.startswith("eq. (1)") else "")
        if not inspector.under_way:
            say(explain.episode_line(inspector.finished[-1]), "bold green")
    say("")
    if inspector.under_way:
        say(f"episode {inspector.episode + 1} is under way after "
            f"{explain.plural(inspector.steps, 'action')}")
    return 0


def _heuristic_line(lab, algorithm, p, demos, h, heuristics) -> str:
    if algorithm == "q":
        return "H = 0 (Q-learning: eq. (4) is eq. (2))"
    if algorithm == "haql":
        bins = ", ".join(map(str, p.adhoc_headings))
        return (f"ad hoc H = {p.adhoc:g} for FORWARD heading east or south-east "
                f"(k = {bins}), 0 elsewhere")  # fmt: skip
    actions = sum(len(d) for d in demos)
    pairs = [pair for d in demos for pair in d.pairs()]
    return (f"H spread from {len(demos)} teacher demonstrations ({actions} actions; η = "
            f"{p.eta:g}, τ = {p.tau:g}, radius {p.radius}): coverage "
            f"{heuristics.coverage_from_params(lab, h, p, pairs):.0%} of the free cells, the "
            f"first teacher set at the target coverage, as hfdlab train takes")  # fmt: skip
