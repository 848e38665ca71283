"""The one path from what a user passes to what the stride loop runs on.

:func:`prepare` checks every input of a run (keys or explicit noise, the
schedule, the parameters, the default controller, a carry to continue from),
resolves the static configuration once (:func:`locad_jax.model.config.resolve`)
and returns :class:`Inputs`: float64 arrays, parameter groups complete, the
vmap axes of a population. ``simulate``, ``simulate_population``, the
gradient functions, the gait analysis and the runner all start here.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import constants as C
from ..model import noise as noise_mod
from ..model import schedule as sch
from ..model.config import MAX_STRIDES, Config, resolve
from ..model.params import Params, as_arrays, batch_axes, validate_params


class Inputs(NamedTuple):
    """A run's checked inputs.

    Attributes:
      keys: (P,) keys of a population, one key of a participant, or None (explicit noise).
      params: :class:`~locad_jax.model.params.Params` of float64 arrays (leaves
        shared, or (P, ...) per participant).
      schedule: float64 :class:`~locad_jax.model.schedule.BeltSchedule`, (K,) or (P, K).
      p_default: (8,) the default controller.
      carry: a carry to continue from, or None.
      noise: explicit draws ((P,) n_strides, ...), or None.
      config: the resolved static configuration.
      batch: population size, or None for one participant.
    """

    keys: object
    params: Params
    schedule: sch.BeltSchedule
    p_default: jnp.ndarray
    carry: object
    noise: object
    config: Config
    batch: int | None

    def axes(self) -> tuple:
        """vmap axes of the loop's arguments ``(key, params, schedule, p_default, carry,
        noise)`` in a population: 0 where batched. A carry's stride index is shared when it
        is a scalar (:func:`shared_index`)."""
        carry_axes = None if self.carry is None else jax.tree_util.tree_map(lambda _: 0, self.carry)
        if self.carry is not None and jnp.ndim(self.carry.i) == 0:
            carry_axes = carry_axes._replace(i=None)
        return (None if self.keys is None else 0, batch_axes(self.params),
                sch.BeltSchedule(*(0 if jnp.ndim(self.schedule.t) == 2 else None,) * 2), None,
                carry_axes, None if self.noise is None else 0)

    def arguments(self) -> tuple:
        """The loop's arguments ``(key, params, schedule, p_default, carry, noise)``."""
        return self.keys, self.params, self.schedule, self.p_default, self.carry, self.noise


def check_schedule(schedule, batch=None) -> sch.BeltSchedule:
    """A float64 schedule (rows ``[t, v1, v2]`` accepted), shared or one per participant."""
    if schedule is None:
        raise ValueError("schedule: required (a BeltSchedule or rows [t, v1, v2])")
    if not isinstance(schedule, sch.BeltSchedule):
        schedule = sch.make_schedule(schedule)
    t = np.asarray(schedule.t)
    ok = t.ndim == 1 or (batch is not None and t.ndim == 2 and t.shape[0] == batch)
    if not ok or np.asarray(schedule.v).shape != t.shape + (2,):
        raise ValueError(f"schedule: knot times of shape {t.shape} and speeds of shape "
                         f"{np.asarray(schedule.v).shape} do not fit"
                         + ("" if batch is None else f" a population of {batch}"))
    if t.shape[-1] < 2:
        raise ValueError("schedule: needs at least 2 knots (use make_schedule)")
    return sch.BeltSchedule(jnp.asarray(schedule.t, jnp.float64), jnp.asarray(schedule.v, jnp.float64))


def check_keys(keys, batch=None):
    """JAX keys (raw uint32 key data accepted): one, or ``batch`` of them."""
    if keys is None:
        return None
    arr = jnp.asarray(keys)
    if not jax.dtypes.issubdtype(arr.dtype, jax.dtypes.prng_key):
        arr = jax.random.wrap_key_data(jnp.asarray(arr, jnp.uint32))
    want = () if batch is None else (batch,)
    if arr.shape != want:
        raise ValueError(f"key: expected {'one key' if batch is None else f'{batch} keys'}, "
                         f"got key array of shape {arr.shape}")
    return arr


