"""Parameter studies: the study file, validated once into a typed :class:`StudySpec`, and its design.

A study is a named design (a full grid, or seeded random points) over axes -- plant parameters,
excitation (F, frequency), control law and gain, initial conditions, noise seeds -- plus what to
measure at every point (:data:`~tail_studies.measures.MEASURES`). ROS-free; the runner
(:mod:`~tail_studies.runner`) cuts the design into chunks and runs them on Dask.

The file (YAML; ``config/studies/*.yaml`` are the presets)::

    name: basin_17hz                  # names the output folder and the Dask task keys
    description: "..."
    case: {case: parametric, amplitude_g: 3.2, frequency_hz: 17.0}   # CaseConfig fields: the base point
    initial: {strain_ue: [0, 0], velocity_ue_per_s: [0, 0]}          # base initial state (right, left)
    plants:                           # named plant variants (default: {default: {}}, the shipped file)
      default: {}
      perturbed: {file: null, scale: {right.natural_frequency_hz: 1.2}, set: {coupling_per_s2: 90.0}}
    design:
      kind: grid                      # grid (every combination, first axis slowest) | random
      points: 1000                    # random only: how many points
      seed: 0                         # random only: the design's seed
      axes:
        right_strain_ue: {from: -250, to: 250, points: 200}            # grid: from/to/points (+ spacing)
        left_strain_ue: {values: [-700, 0, 700]}                       # any: explicit values
        gain: {low: 1.0e-6, high: 1.0e-3, spacing: log}                # random: low/high (+ spacing)
        seed: {first: 0, count: 500, step: 3}                          # integers
        plant: {values: [default, perturbed]}                          # names of plants
    measures: [attractor_class]       # see study_measures.MEASURES
    simulation: {step_s: 0.002}       # census.SimulationSettings fields
    run: {settle_s: 20, measure_s: 4, pluck_ue: 5, pluck_tail: right}  # fixed-duration measures
    identification: {}                # identification_plan.PlanSettings fields (seed comes from the axis)
    chunk_points: 400                 # points per task

Axes (:data:`AXES`): the :class:`~tail_analysis.modulation.CaseConfig` fields ``case``,
``amplitude_g``, ``frequency_hz``, ``gain``, ``absorber_damping_ratio``, ``absorber_offset_rad_s``;
the initial state ``right_strain_ue``, ``left_strain_ue``, ``right_velocity_ue_per_s``,
``left_velocity_ue_per_s``; ``plant`` (a variant's name); ``plant.<field>`` (a plant parameter, e.g.
``plant.coupling_per_s2``, ``plant.left.linear_damping_per_s``); ``seed`` (the identification plan's
noise seed). Every point of the design is a row of a table (:func:`expand_design`) computed once,
in the client, from the file alone: a point's values -- random ones included -- never depend on
how the study is chunked or scheduled.

Choices where the issue is silent: a grid's first axis varies slowest (``initial_grid``'s order for
``right_strain_ue`` then ``left_strain_ue``); ``spacing: log`` is geometric; a random design draws
every axis independently, uniform (or log-uniform) with ``numpy.random.default_rng(seed)`` in the
order the axes are listed; categorical axes (``case``, ``plant``) draw uniformly from their values.
A bad file gives one :class:`~tail_common.errors.ConfigError` line naming the key and what is
accepted.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import pathlib
from typing import Any, Mapping

import numpy as np
import yaml

from tail_analysis.census import SimulationSettings
from tail_analysis.modulation import CASES, CaseConfig
from tail_common.config import from_mapping, param, validate
from tail_common.errors import ConfigError
from tail_common.parameters import TAILS, PlantParameters, TailParameters, load_plant_parameters
from tail_identification.plan import PlanSettings

from .plants import _apply

__all__ = ["AXES", "CASE_AXES", "INITIAL_AXES", "StudySpec", "Axis", "Design", "PlantVariant", "RunSettings",
           "load_study", "study_from_mapping", "expand_design", "spec_digest", "plant_axis_names"]

#: CaseConfig fields a design may vary.
CASE_AXES = ("case", "amplitude_g", "frequency_hz", "gain", "absorber_damping_ratio", "absorber_offset_rad_s")
#: Initial-state axes (the tails' (u, u') at t = 0).
INITIAL_AXES = ("right_strain_ue", "left_strain_ue", "right_velocity_ue_per_s", "left_velocity_ue_per_s")
#: Categorical axes (values are names, not numbers).
CATEGORICAL_AXES = ("case", "plant")


def plant_axis_names() -> tuple[str, ...]:
    """``plant.<field>`` axis names: every numeric plant parameter."""
    tail_fields = [f.name for f in dataclasses.fields(TailParameters)]
    top = [f.name for f in dataclasses.fields(PlantParameters) if f.name not in TAILS]
    return tuple([f"plant.{t}.{f}" for t in TAILS for f in tail_fields] + [f"plant.{f}" for f in top])


#: Every axis a design accepts.
AXES = CASE_AXES + INITIAL_AXES + ("plant", "seed") + plant_axis_names()
_TOP_KEYS = ("name", "description", "case", "initial", "plants", "design", "measures", "simulation", "run",
             "identification", "chunk_points")


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """Fixed-duration runs (steady amplitude, settling time, voltage, power, suppression)."""

    settle_s: float = param(20.0, description="integrate this long before the measure window", unit="s", gt=0.0)
    measure_s: float = param(4.0, description="steady-state window: amplitudes, peak voltage, mean power", unit="s",
                             gt=0.0)
    pluck_ue: float = param(5.0, description="added to the plucked tail's initial strain (a tail at rest under "
                                             "parametric excitation stays there)", unit="ue")
    pluck_tail: str = param("right", description="the tail plucked", choices=TAILS)
    settling_tolerance: float = param(0.1, description="settling time: the amplitude stays within this fraction "
                                                       "of its final value", gt=0.0, lt=1.0)
    voltage_limit_v: float = param(200.0, description="actuator authority: PZT drive limit the peak voltage is "
                                                      "compared with (tail_controllers' safety.voltage_limit_v)",
                                   unit="V", gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class PlantVariant:
    """A plant: a parameter file (default: the shipped one), some fields scaled, some set."""

    file: str | None
    scale: tuple[tuple[str, float], ...]
    set: tuple[tuple[str, float], ...]

    def parameters(self) -> PlantParameters:
        """The PlantParameters of this variant (validated; read once per process)."""
        return _variant_parameters(self)


@functools.lru_cache(maxsize=32)
def _variant_parameters(variant: PlantVariant) -> PlantParameters:
    return _apply(load_plant_parameters(variant.file), dict(variant.scale), dict(variant.set))


@dataclasses.dataclass(frozen=True)
class Axis:
    """One design axis: its name and either its values (grid) or its random range."""

    name: str
    values: tuple = ()            # grid / explicit values (floats, ints or names)
    low: float = math.nan         # random: range
    high: float = math.nan
    log: bool = False

    @property
    def categorical(self) -> bool:
        """True for axes whose values are names."""
        return self.name in CATEGORICAL_AXES

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` random values (a random design)."""
        if self.values:
            return np.asarray(self.values, dtype=object if self.categorical else None)[rng.integers(len(self.values),
                                                                                                    size=n)]
        if self.log:
            return np.exp(rng.uniform(math.log(self.low), math.log(self.high), size=n))
        return rng.uniform(self.low, self.high, size=n)


