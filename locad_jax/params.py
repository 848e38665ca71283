"""Traced parameters and static configuration of a simulation.

Three roles are kept apart: :class:`Params` holds every number a sweep or a
population may vary (traced, vmappable); :class:`Config` holds the switches
and sizes that shape the computation (static, hashable); the scan carry is
in :mod:`locad_jax.stride`.
"""

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import constants as C
from . import devices, halfstep, walker


class Params(NamedTuple):
    """Traced parameters (scalars; a leading batch axis in a population).

    Attributes:
      learning_rate: gradient-descent rate alpha (>= 0).
      memory_rate: rate toward memory alpha_m (>= 0).
      memory_formation_rate: memory-formation rate alpha_f (>= 0).
      exploration: exploration standard deviation sigma (>= 0).
      trust_region: trust-region radius as a multiple of sigma sqrt(8) (> 0).
      energy_noise_mult: multiplicative sensory noise on J and on context (>= 0).
      energy_noise_add: additive sensory noise on J (>= 0).
      velocity_noise: sensory noise on the speed error (>= 0).
      lambda_energy: objective weight of energy, in [0, 1].
      nominal_energy: J0, the memory's cost at the anchor context.
      gain_scaling: factor on all 8 feedback gains (>= 0).
      cosine_power: power of the memory's truncated cosine tuning (>= 0).
      prediction_error_threshold: |residual| of the J model above which the
        gradient is zeroed (used only with ``Config.prediction_error_gate``).
      exo: the state-dependent exoskeleton (magnitude 0: none).
    """

    learning_rate: float = 1.2e-4
    memory_rate: float = 0.01
    memory_formation_rate: float = 0.03
    exploration: float = 2e-4
    trust_region: float = 0.25
    energy_noise_mult: float = 1e-4
    energy_noise_add: float = 0.0
    velocity_noise: float = 0.0
    lambda_energy: float = 0.75
    nominal_energy: float = C.NOMINAL_ENERGY
    gain_scaling: float = 1.0
    cosine_power: float = 10.0
    prediction_error_threshold: float = math.inf
    exo: devices.Exoskeleton = devices.NO_EXO


#: Allowed closed ranges of the scalar parameters (None: unbounded side).
PARAM_RANGES = {
    "learning_rate": (0.0, None),
    "memory_rate": (0.0, 1.0),
    "memory_formation_rate": (0.0, None),
    "exploration": (0.0, None),
    "trust_region": (0.0, None),
    "energy_noise_mult": (0.0, None),
    "energy_noise_add": (0.0, None),
    "velocity_noise": (0.0, None),
    "lambda_energy": (0.0, 1.0),
    "nominal_energy": (None, None),
    "gain_scaling": (0.0, None),
    "cosine_power": (0.0, None),
    "prediction_error_threshold": (0.0, None),
    "exo.magnitude": (None, None),
    "exo.half_width": (1e-9, None),
    "exo.start_angle": (None, None),
    "exo.start_time": (None, None),
}


def flat_params(params: Params) -> dict:
    """``{name: value}`` with the exoskeleton's fields as ``exo.<field>``."""
    out = {k: v for k, v in params._asdict().items() if k != "exo"}
    out.update({f"exo.{k}": v for k, v in params.exo._asdict().items()})
    return out


def replace_params(params: Params, **changes) -> Params:
    """Copy of ``params`` with ``name=value`` changes (``exo.<field>`` allowed via dict)."""
    exo_changes = {k[4:]: v for k, v in changes.items() if k.startswith("exo.")}
    plain = {k: v for k, v in changes.items() if not k.startswith("exo.")}
    unknown = [k for k in list(plain) + [f"exo.{k}" for k in exo_changes] if k not in PARAM_RANGES]
    if unknown:
        raise ValueError(f"unknown parameter {unknown[0]!r}; known: {', '.join(PARAM_RANGES)}")
    return params._replace(exo=params.exo._replace(**exo_changes), **plain)


