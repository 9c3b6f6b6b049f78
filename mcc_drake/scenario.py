"""The typed Scenario: everything one run needs, loaded from YAML and overridable by `--set`.

A scenario file (mcc_drake/scenarios/<name>.yaml) names a motion file, a scene and its
parameters, the simulation and controller options and the disturbances. Every field below has
a comment with its unit; values are validated when the Scenario is built, before any
simulation starts, and a bad value raises ConfigError naming the key.
"""

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed

from mcc_drake import typed_yaml
from mcc_drake.analysis.metrics import FallCriteria
from mcc_drake.control.centroidal_mpc import CentroidalMpcConfig
from mcc_drake.control.damping import DampingConfig
from mcc_drake.control.distribution import WrenchDistributorConfig
from mcc_drake.control.disturbance_observer import DisturbanceObserverConfig
from mcc_drake.control.ik import WholeBodyIkConfig
from mcc_drake.control.sheet_health import SheetHealthConfig
from mcc_drake.control.stabilizer import StabilizerConfig
from mcc_drake.control.tactile import RegionUpdateConfig
from mcc_drake.errors import ConfigError
from mcc_drake.systems.contact_estimator import ContactEstimatorConfig
from mcc_drake.systems.state_estimator import StateEstimatorConfig
from mcc_drake.systems.tactile_array import TactileArrayConfig

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
MOTION_DIR = Path(__file__).resolve().parent / "models" / "motions"

BACKENDS = ("mujoco", "drake")


@dataclass
class Push:
    """A timed external force on a robot body (a disturbance)."""

    # Robot body (link) name the force acts on, e.g. "PELVIS_S".
    body: str = "PELVIS_S"
    # Start time [s]; a negative value means "at the start of the final balancing phase".
    start: float = -1.0
    # Duration [s], > 0.
    duration: float = 1.0
    # Force in the world frame [N].
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Application point in the body frame [m].
    point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


_DRAKE_APPROXIMATIONS = ("sap", "lagged", "similar")


@dataclass
class DrakeContactOptions:
    """Hydroelastic contact of the Drake backend (sim.backend = "drake"), sim/drake_robot.py.

    The robot's tactile-sheet links and feet get a compliant hydroelastic "skin": Drake's
    pressure field of a compliant primitive rises linearly from 0 at the surface to the
    hydroelastic modulus at the geometry's medial axis (depth h = smallest half extent of a
    box, radius of a capsule or sphere). The modulus is set to skin_modulus * h /
    skin_thickness, so that near the surface p = skin_modulus * (penetration / skin_thickness),
    the pressure of a soft skin layer of that thickness. The environment is rigid hydroelastic.
    """

    # Elastic modulus of the soft skin [Pa] (pressure per unit compression strain), > 0.
    skin_modulus: float = 1.0e6
    # Thickness of the soft skin [m] (the e-skin is ~5 mm), in (0, 0.05].
    skin_thickness: float = 0.005
    # Hunt-Crossley dissipation of the skin [s/m], >= 0.
    dissipation: float = 5.0
    # Robot-environment friction coefficient; 0 keeps the scene's coefficients (the same
    # values as the MuJoCo backend), > 0 overrides every robot-environment pair, < 2.
    friction: float = 0.0
    # Skin on every robot collision geometry (true) or on the sheet links and feet only
    # (false: the other links keep the URDF's compliant properties).
    skin_everywhere: bool = False
    # MultibodyPlant discrete contact approximation: "sap" (the reference), "lagged" or
    # "similar" (README "Backends": lagged is cheaper standing, slower in the knee run).
    approximation: str = "sap"

    def __post_init__(self) -> None:
        if not self.skin_modulus > 0.0:
            raise ConfigError(f"DrakeContactOptions.skin_modulus = {self.skin_modulus}: "
                              "must be > 0 [Pa]")
        if not 0.0 < self.skin_thickness <= 0.05:
            raise ConfigError(f"DrakeContactOptions.skin_thickness = {self.skin_thickness}: "
                              "allowed range (0, 0.05] m")
        if not self.dissipation >= 0.0:
            raise ConfigError(f"DrakeContactOptions.dissipation = {self.dissipation}: "
                              "must be >= 0 [s/m]")
        if not 0.0 <= self.friction < 2.0:
            raise ConfigError(f"DrakeContactOptions.friction = {self.friction}: "
                              "allowed range [0, 2) (0: the scene's values)")
        if self.approximation not in _DRAKE_APPROXIMATIONS:
            raise ConfigError(f"DrakeContactOptions.approximation = {self.approximation!r}: "
                              f"allowed {', '.join(_DRAKE_APPROXIMATIONS)}")


