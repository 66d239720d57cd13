"""Configuration of `eer fit`: the ``fit:`` section of ``params.yaml`` over packaged defaults.

The defaults live in ``pipeline/calibrate/defaults.yaml`` (installed with the package),
so ``eer fit`` works without a ``params.yaml``; a project file only lists what it changes.
Dictionaries are merged key by key; lists and scalars replace the default, and a
``free:`` list replaces the default list (a parameter left out is fixed).

:class:`FitSection` is the section's strict schema (``pipeline.config``): every key of
``defaults.yaml`` is a required field here, so ``defaults.yaml`` is the single source
of the default values; an unknown key (``multistart: {n_start: 4}``) is an error
naming the nearest valid one. :func:`load_fit_config` turns the validated section into
the typed :class:`FitConfig` the fit stages read.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from pipeline.config import (
    SUPPLY_MODES,  # noqa: F401  (re-exported: older callers import it from here)
    Solver,
    StrictModel,
    SupplyMode,
    cli_config_and_overrides,  # noqa: F401  (re-exported)
    deep_merge,  # noqa: F401  (re-exported)
    merged_section,
    read_params_yaml,  # noqa: F401  (re-exported)
    validated,
)
from pipeline.errors import ParameterError

#: parameters ``fit.direct`` can take from the direct identification (``eer identify``)
Direct = Literal["g_pa", "g_pb", "m_p", "h_t", "f_s", "f_c", "beta", "mu", "u_s", "d_v2", "d_v3"]
DIRECT: tuple[str, ...] = Direct.__args__

Finite = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(gt=0, lt=1)]
Count = Annotated[int, Field(ge=0)]
PositiveInt = Annotated[int, Field(ge=1)]


# ---- schema of the fit: section ----------------------------------------------------------
class FreeSpec(StrictModel):
    """``fit.free.<name>``: bounds and optional start [the parameter's unit]; ``log``
    samples the multi-start in log space."""

    min: Finite
    max: Finite
    value: Finite | None = None
    log: bool = False

    @model_validator(mode="after")
    def _ordered(self):
        if not self.min < self.max:
            raise ValueError(f"min {self.min:g} is not below max {self.max:g}")
        return self


class SignalEntry(StrictModel):
    """``fit.signals.<name>``: ``sigma`` [signal unit] or ``sensor``; ``weight`` [-]."""

    sigma: float | Literal["sensor"]
    weight: NonNegativeFloat = 1.0

    @field_validator("sigma", mode="before")
    @classmethod
    def _sigma(cls, v):
        if v == "sensor":
            return v
        try:
            s = float(v)
        except (TypeError, ValueError):
            raise ValueError("must be 'sensor' or a positive number") from None
        if not s > 0 or s == float("inf"):
            raise ValueError("must be > 0")
        return s


class FiniteDifferences(StrictModel):
    """``fit.fd``: step = rel_step * max(|value|, abs_floor); the Jacobian check."""

    rel_step: PositiveFloat
    abs_floor: NonNegativeFloat
    check: bool
    check_factor: Annotated[float, Field(gt=1)]
    check_tol: PositiveFloat
    refresh_every: PositiveInt


class Multistart(StrictModel):
    """``fit.multistart``: seeded Sobol starts screened on a subset of runs."""

    n_starts: Count
    n_local: Count
    local_max_nfev: PositiveInt
    screen_runs: PositiveInt
    screen_decimate: PositiveInt
    screen_cycles: Count  # 0: every cycle
    seed: Count
    chains: PositiveInt  # local-fit end points carried through the run-subset phase


class Local(StrictModel):
    """``fit.local``: the local least-squares stage (subset phase, then all runs)."""

    subset_runs: Count
    subset_max_nfev: Count
    max_nfev: PositiveInt
    ftol: NonNegativeFloat
    xtol: NonNegativeFloat
    gtol: NonNegativeFloat
    accept_nfev_limit: bool
    restart_min_nfev: Count
    finish_chains: PositiveInt  # chains that go on over all fit runs (> 1: basin check)


class LocalOverride(StrictModel):
    """``fit.supply_stage.local``: keys of ``fit.local`` the supply stage changes."""

    subset_runs: Count | None = None
    subset_max_nfev: Count | None = None
    max_nfev: PositiveInt | None = None
    ftol: NonNegativeFloat | None = None
    xtol: NonNegativeFloat | None = None
    gtol: NonNegativeFloat | None = None
    accept_nfev_limit: bool | None = None
    restart_min_nfev: Count | None = None


class Uncertainty(StrictModel):
    """``fit.uncertainty``: bootstrap over runs, ACF lag limit, boundary-noise draws."""

    bootstrap: Count
    seed: Count
    max_lag: PositiveInt | None
    boundary_noise: Count


class Profile(StrictModel):
    """``fit.profile``: profile likelihoods on a spread subset of runs (0 = all)."""

    enabled: bool
    runs: Count
    cycles: Count
    decimate: PositiveInt
    max_nfev: Count
    centre_nfev: Count


class Consistency(StrictModel):
    """``fit.consistency``: subset refits and weight shifts (``trust/verdicts.py``)."""

    enabled: bool
    max_nfev: Count
    min_runs: PositiveInt
    p_min: Fraction
    weights: bool
    alpha: Fraction


class Flags(StrictModel):
    """``fit.flags``: poor identification above these [-]."""

    rel_stderr_max: PositiveFloat
    corr_max: Annotated[float, Field(gt=0, le=1)]


class SupplyStageSection(StrictModel):
    """``fit.supply_stage``: the regulator model on the measured p_s."""

    enabled: bool
    set: dict[str, Finite]
    free: dict[str, FreeSpec]
    signals: dict[str, SignalEntry]
    runs: Count
    decimate: PositiveInt
    local: LocalOverride


class FitSection(StrictModel):
    """The ``fit:`` section of params.yaml (every key required: defaults.yaml has them)."""

    start_set: str
    free: dict[str, FreeSpec]
    supply: SupplyMode
    supply_stage: SupplyStageSection
    signals: dict[str, SignalEntry]
    direct: list[Direct]
    discrepancy: Literal["rms", "none"]
    decimate: PositiveInt
    solver: Solver
    fd: FiniteDifferences
    multistart: Multistart
    local: Local
    uncertainty: Uncertainty
    profile: Profile
    consistency: Consistency
    flags: Flags
    holdout: str | list[str] | None
    workers: PositiveInt

    @field_validator("direct", mode="before")
    @classmethod
    def _direct(cls, v):
        bad = [str(n) for n in v or [] if n not in DIRECT] if isinstance(v, list) else []
        if bad:
            raise ValueError(f"{', '.join(bad)} cannot be measured directly "
                             f"(valid: {', '.join(DIRECT)})")
        return v

    @field_validator("holdout", mode="before")
    @classmethod
    def _holdout(cls, v):
        if v is None or isinstance(v, str):
            return v
        if isinstance(v, list) and all(isinstance(r, str) for r in v):
            return v
        raise ValueError("must be 'default', 'none' or a list of run ids")

    @field_validator("free", "signals")
    @classmethod
    def _not_empty(cls, v):
        if not v:
            raise ValueError("lists none")
        return v

    @model_validator(mode="after")
    def _chains_to_finish(self):
        if self.local.finish_chains > self.multistart.chains:
            raise ValueError(
                f"local.finish_chains = {self.local.finish_chains} is more than the "
                f"{self.multistart.chains} chain(s) of multistart.chains"
            )
        if self.local.finish_chains > 1 and not self.local.subset_runs:
            raise ValueError("local.finish_chains > 1 needs the run-subset phase "
                             "(local.subset_runs > 0)")
        return self


# ---- the typed configuration the fit reads ----------------------------------------------
@dataclass(frozen=True)
class FreeParameter:
    """One fitted parameter: name, start value (None = start set's), bounds [its unit]."""

    name: str
    min: float
    max: float
    value: float | None = None
    log: bool = False


@dataclass(frozen=True)
class SignalSpec:
    """A residual signal: ``sigma`` its sensor accuracy [signal unit], ``weight`` [-]."""

    name: str
    sigma: float
    weight: float = 1.0


@dataclass
class FitConfig:
    """Everything one fit stage needs besides the data; see ``defaults.yaml`` for meanings.

    The main fit has every field; the supply stage's (``supply_stage``) has no
    multi-start, profile or consistency (None) and carries ``fixed`` (``set``) and
    ``runs`` of ``fit.supply_stage``.
    """

    start_set: str
    free: list[FreeParameter]
    signals: list[SignalSpec]
    discrepancy: str
    decimate: int
    solver: Solver
    fd: FiniteDifferences
    local: Local
    uncertainty: Uncertainty
    flags: Flags
    workers: int
    multistart: Multistart | None = None
    profile: Profile | None = None
    consistency: Consistency | None = None
    holdout: str | list[str] | None = "default"
    supply: str = "measured"
    supply_stage: FitConfig | None = None
    #: the merged section as read (written to params.json as ``config``)
    raw: dict[str, Any] = field(default_factory=dict)
    #: names of DIRECT held at the direct identification of the fit runs (``fit.direct``)
    direct: list[str] = field(default_factory=list)
    #: what ``eer fit`` took from identify.json: name -> the pooled quantity and why
    #: (``value``, ``stderr``, ``p16``, ``p84``, ``n_runs``, ``unit``), set by
    #: :func:`pipeline.calibrate.direct.apply_direct`
    direct_values: dict[str, dict] = field(default_factory=dict)
    #: direct parameters the data could not measure: name -> reason (fitted instead)
    direct_missing: dict[str, str] = field(default_factory=dict)
    #: the friction law fitted to the map (values, covariance; identify.json)
    direct_law: dict | None = None
    #: values held fixed in the start set, with their provenance (set by eer fit)
    held: dict[str, float] = field(default_factory=dict)
    #: supply stage: parameters set for it (``fit.supply_stage.set``)
    fixed: dict[str, float] = field(default_factory=dict)
    #: supply stage: a spread subset of that many fit runs (0 = all)
    runs: int = 0

    @property
    def names(self) -> list[str]:
        """Names of the free parameters, in fit order."""
        return [p.name for p in self.free]


def sensor_accuracy(signal: str) -> float:
    """Accuracy of the bench sensor behind a run-table column [SI] (``pipeline.sensors``)."""
    from pipeline import sensors

    if signal in sensors.PRESSURE_COLUMNS:
        return sensors.PRESSURE.accuracy
    table = {"x": sensors.DISPLACEMENT, "force": sensors.FORCE}
    if signal not in table:
        raise ParameterError(f"fit.signals.{signal}: no sensor accuracy known; give sigma")
    return table[signal].accuracy


def _free(spec: dict[str, FreeSpec]) -> list[FreeParameter]:
    return [FreeParameter(n, s.min, s.max, s.value, s.log) for n, s in spec.items()]


def _signals(spec: dict[str, SignalEntry], where: str) -> list[SignalSpec]:
    out = []
    for name, s in spec.items():
        sigma = s.sigma if s.sigma != "sensor" else None
        if sigma is None:
            try:
                sigma = sensor_accuracy(name)
            except ParameterError as exc:
                raise ParameterError(f"{where}: {exc}") from None
        out.append(SignalSpec(name, float(sigma), s.weight))
    return out


def fit_config(fit: FitSection, raw: dict[str, Any], where: str) -> FitConfig:
    """The typed configuration of a validated ``fit:`` section (and its supply stage)."""
    cfg = FitConfig(
        start_set=fit.start_set,
        free=_free(fit.free),
        signals=_signals(fit.signals, where),
        discrepancy=fit.discrepancy,
        decimate=fit.decimate,
        solver=fit.solver,
        fd=fit.fd,
        local=fit.local,
        uncertainty=fit.uncertainty,
        flags=fit.flags,
        workers=fit.workers,
        multistart=fit.multistart,
        profile=fit.profile,
        consistency=fit.consistency,
        holdout=fit.holdout,
        supply=fit.supply,
        raw=copy.deepcopy(raw),
        direct=list(fit.direct),
    )
    stage = fit.supply_stage
    if cfg.supply == "measured" and stage.enabled and stage.free:
        cfg.supply_stage = FitConfig(
            start_set=fit.start_set,
            free=_free(stage.free),
            signals=_signals(stage.signals, where + " (fit.supply_stage)"),
            discrepancy="none",
            decimate=stage.decimate,
            solver=fit.solver,
            fd=fit.fd,
            local=fit.local.model_copy(update=stage.local.model_dump(exclude_none=True)),
            uncertainty=fit.uncertainty,
            flags=fit.flags,
            workers=fit.workers,
            fixed=dict(stage.set),
            runs=stage.runs,
        )
        if not cfg.supply_stage.signals:
            raise ParameterError(f"{where}: fit.supply_stage.signals lists none")
    return cfg


def fit_section(
    path: str | Path | None = None, overrides: dict | None = None
) -> tuple[dict[str, Any], FitSection, str]:
    """The merged ``fit:`` section, its validated schema and where it came from."""
    section, layers = merged_section("fit", path, overrides, replace=("free",))
    return section, validated(FitSection, section, layers), str(path) if path else "fit defaults"


def load_fit_config(path: str | Path | None = None, overrides: dict | None = None) -> FitConfig:
    """Return the fit configuration: packaged defaults, then ``path``'s ``fit:``, then overrides.

    Parameters
    ----------
    path : str or Path or None
        A ``params.yaml`` (all stages); only its ``fit:`` section is read.
    overrides : dict or None
        Keys of the ``fit:`` section to replace (e.g. from the command line).

    Raises
    ------
    pipeline.config.ConfigError
        A key is unknown (the message names the nearest valid one) or a value has the
        wrong type or range (the message names the key and the value).
    """
    raw, fit, where = fit_section(path, overrides)
    return fit_config(fit, raw, where)
