"""Scenario validation in one place: every value finite and within its physical range.

`check_scenario(s, origin)` runs two passes over a loaded Scenario and raises ConfigError on the
first problem, one line naming the key and where its value came from (`origin(key)`: the
`--set` argument or the scenario file):

1. A generic walk over the whole dataclass tree (every section, also keys added later): every
   float is finite, element-wise in lists and in the values of mappings (scene_params).
2. Range checks of the top-level, `sim` and `pushes` keys, with the bounds below (times
   >= 0, an explicit push start within the run, forces within PUSH_MAX_FORCE, noise within
   the sensor's plausible range, tactile cells against their sheet). No controller key is
   checked by name here: the controller's sections validate their own ranges in their
   config dataclasses (run by their constructors in typed_yaml.read_typed); pass 1 checks
   their numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from mcc_drake.errors import ConfigError

#: Longest simulated run [s] (one hour: the longest scenario is 34 s).
MAX_DURATION = 3600.0
#: Largest push force [N]: about 3.3 x the robot's weight (62 kg); more is no disturbance a
#: balance controller can answer, only a way to throw the robot.
PUSH_MAX_FORCE = 2000.0
#: Largest distance of a push's application point from its body's origin [m].
PUSH_MAX_POINT = 1.0
#: Plausible sensor noise bounds (standard deviations, bias per axis).
MAX_GYRO_NOISE = 1.0  # [rad/s]
MAX_GYRO_BIAS = 1.0  # [rad/s]
MAX_ACCEL_NOISE = 50.0  # [m/s^2]
MAX_TACTILE_NOISE = 50.0  # [N]
MAX_SEED = 2**32 - 1  # numpy's seed range

Origin = Callable[[str], str]


def located(origin: Origin, key: str, value: object) -> str:
    """`--set KEY=VALUE` or `FILE: KEY=VALUE`: the key, its value and where it came from."""
    where = origin(key)
    return f"{where} {key}={_show(value)}" if where.startswith("--") else \
        f"{where}: {key}={_show(value)}"


def _fail(origin: Origin, key: str, value: object, allowed: str) -> None:
    raise ConfigError(f"{located(origin, key, value)}: {allowed}")


def _show(value: object) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if value != value else
                                                         ("inf" if value > 0 else "-inf"))
    return repr(value)


def check_finite(obj: object, origin: Origin, key: str = "") -> None:
    """Every float of the dataclass tree `obj` is finite (lists element-wise, mapping values)."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            check_finite(getattr(obj, f.name), origin, f"{key}.{f.name}" if key else f.name)
    elif isinstance(obj, (list, tuple)):
        for i, item in enumerate(obj):
            check_finite(item, origin, f"{key}[{i}]")
    elif isinstance(obj, dict):
        for k, item in obj.items():
            check_finite(item, origin, f"{key}.{k}")
    elif isinstance(obj, float) and not math.isfinite(obj):
        _fail(origin, key, obj, "not a finite number")


def check_scenario(s, origin: Origin) -> None:
    """Both passes (module docstring) on the Scenario `s`."""
    check_finite(s, origin)

    def need(ok: bool, key: str, value: object, allowed: str) -> None:
        if not ok:
            _fail(origin, key, value, allowed)

    need(0 < s.duration <= MAX_DURATION, "duration", s.duration,
         f"allowed (0, {MAX_DURATION:g}] s")
    need(s.balance_phase_start >= 0, "balance_phase_start", s.balance_phase_start, "allowed >= 0 s")
    need(s.controller_start >= 0, "controller_start", s.controller_start, "allowed >= 0 s")
    _check_sim(s.sim, need)
    for i, p in enumerate(s.pushes):
        _check_push(s, i, p, need)


def _check_sim(sim, need) -> None:
    from mcc_drake.models.tactile_layout import TACTILE_SHEETS

    need(0 <= sim.gyro_noise <= MAX_GYRO_NOISE, "sim.gyro_noise", sim.gyro_noise,
         f"allowed [0, {MAX_GYRO_NOISE:g}] rad/s")
    need(0 <= sim.accel_noise <= MAX_ACCEL_NOISE, "sim.accel_noise", sim.accel_noise,
         f"allowed [0, {MAX_ACCEL_NOISE:g}] m/s^2")
    need(0 <= sim.tactile_noise <= MAX_TACTILE_NOISE, "sim.tactile_noise", sim.tactile_noise,
         f"allowed [0, {MAX_TACTILE_NOISE:g}] N")
    need(len(sim.gyro_bias) == 3, "sim.gyro_bias", sim.gyro_bias, "expected 3 values [rad/s]")
    for i, b in enumerate(sim.gyro_bias):
        need(abs(b) <= MAX_GYRO_BIAS, f"sim.gyro_bias[{i}]", b,
             f"allowed [-{MAX_GYRO_BIAS:g}, {MAX_GYRO_BIAS:g}] rad/s")
    need(0 <= sim.seed <= MAX_SEED, "sim.seed", sim.seed, f"allowed [0, {MAX_SEED}]")
    for i, item in enumerate(sim.dead_cells):
        key = f"sim.dead_cells[{i}]"
        sheet, sep, index = item.partition(":")
        need(bool(sep) and index.isdigit(), key, item, "expected 'sheet:index'")
        need(sheet in TACTILE_SHEETS, key, item,
             f"unknown sheet {sheet!r}; sheets: {', '.join(TACTILE_SHEETS)}")
        n = TACTILE_SHEETS[sheet].num_cells
        need(int(index) < n, key, item, f"sheet {sheet} has cells 0..{n - 1}")


def _check_push(s, i: int, p, need) -> None:
    key = f"pushes[{i}]"
    need(len(p.force) == 3, f"{key}.force", p.force, "expected 3 values [N]")
    need(len(p.point) == 3, f"{key}.point", p.point, "expected 3 values [m]")
    magnitude = math.sqrt(sum(f * f for f in p.force))
    need(magnitude <= PUSH_MAX_FORCE, f"{key}.force", p.force,
         f"at most {PUSH_MAX_FORCE:g} N in magnitude (about 3 x the robot's weight)")
    need(math.sqrt(sum(v * v for v in p.point)) <= PUSH_MAX_POINT, f"{key}.point", p.point,
         f"allowed within {PUSH_MAX_POINT:g} m of the body's origin")
    need(0 < p.duration <= MAX_DURATION, f"{key}.duration", p.duration,
         f"allowed (0, {MAX_DURATION:g}] s")
    # An explicit start lies within the run; the default start (balance_phase_start) may lie
    # beyond a run shortened with --set duration (the push then does not happen, the summary
    # says so).
    if p.start >= 0:
        need(p.start < s.duration, f"{key}.start", p.start,
             f"must be before the end of the run (duration={s.duration:g} s)")
    from mcc_drake.models import jvrc1

    need(p.body in jvrc1.model_tree().links, f"{key}.body", p.body,
         "not a robot link (e.g. PELVIS_S)")
