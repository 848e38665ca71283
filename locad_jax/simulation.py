"""Public entry points: one participant (`simulate`) and a population.

``simulate`` scans :func:`locad_jax.strides.stride` over strides;
``simulate_population`` vmaps it over participants' keys, parameters (any
leaf of :class:`Params` with a leading axis), schedules and noise. Both are
jitted here, at the public boundary, after their inputs are validated and
the static numerics are derived from them (:func:`locad_jax.config.resolve`).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import compiler
from . import constants as C
from . import lazy, noise as noise_mod
from . import schedule as sch
from .config import Config, resolve
from .params import Params, as_arrays, batch_axes, validate_params
from .strides import Carry, init_carry, stride


class SimResult(NamedTuple):
    """Output of a simulation (a leading participant axis for a population).

    Attributes:
      records: dict of per-stride arrays, (R, ...) with R recorded strides.
      stride: (R,) 0-based index of each recorded stride.
      fallen: () bool, whether the walker fell.
      fall_stride: () int, 0-based stride of the fall (-1: none).
      carry: final :class:`Carry` (pass it back to continue the run).
    """

    records: dict
    stride: jnp.ndarray
    fallen: jnp.ndarray
    fall_stride: jnp.ndarray
    carry: Carry


def participant_keys(seed: int, n: int, start: int = 0):
    """Keys of participants ``start .. start + n - 1``: independent of ``n``."""
    base = jax.random.key(seed)
    return jax.vmap(lambda j: jax.random.fold_in(base, j))(jnp.arange(start, start + n))


#: Strides of noise drawn at once from a participant's key (the same draws as one by one:
#: ``fold_in(key, stride)``). JAX's CPU random bits are a loop; drawn for 32 strides at a
#: time it runs once per 32 strides, not twice per stride.
NOISE_BLOCK = 32


def _run(key, params: Params, schedule, p_default, carry, noise, config: Config):
    """Scan ``config.n_strides`` strides from ``carry`` (one participant)."""
    n, k = config.n_strides, config.record_every
    nb = -(-n // k)
    start = carry.i
    end = start + n
    blocks = None
    if noise is not None:
        pad = nb * k - n
        blocks = jax.tree_util.tree_map(
            lambda a: jnp.concatenate([a, jnp.zeros((pad,) + a.shape[1:], a.dtype)])
            .reshape((nb, k) + a.shape[1:]), noise)

    def draws(c, drawn, zs, j):
        """The stride's draws, and the block of draws from the key (refilled every
        :data:`NOISE_BLOCK` strides from the run's start)."""
        if zs is not None:
            return jax.tree_util.tree_map(lambda a: a[j], zs), drawn
        off = (c.i - start) % NOISE_BLOCK
        drawn = lazy.when(off == 0, lambda: jax.vmap(lambda d: noise_mod.draw(key, c.i + d))(
            jnp.arange(NOISE_BLOCK, dtype=c.i.dtype)), drawn)
        return jax.tree_util.tree_map(lambda a: a[off], drawn), drawn

    def block(state, zs):
        c, drawn = state
        z, drawn = draws(c, drawn, zs, 0)
        c, rec = stride(c, z, params, schedule, p_default, config)

        def inner(j, state):
            c, drawn = state
            z, drawn = draws(c, drawn, zs, j)
            c2, _ = stride(c, z, params, schedule, p_default, config)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(c.i < end, a, b), c2, c), drawn

        return jax.lax.fori_loop(1, k, inner, (c, drawn)), rec

    drawn = None if noise is not None else noise_mod.from_flat(
        jnp.zeros((NOISE_BLOCK, noise_mod.N_DRAWS), jnp.float64))
    (carry, _), recs = jax.lax.scan(block, (carry, drawn), blocks, length=nb)
    strides = start + k * jnp.arange(nb, dtype=jnp.int32)
    return SimResult(recs, strides, carry.fallen, carry.fall_stride, carry)


def _single(key, params, schedule, p_default, carry, noise, config):
    if carry is None:
        carry = init_carry(schedule, config, p_default, params)
    return _run(key, params, schedule, p_default, carry, noise, config)


_single_jit = compiler.jit(_single, static_argnames=("config",))


def init_population_carry(schedule, config: Config, n: int, p_default=None,
                          params: Params = Params()) -> Carry:
    """Batched initial carry of ``n`` participants (one schedule or a batched one).

    Passing it as ``carry`` from the first chunk on keeps one compiled program
    for every chunk of a long run.
    """
    schedule = _check_schedule(schedule, n)
    validate_params(params, n)
    config = resolve(config, schedule, params)
    p0 = _p_default(p_default)
    params = as_arrays(params)
    axes = (0 if schedule.t.ndim == 2 else None, batch_axes(params))
    if any(a == 0 for a in jax.tree_util.tree_leaves(axes)):
        return jax.vmap(lambda s, p: init_carry(s, config, p0, p), in_axes=axes)(schedule, params)
    c = init_carry(schedule, config, p0, params)
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), c)