def check_noise(noise, n_strides: int, batch: bool, n_extra: int = 0):
    """Explicit noise as float64 arrays, checked stream by stream (and participant by
    participant in a population); returns ``(noise, batch size or None)``.
    ``n_extra``: the size of the ``extra`` stream the configuration needs (0: none)."""
    if batch:
        size = int(np.shape(noise.explore)[0])
        for name, arr in zip(noise._fields, noise):
            if arr is not None and np.shape(arr)[:1] != (size,):
                raise ValueError(f"noise stream {name!r}: expected a leading axis of {size}")
        for j in range(size):
            noise_mod.validate(jax.tree_util.tree_map(lambda a: a[j], noise), n_strides, n_extra)
    else:
        size = None
        noise_mod.validate(noise, n_strides, n_extra)
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), noise), size


def check_p_default(p_default):
    """The default controller as (8,) float64 (None: the release's)."""
    p = np.asarray(C.DEFAULT_P if p_default is None else p_default, dtype=np.float64)
    if p.shape != (8,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p_default: expected 8 finite numbers, got shape {p.shape}")
    return jnp.asarray(p)


def shared_index(carry):
    """``carry`` with its stride index as one scalar where every participant's is the same.

    Participants walk in step (a fallen one's index goes on too), so they share
    it unless carries of different runs were stacked. Shared, everything
    indexed by it is the same for all: the learner's window is written in
    place at one row, and its periodic refresh is a real branch.
    """
    if carry is None or jnp.ndim(carry.i) == 0:
        return carry
    i = np.asarray(carry.i)
    return carry._replace(i=jnp.asarray(i[0], jnp.int32)) if (i == i[0]).all() else carry


def _check_length(config: Config, carry) -> None:
    if carry is None:
        return
    first = int(np.max(np.asarray(carry.i)))
    if first + config.n_strides > MAX_STRIDES:
        raise ValueError(f"config n_strides={config.n_strides}: continuing from stride {first} "
                         f"the run would pass stride {MAX_STRIDES} (the most a run can hold)")


def prepare(keys, params: Params, schedule, config: Config, *, noise=None, carry=None,
            p_default=None, population: bool = False) -> Inputs:
    """Check a run's inputs and resolve its configuration (once).

    Args:
      keys: one key (``population=False``) or (P,) keys; None with explicit ``noise``.
      params: parameters (leaves shared, or per participant in a population).
      schedule: a :class:`BeltSchedule` or rows ``[t, v1, v2]`` (batched (P, K) allowed
        in a population).
      config: static configuration (resolved here unless it already is).
      noise: explicit standard-normal draws ((P,) n_strides, ...) instead of keys.
      carry: continue from this carry.
      p_default: (8,) default controller.
      population: whether the inputs describe a population.

    Raises:
      ValueError: naming the input and what is wrong with it.
    """
    if not isinstance(config, Config):
        raise ValueError(f"config: expected locad_jax.Config, got {type(config).__name__}")
    if noise is not None:
        noise, batch = check_noise(noise, config.n_strides, population, config.learner_controls)
        keys = None
    else:
        if keys is None:
            raise ValueError(("keys" if population else "key")
                             + ": required when no explicit noise is given")
        batch = int(np.shape(keys)[0]) if population else None
        keys = check_keys(keys, batch)
    params, schedule, config, p0 = check_run(params, schedule, config, batch, carry, p_default)
    return Inputs(keys, params, schedule, p0, shared_index(carry) if population else carry,
                  noise, config, batch)


def check_run(params: Params, schedule, config: Config, batch: int | None = None, carry=None,
              p_default=None) -> tuple:
    """``(params, schedule, config, p_default)`` of a run of ``batch`` participants (None:
    one), checked: float64 parameters with every group, the schedule, the configuration
    resolved, the default controller."""
    if not isinstance(params, Params):
        raise ValueError(f"params: expected locad_jax.Params, got {type(params).__name__}")
    params = params.complete()
    validate_params(params, batch)
    schedule = check_schedule(schedule, batch)
    config = resolve(config, schedule, params)
    _check_length(config, carry)
    return as_arrays(params), schedule, config, check_p_default(p_default)
