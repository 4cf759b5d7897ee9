"""The learning parameters, with their meaning and the paper's value."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields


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
        if not 1 <= self.max_steps <= 100_000_000:
            raise ValueError(f"max_steps = {self.max_steps} must be between 1 and 100,000,000")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]