def _check_schedule(schedule, batch=None) -> sch.BeltSchedule:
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


def _check_key(key, batch=None):
    if key is None:
        return None
    key = jnp.asarray(key) if not jax.dtypes.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key) else key
    if not jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.wrap_key_data(jnp.asarray(key, jnp.uint32))
    want = () if batch is None else (batch,)
    if key.shape != want:
        raise ValueError(f"key: expected {'one key' if batch is None else f'{batch} keys'}, "
                         f"got key array of shape {key.shape}")
    return key


def _p_default(p_default):
    p = np.asarray(C.DEFAULT_P if p_default is None else p_default, dtype=np.float64)
    if p.shape != (8,) or not np.all(np.isfinite(p)):
        raise ValueError(f"p_default: expected 8 finite numbers, got shape {p.shape}")
    return jnp.asarray(p)


def simulate(key, params: Params = Params(), schedule=None, config: Config = Config(), *,
             noise: noise_mod.Noise | None = None, carry: Carry | None = None,
             p_default=None) -> SimResult:
    """Simulate one participant for ``config.n_strides`` strides.

    Args:
      key: a JAX key (or None when ``noise`` is given).
      params: traced parameters (scalars).
      schedule: :class:`BeltSchedule` or rows ``[t, v1, v2]``.
      config: static configuration.
      noise: explicit standard-normal streams of shape (n_strides, ...)
        instead of drawing them from ``key``.
      carry: continue from this carry (a previous result's ``carry``).
      p_default: (8,) default controller (the memory's anchor).

    Returns:
      :class:`SimResult`.

    Example:
      >>> from locad_jax import simulate, Config, participant_keys
      >>> res = simulate(participant_keys(0, 1)[0], schedule=[[0, -0.35, -0.35]],
      ...                config=Config(n_strides=40))
      >>> res.records["J"].shape
      (40,)
    """
    if schedule is None:
        raise ValueError("schedule: required (a BeltSchedule or rows [t, v1, v2])")
    validate_params(params)
    schedule = _check_schedule(schedule)
    config = resolve(config, schedule, params)
    if noise is None:
        key = _check_key(key)
        if key is None:
            raise ValueError("key: required when no explicit noise is given")
    else:
        noise_mod.validate(noise, config.n_strides)
        noise = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), noise)
        key = None
    return _single_jit(key, as_arrays(params), schedule, _p_default(p_default), carry, noise,
                       config=config)


def _population(keys, params, schedule, p_default, carry, noise, *, config, axes_def, axes_leaves,
                mesh=None):
    """The vmapped population; with a ``mesh``, each device runs its own rows
    (``shard_map``): its loops stop on its own rows, with no step in lock with the others."""
    in_axes = jax.tree_util.tree_unflatten(axes_def, axes_leaves)
    run = jax.vmap(functools.partial(_single, config=config), in_axes=in_axes)
    if mesh is not None:
        from jax.sharding import PartitionSpec

        rows = PartitionSpec(mesh.axis_names[0])
        specs = jax.tree_util.tree_map(lambda a: PartitionSpec() if a is None else rows, in_axes,
                                       is_leaf=lambda a: a is None)
        run = jax.shard_map(run, mesh=mesh, in_specs=specs, out_specs=rows, check_vma=False)
    return run(keys, params, schedule, p_default, carry, noise)


_population_jit = compiler.jit(_population,
                               static_argnames=("config", "axes_def", "axes_leaves", "mesh"))


def _in_axes(keys, params, schedule, carry, noise) -> tuple:
    """vmap axes of ``_single``'s arguments in a population: 0 where batched.

    A carry's stride index is shared when it is a scalar (:func:`_shared_index`).
    """
    carry_axes = None if carry is None else jax.tree_util.tree_map(lambda _: 0, carry)
    if carry is not None and jnp.ndim(carry.i) == 0:
        carry_axes = carry_axes._replace(i=None)
    return (None if keys is None else 0, batch_axes(params),
            sch.BeltSchedule(*(0 if jnp.ndim(schedule.t) == 2 else None,) * 2), None,
            carry_axes, None if noise is None else 0)


def _shared_index(carry):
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