@dataclasses.dataclass(frozen=True)
class Design:
    """Grid or random design over the axes."""

    kind: str
    axes: tuple[Axis, ...]
    points: int = 0
    seed: int = 0


@dataclasses.dataclass(frozen=True)
class StudySpec:
    """A validated study (module docstring). ``source`` is the mapping it was built from."""

    name: str
    description: str
    case: CaseConfig
    initial_strain_ue: tuple[float, float]
    initial_velocity_ue_per_s: tuple[float, float]
    plants: tuple[tuple[str, PlantVariant], ...]
    design: Design
    measures: tuple[str, ...]
    simulation: SimulationSettings
    run: RunSettings
    identification: PlanSettings
    chunk_points: int
    source: Mapping[str, Any] = dataclasses.field(compare=False, repr=False)

    @property
    def engine(self) -> str:
        """``'ode'`` (the batch engine) or ``'identification'`` (the rig simulator and the pipeline)."""
        from .measures import engine_of

        return engine_of(self.measures)

    def plant(self, name: str) -> PlantParameters:
        """The PlantParameters of variant ``name``."""
        return dict(self.plants)[name].parameters()

    def chunks(self, n_points: int) -> list[range]:
        """Point-index ranges of the tasks, in order."""
        return [range(lo, min(n_points, lo + self.chunk_points)) for lo in range(0, n_points, self.chunk_points)]


