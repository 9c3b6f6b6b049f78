"""What a robustness sweep is: its grid axes, compared variants and seeds, the runs they
make (named by a stable hash, `run_id`) and the adaptive walk of a 1-D grid; parsed from the
command line (`--grid`, `--compare`) and checked against the scenario before anything runs.
Running them is studies/sweep.py.

Grid axes: `key=start:stop:step` (stop included) or `key=v1,v2,...`. The special axis key
`push_x` is a front (+) / back (-) push on the base [N] at the scenario's balance_phase_start
for 1 s (the `pushes` override); any other dotted scenario key is set directly (`--set`
syntax).

Adaptive 1-D grids (`SweepSpec.stop_after_failures` = N > 0): per variant, the grid is walked
outward from the value nearest 0 (the nominal push or error) in each direction, one value (all
its seeds) at a time, and a direction stops after N consecutive values at which no seed
succeeded; the values beyond are not run (status "pruned" in the report). The success rate of
every value up to the stop is measured at the grid's resolution, so the robust interval and
the nearest failures are the full grid's whenever the success rate does not come back after N
total failures.
"""


from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import yaml

from mcc_drake import typed_yaml
from mcc_drake.errors import ConfigError

PUSH_X = "push_x"
SWEEP_FILE = "sweep.json"
RUNS_DIR = "runs"

#: Summary fields that depend on the machine's load, not on the simulation.
TIMING_FIELDS = ("wall_s", "build_s", "real_time_factor")


# --------------------------------------------------------------------------- definition


@dataclass(frozen=True)
class Axis:
    """One grid axis: a scenario key (or `push_x`) and its values in order."""

    key: str
    values: tuple

    def overrides(self, value) -> list[str]:
        return axis_overrides(self.key, value)