def simulate_population_traced(keys, params: Params, schedule: sch.BeltSchedule, config: Config,
                               *, noise: noise_mod.Noise | None = None,
                               carry: Carry | None = None, p_default=None) -> SimResult:
    """:func:`simulate_population` without validation or jit, for use inside JAX transforms.

    ``params`` may hold tracers (``jax.jvp``, ``jax.grad``, ``jax.vmap`` over
    them). Nothing is checked: validate and resolve at the boundary first,
    with concrete values, ``config = resolve(config, schedule, params)``
    (:func:`locad_jax.config.resolve`), and pass a schedule of float64 arrays
    (:func:`locad_jax.schedule.make_schedule`).

    Args:
      keys: (P,) keys, or None with explicit ``noise`` (P, n_strides, ...).
      params: each leaf shared (its declared shape) or per participant (leading P).
      schedule: one schedule (knots (K,)) or a batched one ((P, K)).
      config: a resolved static configuration.

    Returns:
      :class:`SimResult` with a leading participant axis; equal to
      :func:`simulate_population` with the same inputs.
    """
    params = as_arrays(params)
    p0 = jnp.asarray(C.DEFAULT_P if p_default is None else p_default, jnp.float64)
    return jax.vmap(functools.partial(_single, config=config),
                    in_axes=_in_axes(keys, params, schedule, carry, noise))(
        keys, params, schedule, p0, carry, noise)


def simulate_population(keys, params: Params = Params(), schedule=None,
                        config: Config = Config(), *, noise: noise_mod.Noise | None = None,
                        carry: Carry | None = None, p_default=None) -> SimResult:
    """Simulate a population: vmapped over keys, parameters, schedules, noise.

    Args:
      keys: (P,) keys, one per participant (see :func:`participant_keys`),
        or None with explicit ``noise``.
      params: each leaf a scalar (shared) or (P,) (per participant).
      schedule: one schedule, or a batched one with knot arrays (P, K), (P, K, 2).
      config: static configuration.
      noise: explicit streams with a leading participant axis (P, n_strides, ...).
      carry: batched carry to continue from.
      p_default: (8,) default controller.

    Returns:
      :class:`SimResult` with a leading participant axis on every array.
      Row i equals ``simulate`` with row i's key, parameters and schedule.
    """
    if schedule is None:
        raise ValueError("schedule: required (a BeltSchedule or rows [t, v1, v2])")
    if noise is not None:
        batch = int(np.shape(noise.explore)[0])
        for name, arr in zip(noise._fields, noise):
            if np.shape(arr)[:1] != (batch,):
                raise ValueError(f"noise stream {name!r}: expected a leading axis of {batch}")
        for j in range(batch):
            noise_mod.validate(jax.tree_util.tree_map(lambda a: a[j], noise), config.n_strides)
        noise = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), noise)
        keys = None
    else:
        keys = _check_key(keys, None if keys is None else int(np.shape(keys)[0]))
        if keys is None:
            raise ValueError("keys: required when no explicit noise is given")
        batch = int(keys.shape[0])
    validate_params(params, batch)
    schedule = _check_schedule(schedule, batch)
    config = resolve(config, schedule, params)
    params = as_arrays(params)
    carry = _shared_index(carry)
    in_axes = _in_axes(keys, params, schedule, carry, noise)
    leaves, treedef = jax.tree_util.tree_flatten(in_axes, is_leaf=lambda x: x is None)
    sharding = row_sharding()
    pad = 0 if sharding is None else -batch % sharding.mesh.size
    if sharding is not None:
        def rows(tree, axes):
            return jax.tree_util.tree_map(
                lambda a, x: x if a is None else jax.tree_util.tree_map(
                    lambda y: _shard_rows(y, pad, sharding), x), axes, tree,
                is_leaf=lambda x: x is None)

        keys, params, schedule, _, carry, noise = rows(
            (keys, params, schedule, None, carry, noise), in_axes)
    res = _population_jit(keys, params, schedule, _p_default(p_default), carry, noise,
                          config=config, axes_def=treedef, axes_leaves=tuple(leaves),
                          mesh=None if sharding is None else sharding.mesh)
    return jax.tree_util.tree_map(lambda x: x[:batch], res) if pad else res


def row_sharding():
    """How a population's rows lie across this host's devices: a 1-D mesh over
    ``jax.local_devices()`` (axis ``"participants"``), rows split along it; None with
    one device (nothing is sharded, nothing changes)."""
    devs = jax.local_devices()
    if len(devs) < 2:
        return None
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    return NamedSharding(Mesh(np.asarray(devs), ("participants",)), PartitionSpec("participants"))


def _shard_rows(x, pad, sharding):
    """``x`` (rows on axis 0) padded with ``pad`` copies of its first row, split across
    the devices."""
    if pad:
        x = jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)])
    return jax.device_put(x, sharding)
