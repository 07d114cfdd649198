"""RunSpec (one training run, every hyperparameter resolved) and Suite (a grid of them).

A suite is a YAML file read with ``yaml.safe_load`` (nothing is ever eval'ed)::

    name: paper
    engine: sb3
    seeds: 5                     # seeds 0..4 unless the caller picks others
    schedules:                   # the arms; `initial` comes from each task's clip_range_initial
      constant: {type: constant}
      linear: {type: linear}
      exponential: {type: exponential, alpha: 0.99}
    defaults: {...}              # RunSpec fields for every task
    tasks:
      CartPole-v1: {clip_range_initial: 0.2, n_envs: 8, ...}
    overrides: {...}             # RunSpec fields applied after the task's own (optional)

A suite may say ``extends: paper``: it starts from that suite; ``defaults`` and ``overrides`` are
merged key by key, ``tasks`` (when given) lists the tasks to keep, each merged over the parent's task
of the same id, and every other key replaces the parent's.

Every error names the file and the field (``paper.yaml: tasks.CartPole-v1.n_steps: ...``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    field_serializer,
    field_validator,
    model_validator,
)

from clipdecay.schedules import KLAdaptiveClip, Schedule, ScheduleError, UserSchedule, schedule_from_config

ENGINES: tuple[str, ...] = ("sb3", "jax")
"""The training engines a spec may name; ``clipdecay.engines`` maps each to its module."""
GRID_FIELDS = ("suite", "engine", "env_id", "schedule", "seed")
WRITTEN_WHEN_SET: tuple[str, ...] = ("clip_range_vf", "value_clip_loss", "normalize_reward_reset")
"""RunSpec fields added after runs were committed; ``to_json`` leaves them out at their default."""


class SpecError(ValueError):
    """A suite, a spec or an override that cannot be used; the message names the field."""


class RunSpec(BaseModel):
    """One training run, fully resolved. Field defaults are SB3's PPO defaults.

    The grid coordinates (``suite, engine, env_id, schedule, seed``) name the run directory; the
    rest is the experiment. ``to_json`` is plain JSON so that ``spec.json`` can store and compare it.

    ``clip_range`` (and ``learning_rate`` when it is a mapping) is given as a schedule mapping and held
    as the schedule object it builds (``clipdecay.schedules``), parsed once here; engines use the object,
    and ``to_json`` writes the mapping again (``Schedule.to_config``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    # grid coordinates
    suite: str = Field(min_length=1, description="name of the suite the run belongs to")
    engine: str = Field(default="sb3", description=f"training engine, one of {ENGINES}")
    env_id: str = Field(min_length=1, description="Gymnasium id (Pendulum-v0 and the PyBullet ids included)")
    schedule: str = Field(min_length=1, description="name of the clip-range arm (constant, linear, ...)")
    seed: int = Field(ge=0)

    # the experiment
    clip_range: Schedule | UserSchedule = Field(
        description="clip-range schedule, given as a mapping, e.g. {type: linear, initial: 0.2}"
    )
    total_timesteps: int = Field(default=1_000_000, gt=0)
    n_envs: int = Field(default=1, gt=0)
    n_steps: int = Field(default=2048, gt=0)
    batch_size: int = Field(default=64, gt=1)
    n_epochs: int = Field(default=10, gt=0)
    gamma: float = Field(default=0.99, gt=0, le=1)
    gae_lambda: float = Field(default=0.95, ge=0, le=1)
    learning_rate: float | Schedule | UserSchedule = Field(
        default=3e-4, description="a number, or a schedule given as a mapping"
    )
    ent_coef: float = Field(default=0.0, ge=0)
    vf_coef: float = Field(default=0.5, ge=0)
    clip_range_vf: float | None = Field(
        default=None,
        gt=0,
        description="clip the value prediction to within this of the rollout's (SB3's clip_range_vf); None: none",
    )
    value_clip_loss: Literal["clipped", "max"] = Field(
        default="clipped",
        description="with clip_range_vf, the value loss: clipped, the clipped prediction's alone (SB3); "
        "max, the larger of the clipped and unclipped predictions' (CleanRL, OpenAI Baselines' PPO2)",
    )
    max_grad_norm: float = Field(default=0.5, gt=0)
    normalize_advantage: bool = True
    use_sde: bool = False
    sde_sample_freq: int = Field(default=-1, ge=-1)
    net_arch_pi: list[int] = Field(default_factory=lambda: [64, 64])
    net_arch_vf: list[int] = Field(default_factory=lambda: [64, 64])
    activation: Literal["tanh", "relu"] = "tanh"
    ortho_init: bool = True
    log_std_init: float = 0.0
    normalize_obs: bool = Field(default=False, description="VecNormalize observations")
    normalize_reward: bool = Field(default=False, description="VecNormalize rewards (returns-based scaling)")
    normalize_reward_reset: Literal["episode_end", "termination"] = Field(
        default="episode_end",
        description="where reward scaling's running discounted return restarts: at any episode end (SB3's "
        "VecNormalize), or at a termination and not at a time-limit cut (Gymnasium's NormalizeReward, CleanRL)",
    )
    time_feature: bool = Field(default=False, description="sb3-contrib TimeFeatureWrapper")
    bootstrap_timeouts: bool = Field(
        default=True,
        description="true: bootstrap the value at a time-limit cut (SB3 >= 1.4); false: a cut is terminal (SB3 0.10)",
    )
    eval_freq: int = Field(default=0, ge=0, description="env steps between deterministic evaluations; 0: none")
    eval_episodes: int = Field(default=5, gt=0)
    torch_threads: int = Field(default=1, gt=0)

    @field_validator("engine")
    @classmethod
    def _known_engine(cls, value: str) -> str:
        if value not in ENGINES:
            raise ValueError(f"expected one of {list(ENGINES)}, got {value!r}")
        return value

    @field_validator("env_id")
    @classmethod
    def _known_env(cls, value: str) -> str:
        from clipdecay.registry import check_env_id  # here, not at the top: `import clipdecay` loads no gymnasium

        check_env_id(value)
        return value

    @field_validator("clip_range", mode="plain")
    @classmethod
    def _parse_clip_range(cls, value: Any) -> Schedule | UserSchedule:
        if isinstance(value, (Schedule, UserSchedule)):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"expected a schedule mapping such as {{type: linear, initial: 0.2}}, got {value!r}")
        return _parsed_schedule(value)

    @field_validator("learning_rate", mode="plain")
    @classmethod
    def _parse_learning_rate(cls, value: Any) -> float | Schedule | UserSchedule:
        if isinstance(value, Mapping):
            value = _parsed_schedule(value)
        if isinstance(value, KLAdaptiveClip):
            raise ValueError("kl-adaptive follows the KL with the clip range; it is no learning-rate schedule")
        if isinstance(value, (Schedule, UserSchedule)):
            return value
        try:
            number = _FLOAT.validate_python(value)
        except ValidationError:
            raise ValueError(f"expected a number > 0 or a schedule mapping, got {value!r}") from None
        if not (math.isfinite(number) and number > 0):
            raise ValueError(f"expected a number > 0 or a schedule mapping, got {number!r}")
        return number

    @field_serializer("clip_range", "learning_rate")
    def _schedule_mapping(self, value: float | Schedule | UserSchedule) -> float | dict[str, Any]:
        return value if isinstance(value, float) else value.to_config()

    @field_validator("net_arch_pi", "net_arch_vf")
    @classmethod
    def _positive_layers(cls, value: list[int]) -> list[int]:
        if not value or any(width <= 0 for width in value):
            raise ValueError(f"expected a non-empty list of positive layer widths, got {value!r}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> RunSpec:
        rollout = self.n_steps * self.n_envs
        if self.batch_size > rollout:
            raise ValueError(f"batch_size ({self.batch_size}) is larger than a rollout (n_steps * n_envs = {rollout})")
        if self.value_clip_loss != "clipped" and self.clip_range_vf is None:
            raise ValueError(f"value_clip_loss {self.value_clip_loss!r} needs clip_range_vf (a number)")
        if self.normalize_reward_reset != "episode_end" and not self.normalize_reward:
            raise ValueError(f"normalize_reward_reset {self.normalize_reward_reset!r} needs normalize_reward: true")
        return self

    # --- what engines use ---

    def run_dir(self, out: Path) -> Path:
        """``<out>/<suite>/<engine>/<env_id>/<schedule>/seed_<k>``."""
        return Path(out) / self.suite / self.engine / self.env_id / self.schedule / f"seed_{self.seed}"

    def to_json(self) -> dict[str, Any]:
        """Every field, except those of ``WRITTEN_WHEN_SET`` at their default: a ``spec.json`` written
        before such a field existed stays equal to the spec that reads it today."""
        data = self.model_dump(mode="json")
        for name in WRITTEN_WHEN_SET:
            if data[name] == RunSpec.model_fields[name].default:
                del data[name]
        return data

    def with_overrides(self, overrides: Mapping[str, Any], where: str = "--set") -> RunSpec:
        """A copy with ``overrides`` applied and validated again (``clip_range.alpha`` reaches into a mapping)."""
        return _build_spec({**self.to_json(), **_merge_dotted(self.to_json(), overrides, where)}, where)


_FLOAT = TypeAdapter(float)


def _parsed_schedule(value: Mapping[str, Any]) -> Schedule | UserSchedule:
    """The schedule built from ``value``; a ``ValueError`` naming the field inside it when it cannot be."""
    try:
        return schedule_from_config(value, "schedule")
    except ScheduleError as err:
        raise ValueError(str(err).removeprefix("schedule").removeprefix(": ").removeprefix(".")) from None


def _format_validation_error(err: ValidationError, where: str) -> str:
    parts = []
    for problem in err.errors():
        field = ".".join(str(part) for part in problem["loc"])
        message = problem["msg"].removeprefix("Value error, ")
        if problem["type"] == "extra_forbidden":
            message = f"unknown field (known fields: {', '.join(RunSpec.model_fields)})"
        elif "input" in problem and problem["type"] not in ("missing", "value_error"):
            message += f" (got {problem['input']!r})"
        joiner = " " if where.startswith("--") else "."  # "--set n_steps: ..." / "paper.yaml: tasks.X.n_steps: ..."
        parts.append(f"{where}{joiner}{field}: {message}" if field else f"{where}: {message}")
    return "; ".join(parts)


def _build_spec(fields: Mapping[str, Any], where: str) -> RunSpec:
    try:
        return RunSpec(**fields)
    except ValidationError as err:
        raise SpecError(_format_validation_error(err, where)) from None


def _merge_dotted(base: Mapping[str, Any], overrides: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Turn ``{"clip_range.alpha": 0.9}`` into ``{"clip_range": {...base..., "alpha": 0.9}}``."""
    merged: dict[str, Any] = {}
    for key, value in overrides.items():
        field, _, inner = key.partition(".")
        if field in GRID_FIELDS:
            raise SpecError(f"{where} {key}: a grid coordinate, not a hyperparameter; choose it with its own option")
        if field not in RunSpec.model_fields:
            raise SpecError(f"{where} {key}: unknown field (known fields: {', '.join(RunSpec.model_fields)})")
        if inner:
            current = merged.get(field, base.get(field))
            if not isinstance(current, dict):
                raise SpecError(f"{where} {key}: {field} is not a mapping, set it whole")
            merged[field] = {**current, inner: value}
        else:
            merged[field] = value
    return merged


def parse_overrides(pairs: Sequence[str]) -> dict[str, Any]:
    """``["total_timesteps=4096", "clip_range.alpha=0.95"]`` -> a mapping; values are YAML scalars."""
    overrides: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--set {pair!r}: expected key=value, e.g. total_timesteps=4096")
        try:
            overrides[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise SpecError(f"--set {pair!r}: the value is not valid YAML ({err.problem})") from None
    return overrides


# --- suites -------------------------------------------------------------------------------------


class _SuiteFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    description: str = ""
    extends: str | None = None
    engine: str = "sb3"
    seeds: int = Field(default=5, gt=0)
    schedules: dict[str, dict[str, Any]] = Field(default_factory=dict)
    defaults: dict[str, Any] = Field(default_factory=dict)
    tasks: dict[str, dict[str, Any] | None] = Field(default_factory=dict)
    overrides: dict[str, Any] = Field(default_factory=dict)


class Suite:
    """A grid of runs: tasks x schedules x seeds, each a validated RunSpec.

    Build one with ``load_suite(name_or_path)``. Every task x schedule spec is validated when the
    suite loads, so a bad file fails before any training starts.
    """

    def __init__(self, raw: _SuiteFile, source: str):
        self.name = raw.name
        self.description = raw.description
        self.engine = raw.engine
        self.seeds = raw.seeds
        self.source = source
        self._raw = raw
        if not raw.schedules:
            raise SpecError(f"{source}: schedules: at least one schedule is needed")
        if not raw.tasks:
            raise SpecError(f"{source}: tasks: at least one task is needed")
        self.schedules = tuple(raw.schedules)
        self.tasks = tuple(raw.tasks)
        for env_id in self.tasks:  # validate every cell now, with the seed as the only unknown
            for schedule in self.schedules:
                self.spec(env_id, schedule, seed=0)

    def spec(
        self,
        env_id: str,
        schedule: str,
        seed: int,
        overrides: Mapping[str, Any] | None = None,
        engine: str | None = None,
    ) -> RunSpec:
        """The RunSpec of one cell.

        :param env_id: a task of the suite, or any other registered Gymnasium id (it then takes the
            suite's ``defaults``, which are SB3's PPO defaults unless the suite says otherwise).
        :param schedule: one of the suite's schedule names.
        :param seed: the seed (>= 0).
        :param overrides: fields to change (``--set``), validated like the file.
        :param engine: the engine, when not the suite's.
        """
        if schedule not in self._raw.schedules:
            raise SpecError(f"{self.source}: unknown schedule {schedule!r}; this suite has {list(self.schedules)}")
        task = self._raw.tasks.get(env_id)
        where = f"{self.source}: tasks.{env_id}" if env_id in self._raw.tasks else f"{self.source}: defaults"
        fields = {**self._raw.defaults, **(task or {}), **self._raw.overrides}
        initial = fields.pop("clip_range_initial", None)
        clip = dict(self._raw.schedules[schedule])
        if "initial" not in clip:
            if initial is None:
                raise SpecError(
                    f"{where}.clip_range_initial: missing (schedule {schedule!r} gives no 'initial' either)"
                )
            clip["initial"] = initial
        fields.update(
            suite=self.name,
            engine=engine or self.engine,
            env_id=env_id,
            schedule=schedule,
            seed=seed,
            clip_range=clip,
        )
        spec = _build_spec(fields, where)
        return spec.with_overrides(overrides) if overrides else spec

    def expand(
        self,
        envs: Sequence[str] | None = None,
        schedules: Sequence[str] | None = None,
        seeds: Sequence[int] | None = None,
        overrides: Mapping[str, Any] | None = None,
        engine: str | None = None,
    ) -> list[RunSpec]:
        """Every cell of the grid, env-major, then schedule, then seed."""
        for name, known, chosen in (("env", self.tasks, envs), ("schedule", self.schedules, schedules)):
            unknown = sorted(set(chosen or ()) - set(known))
            if unknown:
                raise SpecError(f"{self.source}: unknown {name}(s) {unknown}; this suite has {list(known)}")
        seed_list = list(seeds) if seeds is not None else list(range(self.seeds))
        return [
            self.spec(env_id, schedule, seed, overrides, engine)
            for env_id in (envs or self.tasks)
            for schedule in (schedules or self.schedules)
            for seed in seed_list
        ]

    def describe(self) -> str:
        """Plain text: the grid's size, its tasks, and each schedule's type and parameters per task."""
        runs = len(self.tasks) * len(self.schedules) * self.seeds
        lines = [
            f"{self._grid_size()} = {counted(runs, 'run')}, engine {self.engine}",
            f"tasks: {', '.join(self.tasks)}",
            "schedules:",
        ]
        width = max(map(len, self.schedules))
        for schedule in self.schedules:
            tasks_by_parameters: dict[str, list[str]] = {}
            for env_id in self.tasks:
                fields = self.spec(env_id, schedule, seed=0).clip_range.to_config()
                kind = str(fields.pop("type"))
                parameters = ", ".join([kind, *(f"{key} {_shown(value)}" for key, value in fields.items())])
                tasks_by_parameters.setdefault(parameters, []).append(env_id)
            for index, (parameters, env_ids) in enumerate(tasks_by_parameters.items()):
                where = f" on {', '.join(env_ids)}" if len(tasks_by_parameters) > 1 else ""
                lines.append(f"  {schedule if index == 0 else '':{width}}  {parameters}{where}")
        return "\n".join(lines)

    def _grid_size(self) -> str:
        return " x ".join(
            [counted(len(self.tasks), "task"), counted(len(self.schedules), "schedule"), counted(self.seeds, "seed")]
        )

    def __repr__(self) -> str:
        return f"Suite({self.name!r}: {self._grid_size()})"


def _shown(value: Any) -> str:
    """A schedule field as ``describe`` shows it: ``0.2``, ``[0.5, 0.75]``, or the value as text."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_shown(x) for x in value) + "]"
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def counted(count: int, noun: str) -> str:
    """``1 task``, ``6 tasks``: a count and its noun, plural unless the count is one."""
    return f"{count} {noun}" if count == 1 else f"{count} {noun}s"


def packaged_suites() -> list[str]:
    """Names of the suites shipped in ``clipdecay/suites``."""
    return sorted(
        p.name.removesuffix(".yaml") for p in resources.files("clipdecay.suites").iterdir() if p.name.endswith(".yaml")
    )


def _read_suite_file(name_or_path: str | Path, chain: tuple[str, ...] = ()) -> tuple[_SuiteFile, str]:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise SpecError(f"{path}: no such suite file")
        text, source = path.read_text(), str(path)
    elif str(name_or_path) in packaged_suites():
        resource = resources.files("clipdecay.suites") / f"{name_or_path}.yaml"
        text, source = resource.read_text(), f"{name_or_path}.yaml"
    else:
        raise SpecError(f"unknown suite {str(name_or_path)!r}: give a suite file or one of {packaged_suites()}")
    if source in chain:
        raise SpecError(f"{source}: extends itself through {' -> '.join(chain)}")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise SpecError(f"{source}: not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping at the top level")
    try:
        raw = _SuiteFile(**data)
    except ValidationError as err:
        raise SpecError(_format_validation_error(err, source)) from None
    if raw.extends is None:
        return raw, source
    parent_ref = raw.extends
    if path.exists() and not Path(parent_ref).is_absolute() and (path.parent / parent_ref).exists():
        parent_ref = str(path.parent / parent_ref)
    parent, _ = _read_suite_file(parent_ref, (*chain, source))
    return _extend(parent, raw, data, source), source


def _extend(parent: _SuiteFile, child: _SuiteFile, given: Mapping[str, Any], source: str) -> _SuiteFile:
    merged = parent.model_dump()
    for key in ("name", "description", "engine", "seeds", "schedules"):
        if key in given:
            merged[key] = given[key]
    merged["defaults"] = {**parent.defaults, **child.defaults}
    merged["overrides"] = {**parent.overrides, **child.overrides}
    if "tasks" in given:
        unknown = [env for env in child.tasks if env not in parent.tasks and not child.tasks[env]]
        if unknown:
            raise SpecError(f"{source}: tasks: {unknown} are not tasks of {child.extends!r} and give no settings")
        merged["tasks"] = {env: {**(parent.tasks.get(env) or {}), **(child.tasks[env] or {})} for env in child.tasks}
    merged["extends"] = None
    return _SuiteFile(**merged)


def load_suite(name_or_path: str | Path) -> Suite:
    """Load and validate a suite: a packaged suite's name (``paper``, ``paper-modern``, ``quick``) or a YAML path."""
    raw, source = _read_suite_file(name_or_path)
    return Suite(raw, source)