@dataclass(frozen=True)
class Variant:
    """One compared variant: a name and the overrides that make it (none: the scenario)."""

    name: str
    overrides: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: what to simulate and where it sits in the sweep."""

    scenario: str
    overrides: tuple[str, ...]
    variant: str
    point: tuple  # one value per axis, in axis order
    seed: int

    @property
    def run_id(self) -> str:
        return run_id(self.scenario, self.overrides)


@dataclass
class SweepSpec:
    """A scenario, its grid axes, compared variants and seeds."""

    scenario: str
    axes: list[Axis] = field(default_factory=list)
    variants: list[Variant] = field(default_factory=lambda: [Variant("default")])
    seeds: int = 1
    base_overrides: tuple[str, ...] = ()  # applied to every run, before the axes
    # 1-D grids: stop walking a direction after this many consecutive values with no success
    # (module docstring); 0: run the whole grid.
    stop_after_failures: int = 0

    def runs(self) -> list[RunSpec]:
        """Every run, variant-major, then grid points (first axis slowest), then seeds."""
        out = []
        points = list(itertools.product(*[a.values for a in self.axes]))
        for variant in self.variants:
            for point in points:
                for seed in range(self.seeds):
                    ov = list(self.base_overrides) + list(variant.overrides)
                    for axis, value in zip(self.axes, point, strict=True):
                        ov += axis.overrides(value)
                    if seed:
                        ov.append(f"sim.seed={seed}")
                    out.append(RunSpec(self.scenario, tuple(ov), variant.name, point, seed))
        return out

    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "axes": [{"key": a.key, "values": list(a.values)} for a in self.axes],
            "variants": [{"name": v.name, "overrides": list(v.overrides)} for v in self.variants],
            "seeds": self.seeds,
            "base_overrides": list(self.base_overrides),
            "stop_after_failures": self.stop_after_failures,
        }

    @classmethod
    def from_dict(cls, d: dict) -> SweepSpec:
        return cls(scenario=d["scenario"],
                   axes=[Axis(a["key"], tuple(a["values"])) for a in d["axes"]],
                   variants=[Variant(v["name"], tuple(v["overrides"])) for v in d["variants"]],
                   seeds=int(d["seeds"]), base_overrides=tuple(d.get("base_overrides", ())),
                   stop_after_failures=int(d.get("stop_after_failures", 0)))

    def validate(self) -> None:
        """Load (not simulate) every run's scenario: a wrong key or value raises ConfigError
        naming it before anything runs."""
        if self.seeds < 1:
            raise ConfigError(f"--seeds {self.seeds}: must be >= 1")
        if self.stop_after_failures < 0:
            raise ConfigError(f"stop_after_failures {self.stop_after_failures}: must be >= 0")
        if self.stop_after_failures and len(self.axes) != 1:
            raise ConfigError("stop_after_failures applies to 1-D grids only "
                              f"({len(self.axes)} axes given)")
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ConfigError(f"compared variants have repeated names: {names}")
        checked = set()
        for spec in self.runs():
            if spec.overrides in checked:
                continue
            checked.add(spec.overrides)
            try:
                validate_overrides(spec.scenario, spec.overrides)
            except ConfigError as e:
                raise ConfigError(f"sweep of {spec.scenario} ({spec.variant}, "
                                  f"{' '.join(spec.overrides)}): {e}") from None


def adaptive_plan(spec: SweepSpec, records: dict[str, dict]
                  ) -> tuple[list[RunSpec], set[str]]:
    """The outward walk of an adaptive 1-D sweep (module docstring) given the records so far:
    (the runs to do next, the run ids the stop rule leaves out). Without a stop rule: (every
    run without a record, no pruned run). A value counts as failed when every seed has a
    record and none succeeded (status "ok")."""
    runs = spec.runs()
    if not spec.stop_after_failures:
        return [r for r in runs if r.run_id not in records], set()
    values = sorted(spec.axes[0].values)
    i0 = min(range(len(values)), key=lambda i: abs(values[i]))
    todo: list[RunSpec] = []
    pruned: set[str] = set()
    for variant in spec.variants:
        at = {v: [r for r in runs if r.variant == variant.name and r.point[0] == v]
              for v in values}

        def missing(v):
            return [r for r in at[v] if r.run_id not in records]  # noqa: B023

        todo += missing(values[i0])
        for step in (-1, 1):
            failed = 0
            i = i0 + step
            while 0 <= i < len(values):
                if missing(values[i]):
                    todo += missing(values[i])
                    break
                ok = sum(records[r.run_id].get("status") == "ok" for r in at[values[i]])
                failed = failed + 1 if ok == 0 else 0
                i += step
                if failed >= spec.stop_after_failures:
                    while 0 <= i < len(values):
                        pruned |= {r.run_id for r in at[values[i]]}
                        i += step
    return todo, pruned


def _number(text: str, what: str) -> int | float:
    try:
        value = typed_yaml.load(text)
    except yaml.YAMLError:
        value = None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"--grid {what}: {text!r} is not a number")
    if not math.isfinite(value):
        raise ConfigError(f"--grid {what}: {text!r} is not a finite number")
    return value


def parse_grid(text: str) -> Axis:
    """`key=start:stop:step` (stop included) or `key=v1,v2,...` -> Axis. ConfigError when
    malformed (no '=', not numbers, step <= 0, stop < start, more than 10000 values)."""
    key, sep, rhs = text.partition("=")
    key = key.strip()
    if not sep or not key or not rhs.strip():
        raise ConfigError(f"--grid {text!r}: expected key=start:stop:step or key=v1,v2,...")
    rhs = rhs.strip()
    if ":" in rhs:
        parts = rhs.split(":")
        if len(parts) != 3:
            raise ConfigError(f"--grid {text!r}: expected key=start:stop:step")
        start, stop, step = (_number(p.strip(), text) for p in parts)
        if not step > 0:
            raise ConfigError(f"--grid {text!r}: step must be > 0")
        if stop < start:
            raise ConfigError(f"--grid {text!r}: stop {stop} is below start {start}")
        n = int((stop - start) / step + 1e-9) + 1
        if n > 10000:
            raise ConfigError(f"--grid {text!r}: {n} values (at most 10000)")
        integral = all(isinstance(v, int) for v in (start, stop, step))
        values = tuple(start + i * step if integral else round(start + i * step, 10)
                       for i in range(n))
    else:
        values = tuple(_number(p.strip(), text) for p in rhs.split(","))
        if len(set(values)) != len(values):
            raise ConfigError(f"--grid {text!r}: repeated values")
    return Axis(key, values)


def parse_compare(text: str) -> list[Variant]:
    """`key=v1,v2,...` -> one Variant per value (YAML values), named `key=v`."""
    key, sep, rhs = text.partition("=")
    key = key.strip()
    values = [v.strip() for v in rhs.split(",")] if sep else []
    if not key or not values or any(not v for v in values):
        raise ConfigError(f"--compare {text!r}: expected key=v1,v2,...")
    if len(set(values)) != len(values):
        raise ConfigError(f"--compare {text!r}: repeated values")
    return [Variant(f"{key}={v}", (f"{key}={v}",)) for v in values]


def _fmt_value(value) -> str:
    if isinstance(value, float):
        return repr(float(round(value, 10)))
    return json.dumps(value)


def axis_overrides(key: str, value) -> list[str]:
    """Scenario overrides that set one axis value."""
    if key == PUSH_X:
        return [f'pushes=[{{"force": [{_fmt_value(float(value))}, 0.0, 0.0]}}]']
    return [f"{key}={_fmt_value(value)}"]


def run_id(scenario: str, overrides: Iterable[str]) -> str:
    """Stable name of a run: sha256 of the scenario name and the override strings."""
    text = json.dumps({"scenario": scenario, "overrides": list(overrides)})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def validate_overrides(scenario: str, overrides: Iterable[str]):
    """Load the scenario with the overrides and build its scene description (catches unknown
    scene parameters too); ConfigError on any problem."""
    from mcc_drake.models.scenes import make_scene
    from mcc_drake.scenario import load_scenario

    s = load_scenario(scenario, list(overrides))
    make_scene(s.scene, s.scene_parameters())
    return s
