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


@dataclass(frozen=True)
class Params:
    """Hyper-parameters of Q-learning, HAQL and HfDAQL (the paper's section 6)."""

    alpha: float = 0.2  # learning rate α of eq. (1)
    gamma: float = 0.9  # discount factor γ of eq. (1)
    epsilon: float = 0.2  # exploration rate ε of eqs. (2) and (4)
    xi: float = 1.0  # weight ξ of the heuristic in eq. (4)
    eta: float = 10.0  # η: the heuristic given to each demonstrated pair
    tau: float = 0.5  # similarity factor τ of eq. (3): σ = τⁿ
    radius: int = 4  # spreading radius, in cells through free floor (see README)
    adhoc: float = 5.0  # HAQL's ad hoc heuristic for FORWARD towards east / south-east
    max_steps: int = 100_000  # an episode is cut (truncated) after this many actions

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
    sessions: int = 10
    demos: int = 5  # scripted teacher demonstrations, when none are given
    seed: int = 0
    engine: str = "fast"
    params: Params = field(default_factory=Params)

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
                             ("demos", 0, limits.MAX_DEMONSTRATIONS)):  # fmt: skip
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"{name} = {v} must be between {lo:,} and {hi:,}")
        if not 0 <= self.seed <= limits.MAX_SEED:
            raise ValueError(f"seed = {self.seed} must be between 0 and 2**63 - 1")
        # The records are held in memory and saved as one array: both have a limit.
        size = len(self.algorithms) * self.sessions * self.episodes * len(RECORD_FIELDS) * 8
        if size > MAX_RECORD_BYTES:
            raise ValueError(f"{len(self.algorithms)} × {self.sessions:,} × {self.episodes:,} "
                             f"episodes are too many ({size / 2**20:,.0f} MiB of records, at "
                             f"most {MAX_RECORD_BYTES // 2**20} MiB)")  # fmt: skip
        self.params.check()
