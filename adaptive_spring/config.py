"""Sweep configs: a YAML file with a base scenario plus variants or a grid.

Schema (every key optional except ``name``; unknown keys are errors)::

    name: table1                 # results go to results/<name>/
    base: {m: 4.1, T: 1.88, A: 0.05, h0: 0.2, duration: 10.0, warmup_min: 5.0,
           timestep: 0.001, integrator: implicitfast, control_rate: 100.0, K: 2.2}
    variants:                    # a list of overrides of base, one scenario each ...
      - {label: baseline}
      - {label: amp, A: 0.08}
    grid:                        # ... or the cartesian product of value lists
      m: [4.1, 8.1]
      T: [0.94, 1.88]
    refine: true                 # refit on the spring re-run and re-run the refined spring

Units are SI and radians (see ``experiment.Scenario``). Errors are ConfigError with
one line that names the file, the field and the value.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from adaptive_spring.errors import ConfigError
from adaptive_spring.experiment import Scenario

SCENARIO_FIELDS = (
    "m",
    "T",
    "A",
    "h0",
    "duration",
    "warmup_min",
    "timestep",
    "integrator",
    "control_rate",
    "K",
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class ScenarioOverrides(_Strict):
    """Any subset of the scenario fields, plus a label."""

    label: str | None = Field(default=None, pattern=r"^[A-Za-z0-9_.\-]+$")
    m: float | None = None
    T: float | None = None
    A: float | None = None
    h0: float | None = None
    duration: float | None = None
    warmup_min: float | None = None
    timestep: float | None = None
    integrator: Literal["euler", "rk4", "implicit", "implicitfast"] | None = None
    control_rate: float | None = None
    K: float | None = None


class Grid(_Strict):
    m: list[float] | None = None
    T: list[float] | None = None
    A: list[float] | None = None
    h0: list[float] | None = None


class SweepFile(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.\-]+$")
    base: ScenarioOverrides = ScenarioOverrides()
    variants: list[ScenarioOverrides] | None = None
    grid: Grid | None = None
    refine: bool = True


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: its name, the scenarios in order and their labels."""

    name: str
    scenarios: tuple[Scenario, ...]
    labels: tuple[str, ...]
    refine: bool
    raw: dict
    source: str

    @property
    def hash(self) -> str:
        """SHA-256 of the canonical JSON of the config as read."""
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True).encode()).hexdigest()


def default_label(s: Scenario) -> str:
    return f"m{s.m:g}_T{s.T:g}_A{s.A:g}_h0{s.h0:g}"


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _scenario(base: dict, over: ScenarioOverrides, where: str, source: str) -> Scenario:
    values = dict(base)
    values.update({k: v for k, v in over.model_dump().items() if v is not None and k != "label"})
    for key, v in values.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{source}: {where}.{key}: must be finite, got {v}")
    scenario = Scenario(**values)
    try:
        scenario.validate()
    except ConfigError as e:
        raise ConfigError(f"{source}: {where}: {e}") from None
    return scenario


def parse_config(data: object, *, source: str = "<config>") -> SweepConfig:
    """Validate a config mapping (already parsed from YAML)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        cfg = SweepFile.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        value = f" (got {err['input']!r})" if err["type"] != "missing" else ""
        raise ConfigError(f"{source}: {_loc(err['loc'])}: {err['msg']}{value}") from None
    if cfg.variants is not None and cfg.grid is not None:
        raise ConfigError(f"{source}: give either 'variants' or 'grid', not both")
    base = {k: v for k, v in cfg.base.model_dump().items() if v is not None and k != "label"}
    scenarios: list[Scenario] = []
    labels: list[str] = []
    if cfg.grid is not None:
        axes = {k: v for k, v in cfg.grid.model_dump().items() if v is not None}
        for key, values in axes.items():
            if not values:
                raise ConfigError(f"{source}: grid.{key}: must list at least one value")
        for combo in itertools.product(*axes.values()):
            over = ScenarioOverrides(**dict(zip(axes, combo, strict=True)))
            where = (
                "grid(" + ", ".join(f"{k}={v:g}" for k, v in zip(axes, combo, strict=True)) + ")"
            )
            scenarios.append(_scenario(base, over, where, source))
            labels.append(default_label(scenarios[-1]))
    else:
        for i, over in enumerate(cfg.variants if cfg.variants is not None else [cfg.base]):
            where = f"variants[{i}]" if cfg.variants is not None else "base"
            scenarios.append(_scenario(base, over, where, source))
            labels.append(over.label or default_label(scenarios[-1]))
    if not scenarios:
        raise ConfigError(f"{source}: variants: the sweep has no scenario")
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise ConfigError(f"{source}: label {dup!r} is used by more than one scenario")
    return SweepConfig(cfg.name, tuple(scenarios), tuple(labels), cfg.refine, data, source)


def load_config(path: Path | str) -> SweepConfig:
    """Read and validate a sweep config file."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read config: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or "invalid YAML"
        raise ConfigError(f"{path}: malformed YAML{where}: {problem}") from None
    return parse_config(data, source=str(path))
