"""The base of every typed params section: strict (a misspelt key is an error) and frozen."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, model_validator


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Interval(Strict):
    """A closed interval [min, max]."""

    min: float
    max: float

    @model_validator(mode="after")
    def _ordered(self) -> Interval:
        if not self.min < self.max:
            raise ValueError(f"min ({self.min}) must be below max ({self.max})")
        return self

    def draw(self, rng) -> float:
        return float(rng.uniform(self.min, self.max))