def validate_params(params: Params, batch: int | None = None) -> None:
    """Check shapes and ranges before any tracing.

    Args:
      params: parameters; each leaf a scalar, or (``batch``,) in a population.
      batch: population size, or None for one participant.

    Raises:
      ValueError: naming the field and its allowed range or shape.
    """
    for name, value in flat_params(params).items():
        if isinstance(value, jax.core.Tracer):
            continue   # traced (under jax.grad or vmap): checked by its caller
        arr = np.asarray(value)
        allowed = [()] if batch is None else [(), (batch,)]
        if arr.shape not in allowed:
            want = "a scalar" if batch is None else f"a scalar or shape ({batch},)"
            raise ValueError(f"parameter {name!r}: expected {want}, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise ValueError(f"parameter {name!r}: expected a real number, got {arr.dtype}")
        lo, hi = PARAM_RANGES[name]
        rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        if np.any(np.isnan(arr)):
            raise ValueError(f"parameter {name!r}: NaN is not allowed (allowed range {rng})")
        if (lo is not None and np.any(arr < lo)) or (hi is not None and np.any(arr > hi)):
            raise ValueError(f"parameter {name!r}={arr.tolist()} is out of its allowed range {rng}")
        if name != "prediction_error_threshold" and np.any(np.isinf(arr)):
            raise ValueError(f"parameter {name!r} must be finite (allowed range {rng})")


RECORD_FIELDS = (
    "t_start", "t_end", "context", "state", "p_good", "p_try", "J", "f_energy", "grad",
    "memory_M", "memory_e", "memory_cos", "v_belt", "theta_end", "push_off", "step_time",
    "first_half_time", "stance_time", "step_energy", "work_pushoff", "work_heelstrike",
    "fallen",
)
MEMORY_DERIVATIVES = ("forward", "exact")


@dataclasses.dataclass(frozen=True)
class Config:
    """Static configuration (hashable; changing it recompiles).

    Attributes:
      n_strides: strides to simulate (>= 1).
      window: strides in the rolling least-squares window (> 13).
      internal_model: asymptotic gradient through the dynamics model (eq. 7);
        False uses the one-stride gradient G.
      memory_derivative: "forward" (release: forward differences, step
        1e-4) or "exact".
      energy_gate: no memory step when the last sensed J is below J_mem
        (switched off in every released run).
      prediction_error_gate: zero the gradient when the newest residual of
        the J model exceeds ``Params.prediction_error_threshold``.
      physical_second_half: the second half of stance uses the heel-strike
        belt (the release uses the push-off belt).
      quad: half-step numerics (segments per half step, nodes).
      record: names of the per-stride records to keep (see RECORD_FIELDS).
      record_every: keep every k-th stride (strides 0, k, 2k, ...; 0-based).
    """

    n_strides: int = 300
    window: int = 30
    internal_model: bool = True
    memory_derivative: str = "forward"
    energy_gate: bool = False
    prediction_error_gate: bool = False
    physical_second_half: bool = False
    quad: halfstep.Quadrature = halfstep.Quadrature()
    record: tuple = RECORD_FIELDS
    record_every: int = 1

    def __post_init__(self):
        if not isinstance(self.n_strides, int) or self.n_strides < 1:
            raise ValueError(f"config n_strides={self.n_strides!r}: must be an integer >= 1")
        if not isinstance(self.window, int) or self.window < 14:
            raise ValueError(f"config window={self.window!r}: must be an integer >= 14 "
                             "(13 unknowns per least-squares fit)")
        if self.memory_derivative not in MEMORY_DERIVATIVES:
            raise ValueError(f"config memory_derivative={self.memory_derivative!r}: "
                             f"must be one of {MEMORY_DERIVATIVES}")
        unknown = [r for r in self.record if r not in RECORD_FIELDS]
        if unknown:
            raise ValueError(f"config record: unknown field {unknown[0]!r}; "
                             f"known: {', '.join(RECORD_FIELDS)}")
        if not isinstance(self.record_every, int) or not 1 <= self.record_every <= self.n_strides:
            raise ValueError(f"config record_every={self.record_every!r}: must be an integer "
                             f"in [1, n_strides={self.n_strides}]")
        object.__setattr__(self, "record", tuple(self.record))

    @property
    def step_options(self) -> walker.StepOptions:
        return walker.StepOptions(quad=self.quad, physical_second_half=self.physical_second_half)


def as_arrays(params: Params) -> Params:
    """Params with every leaf a float64 array."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.float64), params)