@dataclass
class SimOptions:
    """Physics-side options."""

    # Physics backend: "mujoco" or "drake".
    backend: str = "mujoco"
    # Physics step [s].
    timestep: float = 0.001
    # Standard deviation of the gyro noise [rad/s].
    gyro_noise: float = 0.001
    # Constant gyro bias per axis [rad/s].
    gyro_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Standard deviation of the accelerometer noise [m/s^2].
    accel_noise: float = 0.02
    # Standard deviation of the tactile cell noise [N].
    tactile_noise: float = 0.1
    # Tactile cells that always read zero, as "sheet:index" strings.
    dead_cells: list[str] = field(default_factory=list)
    # Tactile cells frozen at one raw reading whatever the load ("sheet:index").
    stuck_cells: list[str] = field(default_factory=list)
    # Tactile cells with an additive force bias of `tactile_bias` newtons ("sheet:index").
    biased_cells: list[str] = field(default_factory=list)
    # Force bias of the `biased_cells` [N] (any sign).
    tactile_bias: float = 0.0
    # Per-cell tactile gain error: each cell's gain is drawn once per run (from sim.seed)
    # uniformly in [1 - e, 1 + e]; e in [0, 0.9] (0.2 = +-20 %).
    tactile_gain_error: float = 0.0
    # Random seed of every simulated sensor noise.
    seed: int = 0
    # Drake backend only: hydroelastic skin and friction (see DrakeContactOptions).
    drake: DrakeContactOptions = field(default_factory=DrakeContactOptions)


@dataclass
class TactileOptions:
    """The tactile sheets' stages: TactileArray (calibration, fault masking) and
    ContactEstimator (contact threshold, region), the same settings for every sheet."""

    # Raw intensity -> force, fault detection, neighbour radius, systems/tactile_array.py.
    array: TactileArrayConfig = field(default_factory=TactileArrayConfig)
    # Contact threshold per cell [N] (3 N in the paper) and region margin,
    # systems/contact_estimator.py.
    contact: ContactEstimatorConfig = field(default_factory=ContactEstimatorConfig)
    # The sheets' balance check, tare and fallback when degraded (issue 14),
    # control/sheet_health.py.
    health: SheetHealthConfig = field(default_factory=SheetHealthConfig)