def _where(key: str) -> str:
    return f"study key {key}"


def _mapping(value: Any, key: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(f"{_where(key)} must be a mapping, got {value!r}")
    return value


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{_where(key)} = {value!r} must be a finite number")
    return float(value)


def _pair(value: Any, key: str) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise ConfigError(f"{_where(key)} = {value!r} must be a list [right, left]")
    return (_number(value[0], key), _number(value[1], key))


def _axis(name: str, data: Any, kind: str, plants: tuple[str, ...]) -> Axis:
    key = f"design.axes.{name}"
    if name not in AXES:
        raise ConfigError(f"{_where(key)}: unknown axis {name!r}; accepted: {', '.join(AXES[:13])}, "
                          "plant.<field> (e.g. plant.coupling_per_s2, plant.right.linear_damping_per_s)")
    data = _mapping(data, key)
    forms = {"values": ("values",), "from": ("from", "to", "points", "spacing"), "low": ("low", "high", "spacing"),
             "first": ("first", "count", "step")}
    form = next((f for f in forms if f in data), None)
    if form is None or set(data) - set(forms[form]):
        raise ConfigError(f"{_where(key)} = {dict(data)!r}; accepted: {{values: [...]}}, {{from, to, points, spacing}} "
                          "(grid), {low, high, spacing} (random), {first, count, step} (integers)")
    spacing = data.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise ConfigError(f"{_where(key)}.spacing = {spacing!r}; accepted: linear, log")
    categorical = name in CATEGORICAL_AXES
    if categorical and form != "values":
        raise ConfigError(f"{_where(key)}: {name} is a list of names; accepted: {{values: [...]}}")
    if form == "values":
        values = data["values"]
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"{_where(key)}.values must be a non-empty list")
        if categorical:
            accepted = tuple(CASES) if name == "case" else plants
            bad = [v for v in values if v not in accepted]
            if bad:
                raise ConfigError(f"{_where(key)}.values: {bad[0]!r} is unknown; accepted: {', '.join(accepted)}")
            return Axis(name, tuple(values))
        nums = tuple(_number(v, f"{key}.values") for v in values)
        if name == "seed":
            if not all(v >= 0 and float(v).is_integer() for v in nums):
                raise ConfigError(f"{_where(key)}.values must be integers >= 0")
            nums = tuple(int(v) for v in nums)
        return Axis(name, nums)
    if form == "first":
        first, count, step = data.get("first"), data.get("count"), data.get("step", 1)
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (first, count, step)) or first < 0 \
                or count < 1 or step < 1:
            raise ConfigError(f"{_where(key)} needs integers first >= 0, count >= 1, step >= 1; got {dict(data)!r}")
        return Axis(name, tuple(range(first, first + count * step, step)))
    if name == "seed":
        raise ConfigError(f"{_where(key)}: seeds are integers; accepted: {{first, count, step}} or {{values: [...]}}")
    if form == "from":
        if kind != "grid":
            raise ConfigError(f"{_where(key)}: from/to/points is a grid axis; a random design takes {{low, high}}")
        lo, hi = _number(data.get("from"), f"{key}.from"), _number(data.get("to"), f"{key}.to")
        points = data.get("points")
        if not isinstance(points, int) or isinstance(points, bool) or points < 1:
            raise ConfigError(f"{_where(key)}.points = {points!r} must be an integer >= 1")
        if spacing == "log" and not (lo > 0 and hi > 0):
            raise ConfigError(f"{_where(key)}: log spacing needs from > 0 and to > 0")
        values = np.geomspace(lo, hi, points) if spacing == "log" else np.linspace(lo, hi, points)
        return Axis(name, tuple(float(v) for v in values))
    if kind != "random":
        raise ConfigError(f"{_where(key)}: low/high is a random axis; a grid takes {{from, to, points}} or "
                          "{values: [...]}")
    lo, hi = _number(data.get("low"), f"{key}.low"), _number(data.get("high"), f"{key}.high")
    if not lo < hi or (spacing == "log" and lo <= 0):
        raise ConfigError(f"{_where(key)}: needs low < high (and low > 0 for log spacing); got [{lo:g}, {hi:g}]")
    return Axis(name, (), lo, hi, spacing == "log")


