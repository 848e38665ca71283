"""Public entry points: one participant (``simulate``) and a population.

``simulate`` runs :func:`locad_jax.population.loop.run` for one participant;
``simulate_population`` vmaps it over participants' keys, parameters (any
leaf of :class:`Params` with a leading axis), schedules and noise, and splits
the rows over this host's devices. Both are jitted here, at the public
boundary, after :func:`locad_jax.population.inputs.prepare` has checked the
inputs and resolved the configuration.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..model import noise as noise_mod
from ..model.config import Config
from ..model import constants as C
from ..model.params import Params, as_arrays, batch_axes
from ..model.stride import Carry, init_carry
from ..model.components import BUILTIN
from ..numerics import compiler, programs
from . import inputs as inp
from .loop import SimResult, run

_single_jit = compiler.jit(run, static_argnames=("config", "checkpoint"))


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

    Examples:
      >>> from locad_jax import simulate, Config, participant_keys
      >>> res = simulate(participant_keys(0, 1)[0], schedule=[[0, -0.35, -0.35]],
      ...                config=Config(n_strides=40))
      >>> res.records["J"].shape
      (40,)
    """
    x = inp.prepare(key, params, schedule, config, noise=noise, carry=carry, p_default=p_default)
    return _single_jit(*x.arguments(), config=x.config)


def init_population_carry(schedule, config: Config, n: int, p_default=None,
                          params: Params = Params()) -> Carry:
    """Batched initial carry of ``n`` participants (one schedule or a batched one).

    Passing it as ``carry`` from the first chunk on keeps one compiled program
    for every chunk of a long run.
    """
    params, schedule, config, p0 = inp.check_run(params, schedule, config, n, p_default=p_default)
    return _init_population_jit(schedule, params, p0, config=config, n=n)


def _init_population(schedule, params, p0, *, config, n):
    axes = (0 if schedule.t.ndim == 2 else None, batch_axes(params))
    if any(a == 0 for a in jax.tree_util.tree_leaves(axes)):
        return jax.vmap(lambda s, p: init_carry(s, config, p0, p), in_axes=axes)(schedule, params)
    c = init_carry(schedule, config, p0, params)
    return jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (n,) + a.shape), c)


#: One compiled program per shape (not one per operation, as when run eagerly).
_init_population_jit = compiler.jit(_init_population, static_argnames=("config", "n"))


def _population(keys, params, schedule, p_default, carry, noise, *, config, axes_def,
                axes_leaves, checkpoint=None, mesh=None):
    """The vmapped population; with a ``mesh``, each device runs its own rows
    (``shard_map``): its loops stop on its own rows, with no step in lock with the others."""
    in_axes = jax.tree_util.tree_unflatten(axes_def, axes_leaves)
    fn = functools.partial(_in_blocks, functools.partial(run, config=config,
                                                         checkpoint=checkpoint), in_axes)
    if mesh is not None:
        rows = jax.sharding.PartitionSpec(mesh.axis_names[0])
        specs = jax.tree_util.tree_map(lambda a: jax.sharding.PartitionSpec() if a is None
                                       else rows, in_axes, is_leaf=lambda a: a is None)
        fn = jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=rows, check_vma=False)
    return fn(keys, params, schedule, p_default, carry, noise)


#: Rows a device computes at a time: more rows run as a loop over blocks of this many (a
#: block's carry stays in the core's cache, and its stride loop is one kernel:
#: docs/PERFORMANCE.md). A row's bits are the same in any block of a multiple of 8 rows.
DEVICE_BLOCK_ROWS = 128