@dataclass
class ControllerOptions:
    """Controller-side options: the paper's ablation switch, the control period, then one
    config per stage in the order of the pipeline (each validated by its own dataclass; see
    the stage's module for fields and units). Every leaf is settable with
    `--set controller.<stage>.<key>=VALUE`; `mcc-drake run --print-config` shows them all."""

    # Use any tactile data at all (CLI --no-tactile: false). False is the paper's "without
    # tactile feedback" condition: no tactile force feedback, no contact-region update and no
    # touch-down detection from the sheets, whatever tactile_feedback and region.mode say.
    use_tactile: bool = True
    # Use the tactile sheets' measured wrenches in damping control ("tactile feedback"; CLI
    # --no-tactile-feedback: false); false zeroes K_f on the tactile limbs (damping.gains stay
    # as written).
    tactile_feedback: bool = True
    # Control period [s]: every stage of the controller (and the robot's sensor sample and
    # command) runs at it. The only place it is set.
    control_period: float = 0.005
    # The MPC's DDP computed ahead in a worker thread between ticks (auto | on | off;
    # systems/centroidal_mpc.py prefetch): the same plan bit for bit, off the tick's critical
    # path. auto: on for a real robot (--hardware, where the period's idle time hosts it),
    # off in simulation (a sweep's workers already fill the cores).
    mpc_prefetch: str = "auto"
    # Tactile sheets: calibration, faults, contact threshold (eq. 11).
    tactile: TactileOptions = field(default_factory=TactileOptions)
    # When the tactile contact region replaces the planned polygon (mode off | once |
    # continuous) and from when: region.start_time is on the scenario clock (simulation time,
    # the clock of controller_start and duration), control/tactile.py RegionUpdateConfig.
    region: RegionUpdateConfig = field(default_factory=RegionUpdateConfig)
    # State estimator: IMU EKF noise, loop-delay prediction, systems/state_estimator.py.
    estimator: StateEstimatorConfig = field(default_factory=StateEstimatorConfig)
    # Centroidal MPC / preview control (eq. 2-4) and its horizon (also that of the contact
    # sequence), control/centroidal_mpc.py.
    mpc: CentroidalMpcConfig = field(default_factory=CentroidalMpcConfig)
    # Centroidal stabilizer gains (eq. 5-6), control/stabilizer.py.
    stabilizer: StabilizerConfig = field(default_factory=StabilizerConfig)
    # External-force estimate the stabilizer asks the contacts to carry (an addition to the
    # paper), control/disturbance_observer.py.
    disturbance: DisturbanceObserverConfig = field(default_factory=DisturbanceObserverConfig)
    # Wrench distribution QP (eq. 7), control/distribution.py.
    distribution: WrenchDistributorConfig = field(default_factory=WrenchDistributorConfig)
    # Damping control (eq. 9-10): per limb kind gains (Table II, tactile limbs), gain ramp,
    # wrench filter, control/damping.py.
    damping: DampingConfig = field(default_factory=DampingConfig)
    # Whole-body IK weights and gains, control/ik.py.
    ik: WholeBodyIkConfig = field(default_factory=WholeBodyIkConfig)

    def __post_init__(self) -> None:
        if self.mpc_prefetch not in ("auto", "on", "off"):
            raise ConfigError(f"controller.mpc_prefetch = {self.mpc_prefetch!r}: must be "
                              "auto, on or off")


@dataclass
class Scenario:
    """One run: motion, scene, options and disturbances."""

    # Scenario name (the file's stem), e.g. "knee-contact".
    name: str = ""
    # One-line description shown by `mcc-drake list`.
    description: str = ""
    # Motion file name in mcc_drake/models/motions/ (or an absolute path).
    motion: str = ""
    # Scene name: flat, elbow-wall, knee-contact, sitting.
    scene: str = "flat"
    # Scene parameters overriding the scene's defaults (names as in models/scenes.py) [SI].
    scene_params: dict[str, float] = field(default_factory=dict)
    # Vector-valued scene parameters (e.g. board_size, hinge_xy of the sitting scene) [SI].
    scene_vectors: dict[str, list[float]] = field(default_factory=dict)
    # Simulated duration [s], > 0.
    duration: float = 10.0
    # Start of the final balancing phase [s] (a push without a time happens here).
    balance_phase_start: float = 0.0
    # Controller start: before it the servos hold the initial posture (settling) [s].
    controller_start: float = 0.0
    sim: SimOptions = field(default_factory=SimOptions)
    controller: ControllerOptions = field(default_factory=ControllerOptions)
    fall: FallCriteria = field(default_factory=FallCriteria)
    # Timed external forces.
    pushes: list[Push] = field(default_factory=list)

    def scene_parameters(self) -> dict:
        """scene_params and scene_vectors merged: the keyword arguments of the scene."""
        return {**self.scene_params, **{k: list(v) for k, v in self.scene_vectors.items()}}

    def motion_path(self) -> Path:
        p = Path(self.motion)
        return p if p.is_absolute() else MOTION_DIR / p

    def push_times(self) -> list[tuple[float, float]]:
        """(start, end) [s] of every push, with the default start resolved."""
        return [(self._push_start(p), self._push_start(p) + p.duration) for p in self.pushes]

    def _push_start(self, p: Push) -> float:
        return p.start if p.start >= 0.0 else self.balance_phase_start