def _plants(data: Any) -> tuple[tuple[str, PlantVariant], ...]:
    data = _mapping(data, "plants") or {"default": {}}
    out = []
    known = set(plant_axis_names())
    for name, variant in data.items():
        key = f"plants.{name}"
        variant = _mapping(variant, key)
        unknown = sorted(set(variant) - {"file", "scale", "set"})
        if unknown:
            raise ConfigError(f"{_where(key)}: unknown key {unknown[0]}; accepted: file, scale, set")
        fields = {}
        for part in ("scale", "set"):
            entries = _mapping(variant.get(part), f"{key}.{part}")
            for field, value in entries.items():
                if f"plant.{field}" not in known:
                    raise ConfigError(f"{_where(f'{key}.{part}')}: unknown plant field {field!r}; accepted: "
                                      f"{', '.join(n[6:] for n in sorted(known))}")
            fields[part] = tuple((f, _number(v, f"{key}.{part}.{f}")) for f, v in entries.items())
        file = variant.get("file")
        if file is not None and not isinstance(file, str):
            raise ConfigError(f"{_where(key)}.file = {file!r} must be a path or null")
        pv = PlantVariant(file, fields["scale"], fields["set"])
        try:
            pv.parameters()
        except ConfigError as err:
            raise ConfigError(f"{_where(key)}: {err}") from None
        out.append((str(name), pv))
    return tuple(out)


def study_from_mapping(data: Mapping[str, Any], *, check_points: bool = True) -> StudySpec:
    """Validate a study mapping (module docstring) into a :class:`StudySpec`; ConfigError on the first bad key.

    ``check_points`` also validates every distinct plant and case of the design (the client does; a
    worker handed a source the client has checked skips it).
    """
    from .measures import MEASURES, engine_of

    if not isinstance(data, Mapping):
        raise ConfigError("a study file must hold a mapping with the keys " + ", ".join(_TOP_KEYS))
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise ConfigError(f"{_where(unknown[0])} is unknown; accepted: {', '.join(_TOP_KEYS)}")
    name = data.get("name")
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-." for c in name):
        raise ConfigError(f"{_where('name')} = {name!r} must be a non-empty word (letters, digits, _ - .)")
    measures = data.get("measures")
    if not isinstance(measures, (list, tuple)) or not measures:
        raise ConfigError(f"{_where('measures')} must be a non-empty list; accepted: {', '.join(MEASURES)}")
    for m in measures:
        if m not in MEASURES:
            raise ConfigError(f"{_where('measures')}: {m!r} is unknown; accepted: {', '.join(MEASURES)}")
    engine = engine_of(tuple(measures))
    plants = _plants(data.get("plants"))
    design_data = _mapping(data.get("design"), "design")
    unknown = sorted(set(design_data) - {"kind", "axes", "points", "seed"})
    if unknown:
        raise ConfigError(f"{_where('design.' + unknown[0])} is unknown; accepted: kind, axes, points, seed")
    kind = design_data.get("kind", "grid")
    if kind not in ("grid", "random"):
        raise ConfigError(f"{_where('design.kind')} = {kind!r}; accepted: grid, random")
    axes_data = _mapping(design_data.get("axes"), "design.axes")
    if not axes_data:
        raise ConfigError(f"{_where('design.axes')} must name at least one axis; accepted: {', '.join(AXES[:13])}, "
                          "plant.<field>")
    axes = tuple(_axis(str(n), a, kind, tuple(n for n, _ in plants)) for n, a in axes_data.items())
    points, seed = design_data.get("points", 0), design_data.get("seed", 0)
    if kind == "random":
        if not isinstance(points, int) or isinstance(points, bool) or points < 1:
            raise ConfigError(f"{_where('design.points')} = {points!r}: a random design needs an integer >= 1")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ConfigError(f"{_where('design.seed')} = {seed!r} must be an integer >= 0")
    elif "points" in design_data:
        raise ConfigError(f"{_where('design.points')}: a grid's size is the product of its axes; remove points")
    names = {a.name for a in axes}
    if engine == "identification":
        allowed = {"seed", "plant"} | {n for n in names if n.startswith("plant.")}
        extra = sorted(names - allowed)
        if extra:
            raise ConfigError(f"{_where('design.axes.' + extra[0])}: the identification measures vary only seed, plant "
                              "and plant.<field>; accepted: seed, plant, plant.<field>")
    elif "seed" in names:
        raise ConfigError(f"{_where('design.axes.seed')}: the ODE measures are noise-free (no seed); accepted axes: "
                          + ", ".join(a for a in AXES[:12] if a != "seed"))
    case_data = dict(_mapping(data.get("case"), "case"))
    if engine == "ode":
        case_data.setdefault("case", "parametric")
        case_data.setdefault("amplitude_g", 0.0)
        case_data.setdefault("frequency_hz", 18.0)
    else:  # unused by the identification engine, kept valid
        case_data = {"case": "parametric", "amplitude_g": 0.0, "frequency_hz": 18.0, **case_data}
    case = from_mapping(CaseConfig, case_data, where="case", require_all=False)
    initial = _mapping(data.get("initial"), "initial")
    unknown = sorted(set(initial) - {"strain_ue", "velocity_ue_per_s"})
    if unknown:
        raise ConfigError(f"{_where('initial.' + unknown[0])} is unknown; accepted: strain_ue, velocity_ue_per_s")
    chunk_points = data.get("chunk_points", 400 if engine == "ode" else 4)
    if not isinstance(chunk_points, int) or isinstance(chunk_points, bool) or chunk_points < 1:
        raise ConfigError(f"{_where('chunk_points')} = {chunk_points!r} must be an integer >= 1")
    spec = StudySpec(
        name=name, description=str(data.get("description", "")), case=case,
        initial_strain_ue=_pair(initial.get("strain_ue", [0.0, 0.0]), "initial.strain_ue"),
        initial_velocity_ue_per_s=_pair(initial.get("velocity_ue_per_s", [0.0, 0.0]), "initial.velocity_ue_per_s"),
        plants=plants, design=Design(kind, axes, int(points), int(seed)), measures=tuple(measures),
        simulation=from_mapping(SimulationSettings, _mapping(data.get("simulation"), "simulation"), where="simulation",
                                require_all=False),
        run=from_mapping(RunSettings, _mapping(data.get("run"), "run"), where="run", require_all=False),
        identification=from_mapping(PlanSettings, _mapping(data.get("identification"), "identification"),
                                    where="identification", require_all=False),
        chunk_points=chunk_points, source=json.loads(json.dumps(dict(data))))
    if check_points:
        _check_points(spec)
    return spec


