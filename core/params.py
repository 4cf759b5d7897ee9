"""What to run: the learning parameters (with their meaning and the paper's value) and
the experiment's protocol. Plain data, importable without the compiled code, so that
the command line can offer every default without loading numba."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from . import limits
from .limits import MAX_RECORD_BYTES

ALGORITHMS = {"q": "Q-learning", "haql": "HAQL (ad hoc)", "hfdaql": "HfDAQL"}
ENGINES = ("fast", "reference", "physics")
# Columns of the per-episode record.
RECORD_FIELDS = ("steps", "return", "backoffs", "robot_seconds", "truncated")
PAPER_SETS = 20  # demonstration sets of the reproduction (hfdlab reproduce)

# The open choices (SPEC §5): what the paper leaves open, each a field of Params.
# "east or south-east" for HAQL's ad hoc heuristic, as heading bins (k·22.5°):
ADHOC_READINGS = {
    "arc": (14, 15, 0),  # the arc from south-east to east, both ends included (default)
    "points": (14, 0),  # exactly the two compass points
    "wide": (13, 14, 15, 0, 1),  # every bin within 22.5° of either point
}
# The one table of them: each choice's values, SPEC §5's reading (the default of
# Params) first, then those the sweeps and the reproduction measure against it. A
# choice among words takes no other value (Params.check, the flags' choices).
OPEN_CHOICES: dict[str, tuple] = {
    "q0": (0.0, -10.0),  # Q₀ (any number; -10 is the one measured)
    "adhoc_reading": tuple(ADHOC_READINGS),
    # Which action a demonstrated pair's spread value goes to at the other headings:
    "spread_rule": ("same_action", "turn_back"),
    "spread_blocked": (False, True),
    # What coverage counts: any H > 0 (default), ξ·H ≥ 1, or the cells demonstrated in.
    "coverage_rule": ("any", "strong", "visited"),
}
SPREAD_RULES = OPEN_CHOICES["spread_rule"]
COVERAGE_RULES = OPEN_CHOICES["coverage_rule"]


def _flag(default, text: str, **argparse):
    """A field with its command-line help (``{default}`` stands for the default) and any
    other argparse setting (metavar); a field without one has no flag of its own."""
    return field(default=default, metadata={"help": text, **argparse})


def _choice(name: str, text: str):
    return _flag(OPEN_CHOICES[name][0], text)


@dataclass(frozen=True)
class Params:
    """Hyper-parameters of Q-learning, HAQL and HfDAQL (the paper's section 6). Each
    field with a help text is a flag of ``train`` and ``explain`` (tui/commands/options)."""

    alpha: float = _flag(0.2, "learning rate α (default {default})")  # α of eq. (1)
    gamma: float = _flag(0.9, "discount factor γ (default {default})")  # γ of eq. (1)
    epsilon: float = _flag(0.2, "exploration rate ε (default {default})")  # eqs. (2), (4)
    xi: float = _flag(1.0, "weight ξ of the heuristic (default {default})")  # ξ of eq. (4)
    eta: float = _flag(10.0, "heuristic η of a demonstrated pair (default {default})")
    # similarity factor τ of eq. (3): σ = τⁿ
    tau: float = _flag(0.5, "similarity factor τ of the spreading (default {default})")
    # spreading radius, in cells through free floor (see README)
    radius: int = _flag(4, "spreading radius in cells (default {default})")
    adhoc: float = 5.0  # HAQL's ad hoc heuristic for FORWARD towards east / south-east
    # an episode is cut (truncated) after this many actions
    max_steps: int = _flag(100_000, "actions after which an episode is truncated")
    # -- open choices: the paper leaves them open; the default is SPEC §5's reading --
    # Q₀: every Q(s, a) starts here ("Initialize Q(s, a) arbitrarily"; SPEC: 0).
    q0: float = _choice("q0", "initial Q(s, a), Q₀ (default {default})")
    # Which bins "going to east or southeast" means for HAQL: a key of ADHOC_READINGS,
    # "arc" = 14, 15, 0 (SPEC), "points" = 14, 0, "wide" = 13, 14, 15, 0, 1.
    adhoc_reading: str = _choice(
        "adhoc_reading", "which headings 'east or south-east' means for HAQL: arc = bins "
        "14, 15, 0; points = 14, 0; wide = 13-1 (default {default})")
    # Which action heading k′ ≠ k of a demonstrated (k, a) gets: "same_action" (a, as
    # the paper's σ(s, a, x, u) with u = a reads; SPEC) or "turn_back" (the turn back
    # towards k, so that argmax H is the teacher's own choice).
    spread_rule: str = _choice(
        "spread_rule", "what the other headings of a demonstrated pair get: the same "
        "action, or the turn back towards the demonstrated heading (default {default})")
    # Whether a pair demonstrated in a cell that is not free (the robot fits there only
    # at some headings) spreads into the free cells next to it; False: it keeps its own H.
    spread_blocked: bool = _choice(
        "spread_blocked", "let pairs demonstrated in cells that are not free spread into "
        "the free cells beside them (default: they keep their own H)")
    # What coverage counts, of the free cells: "any" heading and action with H > 0
    # (SPEC), "strong" ξ·H ≥ 1 (worth one action's reward), "visited" a demonstrated pair.
    coverage_rule: str = _choice(
        "coverage_rule", "what coverage counts: any H > 0, strong ξH ≥ 1, or the cells "
        "visited by the demonstrations (default {default})")

    def check(self) -> None:
        """Raise ValueError naming the first parameter out of its range."""
        rules = {
            "alpha": (0.0, 1.0, False, True),
            "gamma": (0.0, 1.0, True, False),
            "epsilon": (0.0, 1.0, True, True),
            "tau": (0.0, 1.0, True, True),
        }
        for name, (lo, hi, lo_ok, hi_ok) in rules.items():
            v = getattr(self, name)
            if not ((lo < v or (lo_ok and v == lo)) and (v < hi or (hi_ok and v == hi))):
                left, right = "[" if lo_ok else "(", "]" if hi_ok else ")"
                raise ValueError(f"{name} = {v} is outside {left}{lo:g}, {hi:g}{right}")
        for name in ("xi", "eta", "adhoc"):
            v = getattr(self, name)
            if not (0.0 <= v < float("inf")):
                raise ValueError(f"{name} = {v} must be a finite number ≥ 0")
        if not 0 <= self.radius <= 100:
            raise ValueError(f"radius = {self.radius} must be between 0 and 100 cells")
        if not 1 <= self.max_steps <= limits.MAX_STEPS:
            raise ValueError(f"max_steps = {self.max_steps} must be between 1 and "
                             f"{limits.MAX_STEPS:,}")  # fmt: skip
        if not abs(self.q0) <= 1e6:
            raise ValueError(f"q0 = {self.q0} must be a number between -1e6 and 1e6")
        for name, choices in OPEN_CHOICES.items():
            if isinstance(choices[0], str) and getattr(self, name) not in choices:
                raise ValueError(f"{name} = {getattr(self, name)!r} is not one of "
                                 f"{', '.join(choices)}")  # fmt: skip
        if not isinstance(self.spread_blocked, bool):
            raise ValueError("spread_blocked must be true or false")

    @property
    def adhoc_headings(self) -> tuple[int, ...]:
        """The heading bins of the ad hoc heuristic (``adhoc_reading``)."""
        return ADHOC_READINGS[self.adhoc_reading]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


@dataclass(frozen=True)
class Experiment:
    """What to run. The defaults are the paper's protocol."""

    algorithms: tuple[str, ...] = ("q", "haql", "hfdaql")
    episodes: int = 500
    sessions: int = 10  # training sessions per demonstration set
    # scripted teacher demonstrations in a set, when none are given
    demos: int = _flag(5, "scripted teacher demonstrations in a set (default {default})")
    seed: int = 0
    engine: str = "fast"
    params: Params = field(default_factory=Params)
    # Demonstration sets: the protocol runs once per set, each set with its own
    # sessions (seeds), so that no single draw of demonstrations decides the numbers.
    demo_sets: int = _flag(1, "run the protocol over N independent demonstration sets, each "
                           "with sessions of its own (default {default})", metavar="N")
    # Teacher sets are taken from the teacher stream in order, skipping those whose
    # coverage lies outside target ± tolerance (the paper's 5 demonstrations covered
    # 64 %); None takes every set as it comes.
    target_coverage: float | None = _flag(
        0.64, "take the teacher sets whose coverage lies within SHARE ± the tolerance, or "
        "'any' for every set in order (default {default}, the paper's)", metavar="SHARE")
    coverage_tolerance: float = _flag(0.02, "(default {default})", metavar="SHARE")
    # Greedy evaluation apart from training: every `eval_every` episodes (0: never) the
    # policy runs with ε = 0 and no learning from `eval_episodes` fixed seeded starts,
    # each cut after `eval_max_steps` actions.
    eval_every: int = _flag(0, "every N episodes, run the greedy policy (ε = 0, no learning) "
                            "from fixed seeded starts (default {default}: never)", metavar="N")
    eval_episodes: int = _flag(10, "greedy episodes per checkpoint (default {default})",
                               metavar="N")
    eval_max_steps: int = _flag(1_000, "a greedy episode is cut here (default {default:,})",
                                metavar="N")

    @property
    def runs(self) -> int:
        """Training sessions over all demonstration sets: run g is session g % sessions
        of set g // sessions."""
        return self.demo_sets * self.sessions

    @property
    def checkpoints(self) -> tuple[int, ...]:
        """The episodes after which the greedy policy is evaluated."""
        if not self.eval_every:
            return ()
        return tuple(range(self.eval_every, self.episodes + 1, self.eval_every))

    def check(self) -> None:
        """Raise ValueError naming the first setting out of range."""
        unknown = [a for a in self.algorithms if a not in ALGORITHMS]
        if unknown or not self.algorithms:
            problem = f"unknown algorithm {unknown[0]!r}" if unknown else "no algorithm chosen"
            raise ValueError(f"{problem} (choose from {', '.join(ALGORITHMS)})")
        if len(set(self.algorithms)) != len(self.algorithms):
            raise ValueError("an algorithm is named twice")
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r} (choose from {', '.join(ENGINES)})")
        for name, lo, hi in (("episodes", 1, limits.MAX_EPISODES),
                             ("sessions", 1, limits.MAX_SESSIONS),
                             ("demos", 0, limits.MAX_DEMONSTRATIONS),
                             ("demo_sets", 1, limits.MAX_SESSIONS),
                             ("eval_every", 0, self.episodes), ("eval_episodes", 1, 10_000),
                             ("eval_max_steps", 1, limits.MAX_STEPS)):  # fmt: skip
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"{name} = {v} must be between {lo:,} and {hi:,}")
        if not 0 <= self.seed <= limits.MAX_SEED:
            raise ValueError(f"seed = {self.seed} must be between 0 and 2**63 - 1")
        if self.runs > limits.MAX_SESSIONS:
            raise ValueError(f"{self.demo_sets:,} demonstration sets × {self.sessions:,} "
                             f"sessions are more than {limits.MAX_SESSIONS:,} sessions")
        if self.demos * self.demo_sets > limits.MAX_DEMONSTRATIONS:
            raise ValueError(f"{self.demo_sets:,} sets of {self.demos:,} demonstrations are "
                             f"more than {limits.MAX_DEMONSTRATIONS:,}")
        if self.target_coverage is not None and not 0.0 < self.target_coverage <= 1.0:
            raise ValueError(f"target_coverage = {self.target_coverage} must lie in (0, 1]")
        if not 0.0 <= self.coverage_tolerance <= 1.0:
            raise ValueError(f"coverage_tolerance = {self.coverage_tolerance} must lie in [0, 1]")
        # The records are held in memory and saved as one array (and the greedy
        # evaluation's as another): both have a limit.
        per_run = len(self.algorithms) * self.runs * len(RECORD_FIELDS) * 8
        for what, size in (("episodes", per_run * self.episodes),
                           ("greedy evaluation episodes",
                            per_run * len(self.checkpoints) * self.eval_episodes)):  # fmt: skip
            if size > MAX_RECORD_BYTES:
                raise ValueError(f"{len(self.algorithms)} × {self.runs:,} sessions' {what} are "
                                 f"too many ({size / 2**20:,.0f} MiB of records, at most "
                                 f"{MAX_RECORD_BYTES // 2**20} MiB)")  # fmt: skip
        self.params.check()