def _in_blocks(fn, in_axes, *args):
    """``jax.vmap(fn, in_axes)(*args)``; with more rows than :data:`DEVICE_BLOCK_ROWS`,
    as ``lax.map`` over blocks of that many rows (the rest as one block of fewer)."""
    flat_axes, tree = jax.tree_util.tree_flatten(in_axes, is_leaf=lambda a: a is None)
    parts = tree.flatten_up_to(args)
    mapped = [i for i, a in enumerate(flat_axes) if a is not None]
    rows = jax.tree_util.tree_leaves(parts[mapped[0]])[0].shape[0]
    if rows <= DEVICE_BLOCK_ROWS:
        return jax.vmap(fn, in_axes=in_axes)(*args)

    def row(xs):
        full = list(parts)
        for i, x in zip(mapped, xs):
            full[i] = x
        return fn(*tree.unflatten(full))

    return jax.lax.map(row, [parts[i] for i in mapped], batch_size=DEVICE_BLOCK_ROWS)


_population_jit = compiler.jit(_population, static_argnames=(
    "config", "axes_def", "axes_leaves", "checkpoint", "mesh"))


def _axes(x: inp.Inputs):
    leaves, treedef = jax.tree_util.tree_flatten(x.axes(), is_leaf=lambda a: a is None)
    return treedef, tuple(leaves)


def simulate_population_traced(keys, params: Params, schedule, config: Config, *,
                               noise: noise_mod.Noise | None = None, carry: Carry | None = None,
                               p_default=None, checkpoint: int | None = None) -> SimResult:
    """:func:`simulate_population` without checks or jit, for use inside JAX transforms.

    ``params`` may hold tracers (``jax.jvp``, ``jax.grad``, ``jax.vmap`` over
    them). Nothing is checked: pass a configuration resolved with concrete
    values (``prepare(...).config`` or :func:`locad_jax.model.config.resolve`)
    and a schedule of float64 arrays (:func:`locad_jax.model.schedule.make_schedule`).

    Args:
      keys: (P,) keys, or None with explicit ``noise`` (P, n_strides, ...).
      params: each leaf shared (its declared shape) or per participant (leading P).
      schedule: one schedule (knots (K,)) or a batched one ((P, K)).
      config: a resolved static configuration.
      checkpoint: strides per checkpointed block (reverse mode), or None.

    Returns:
      :class:`SimResult` with a leading participant axis; equal to
      :func:`simulate_population` with the same inputs.
    """
    p0 = jnp.asarray(C.DEFAULT_P if p_default is None else p_default, jnp.float64)
    x = inp.Inputs(keys, as_arrays(params.complete()), schedule, p0, carry, noise, config,
                   None if keys is None else keys.shape[0])
    return jax.vmap(functools.partial(run, config=config, checkpoint=checkpoint),
                    in_axes=x.axes())(*x.arguments())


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
    x = inp.prepare(keys, params, schedule, config, noise=noise, carry=carry,
                    p_default=p_default, population=True)
    axes_def, axes_leaves = _axes(x)
    args = x.arguments()
    sharding = row_sharding()
    pad = 0 if sharding is None else -x.batch % sharding.mesh.size
    if sharding is not None:
        args = jax.tree_util.tree_map(
            lambda a, arg: arg if a is None else jax.tree_util.tree_map(
                lambda y: _shard_rows(y, pad, sharding), arg), x.axes(), args,
            is_leaf=lambda a: a is None)
    static = dict(config=x.config, axes_def=axes_def, axes_leaves=axes_leaves,
                  mesh=None if sharding is None else sharding.mesh)
    res = programs.call(_population_jit, "population", args, static,
                        cacheable=all(c in BUILTIN for c in x.config.components))
    return jax.tree_util.tree_map(lambda a: a[:x.batch], res) if pad else res


def row_sharding():
    """How a population's rows lie across this host's devices: a 1-D mesh over
    ``jax.local_devices()`` (axis ``"participants"``), rows split along it; None with
    one device (nothing is sharded, nothing changes)."""
    devs = jax.local_devices()
    if len(devs) < 2:
        return None
    mesh = jax.sharding.Mesh(np.asarray(devs), ("participants",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("participants"))


def _shard_rows(x, pad, sharding):
    """``x`` (rows on axis 0) padded with ``pad`` copies of its first row, split across
    the devices."""
    if pad:
        x = jnp.concatenate([x, jnp.repeat(x[:1], pad, axis=0)])
    return jax.device_put(x, sharding)