def _check_points(spec: StudySpec) -> None:
    """Every distinct case and plant of the design must validate (a bad value fails here, not in a task)."""
    from .measures import check_design

    points = expand_design(spec)
    if len(points) == 0:
        raise ConfigError(f"{_where('design')} has no points")
    check_design(spec, points)


def load_study(path: str | pathlib.Path) -> StudySpec:
    """Read and validate a study file; ConfigError (one line, naming the file and the key) on bad input."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"study file {path} does not exist; pass an existing YAML file (or a preset name, --list)")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else "parse error"
        raise ConfigError(f"{path} is not valid YAML ({first}); fix the syntax") from None
    try:
        return study_from_mapping(data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def expand_design(spec: StudySpec):
    """The design as a table (pandas DataFrame): ``point_id`` and one column per axis, in point order."""
    import pandas as pd

    axes = spec.design.axes
    if spec.design.kind == "grid":
        sizes = [len(a.values) for a in axes]
        index = np.indices(sizes).reshape(len(axes), -1)  # first axis slowest
        columns = {a.name: np.asarray(a.values, dtype=object if a.categorical else None)[index[i]]
                   for i, a in enumerate(axes)}
        n = int(np.prod(sizes))
    else:
        rng = np.random.default_rng(spec.design.seed)
        n = spec.design.points
        columns = {a.name: a.draw(rng, n) for a in axes}
    frame = pd.DataFrame({"point_id": np.arange(n, dtype=np.int64), **columns})
    for a in axes:
        if a.categorical:
            frame[a.name] = frame[a.name].astype(str)
    return frame


def spec_digest(spec: StudySpec) -> str:
    """SHA-256 of the study's source mapping as JSON, keys in the file's order: what resuming checks.

    The order of the axes is the grid's order, so it is part of the study.
    """
    return hashlib.sha256(json.dumps(spec.source).encode()).hexdigest()