def tactile_cells(key: str, items: list[str]) -> dict[str, list[int]]:
    """{"sheet": [indices]} from "sheet:index" strings (sim.dead_cells etc.), each checked
    against the sheets of models/tactile_layout.py; ConfigError naming the entry."""
    from mcc_drake.models.tactile_layout import TACTILE_SHEETS

    out: dict[str, list[int]] = {}
    for item in items:
        sheet, _, index = str(item).partition(":")
        if sheet not in TACTILE_SHEETS or not index.strip().isdigit():
            raise ConfigError(f"{key} entry {item!r}: expected 'sheet:index' with sheet one of "
                              f"{', '.join(TACTILE_SHEETS)}")
        n = TACTILE_SHEETS[sheet].num_cells
        if not 0 <= int(index) < n:
            raise ConfigError(f"{key} entry {item!r}: sheet {sheet!r} has cells 0..{n - 1}")
        out.setdefault(sheet, []).append(int(index))
    return out


def validate(s: Scenario, origin=None) -> Scenario:
    """Check every field's range; raise ConfigError naming the key and, through
    `origin(key)`, where its value came from (default: the scenario's name)."""
    from mcc_drake.validation import check_scenario, located

    origin = origin or (lambda key: f"scenario {s.name!r}")

    def need(ok: bool, key: str, allowed: str, value: object) -> None:
        if not ok:
            raise ConfigError(f"{located(origin, key, value)}: allowed {allowed}")

    check_scenario(s, origin)  # finite everywhere, times, pushes, sensors, cells
    need(s.sim.backend in BACKENDS, "sim.backend", f"one of {BACKENDS}", s.sim.backend)
    need(0 < s.sim.timestep <= 0.01, "sim.timestep", "in (0, 0.01] s", s.sim.timestep)
    need(0.0 <= s.sim.tactile_gain_error <= 0.9, "sim.tactile_gain_error", "in [0, 0.9]",
         s.sim.tactile_gain_error)
    need(abs(s.sim.tactile_bias) < 1e3, "sim.tactile_bias", "|bias| < 1000 N", s.sim.tactile_bias)
    for key in ("dead_cells", "stuck_cells", "biased_cells"):
        tactile_cells(f"{origin(f'sim.{key}')}: sim.{key}", getattr(s.sim, key))
    c = s.controller
    need(0 < c.control_period <= 0.05, "controller.control_period", "in (0, 0.05] s",
         c.control_period)
    ratio = c.control_period / s.sim.timestep
    need(abs(ratio - round(ratio)) < 1e-9, "controller.control_period",
         "a multiple of sim.timestep", c.control_period)
    need(c.damping.gain_ramp_time >= c.control_period, "controller.damping.gain_ramp_time",
         ">= controller.control_period", c.damping.gain_ramp_time)
    if s.motion:
        need(s.motion_path().is_file(), "motion", "an existing motion file", s.motion)
    return s


class _Origin:
    """Where a key's value came from: the `--set` argument that set it (or its label, e.g.
    `--push`), else the scenario file."""

    def __init__(self, source: str, overridden: dict[str, str]) -> None:
        self.source = source
        self.overridden = overridden  # dotted key -> label

    def __call__(self, key: str) -> str:
        plain = key.replace("[", ".[")
        for k, label in self.overridden.items():
            if plain == k or plain.startswith(k + ".") or k.startswith(plain + "."):
                return label
        return self.source


def available_scenarios() -> dict[str, Path]:
    """Scenario name -> file, for every file in mcc_drake/scenarios/."""
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def _parse_value(text: str) -> object:
    try:
        return typed_yaml.load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"--set value {text!r} is not valid YAML: {e}") from None


def _field_type(cls: type, name: str) -> object:
    hints = typing.get_type_hints(cls)
    return hints.get(name)


def apply_override(data: dict, key: str, text: str) -> None:
    """Set `key` (dotted, e.g. controller.tactile_feedback) in the raw scenario dict, checking
    the key against the Scenario schema so that a typo fails with a clear message."""
    parts = key.split(".")
    cls: object = Scenario
    node = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if dataclasses.is_dataclass(cls):
            names = [f.name for f in dataclasses.fields(cls)]
            if part not in names:
                raise ConfigError(
                    f"--set {key}: unknown key {part!r} (known: {', '.join(names)})")
            cls = _field_type(cls, part)
        elif typing.get_origin(cls) is dict:
            cls = typing.get_args(cls)[1]
        else:
            raise ConfigError(f"--set {key}: {'.'.join(parts[:i])} has no sub-keys")
        if last:
            node[part] = _parse_value(text)
        else:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {key}: {part} is not a mapping")


#: Other names of scenarios (the paper's experiment names).
SCENARIO_ALIASES = {"elbow-wall-walk": "elbow-wall"}


def load_scenario(name_or_path: str, overrides: list[str] | tuple[str, ...] = (), *,
                  labels: dict[str, str] | None = None) -> Scenario:
    """Load a scenario by name (see available_scenarios) or path, apply `key=value` overrides,
    and validate. Raises ConfigError with the key and where its value came from (the file or
    the `--set` argument; `labels`: dotted key -> the name shown for an override made by
    another option, e.g. {"pushes": "--push"}) on any problem. An empty file or one without
    a motion is refused."""
    name_or_path = SCENARIO_ALIASES.get(name_or_path, name_or_path)
    path = Path(name_or_path)
    if not path.suffix:
        known = available_scenarios()
        if name_or_path not in known:
            raise ConfigError(
                f"unknown scenario {name_or_path!r} (known: {', '.join(known) or 'none'})")
        path = known[name_or_path]
    if not path.is_file():
        raise ConfigError(f"scenario file {path} does not exist")
    try:
        data = typed_yaml.load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    if not data:
        raise ConfigError(f"{path}: the scenario file is empty (it needs at least a motion, "
                          "e.g. `motion: knee_contact.yaml`)")
    data.setdefault("name", path.stem)
    overridden: dict[str, str] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, text = (part.strip() for part in item.split("=", 1))
        if key.startswith("scene."):  # shorthand: scene.NAME is a scene parameter
            table = "scene_vectors" if text.startswith("[") else "scene_params"
            key = f"{table}.{key[len('scene.'):]}"
        apply_override(data, key, text)
        overridden[key] = (labels or {}).get(key, "--set")
    if not data.get("motion"):
        raise ConfigError(f"{path}: no motion (add e.g. `motion: knee_contact.yaml`; the "
                          f"motion files are in {MOTION_DIR})")
    return scenario_from_dict(data, source=str(path), origin=_Origin(str(path), overridden))


def scenario_from_dict(data: dict, *, source: str = "<dict>", origin=None) -> Scenario:
    """Typed load of a raw dict (typed_yaml.read_typed: types, keys, finite numbers, every
    stage's own checks), then validate(). origin: key -> where its value came from (default:
    `source` for every key)."""
    origin = origin or (lambda key: source)
    return validate(typed_yaml.read_typed(data, Scenario, origin), origin)


def scenario_to_yaml(scenario: Scenario) -> str:
    """The resolved scenario, every key with its value (defaults included), as YAML that
    `scenario_from_dict` reads back to the same Scenario (`mcc-drake run --print-config`)."""
    return yaml_dump_typed(scenario)
