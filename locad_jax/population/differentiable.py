"""Derivatives of a population run's scalar objective with respect to named parameters.

:func:`gradient_function` builds, once, a jitted ``theta -> (value, gradient)``
of a scalar objective of a population run (participants' noise fixed by
their keys: common random numbers, the same across evaluations), with
respect to the named parameters flattened into one vector ``theta``;
:func:`value_and_grad` evaluates it once and returns the gradient by name.
A fit calls the function it returns at each step (one compilation).

Modes: ``"forward"`` (``jax.jacfwd``: one tangent per entry of ``theta``,
cheap to compile, cost growing with the number of entries), ``"reverse"``
(``jax.value_and_grad`` through :func:`simulate_population_checkpointed`: a
scan over blocks of ``block`` strides whose body is checkpointed, so the
backward pass stores one carry per block and rematerialises the strides of
one block at a time; memory grows with ``n_strides / block + block``, not
with ``n_strides``; the half steps differentiate through their explicit
Jacobians, ``Config.half_step_jacobian``, which keeps the program quick to
compile), ``"auto"``: forward for at most :data:`FORWARD_MAX_ENTRIES`
entries, reverse above.

Flattening: the named leaves are taken in the order given, each raveled in
C order (``gains`` (2, 4) gives ``gains[0,0], gains[0,1], ..., gains[1,3]``);
:attr:`GradientFunction.labels` names each entry and
:meth:`GradientFunction.unflatten` turns a flat vector back into
``{name: array of the leaf's shape}``.

With hard switches the derivative of a single run is dominated by them
(docs/DIFFERENTIABLE.md); use ``Config(relax=T)`` (:mod:`locad_jax.numerics.relax`)
and/or average over participants.

A component whose parameters are differentiated must be selected in the
configuration (``Config(devices=("exo",))`` to differentiate with respect
to ``exo.magnitude``, even at magnitude 0).
"""

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import noise as noise_mod
from ..model import registry
from ..model import schedule as sch
from ..model import spec as sp
from ..model.component import SLOTS
from ..model.config import Config
from ..model.params import Params, specs
from ..numerics import compiler
from . import inputs as inp
from .loop import SimResult
from .simulation import simulate_population_traced
from .streams import participant_keys

MODES = ("auto", "forward", "reverse")
#: ``mode="auto"`` uses forward mode up to this many flattened entries, reverse above.
FORWARD_MAX_ENTRIES = 4
#: Default strides per checkpointed block of the reverse mode.
DEFAULT_BLOCK = 50


def simulate_population_checkpointed(keys, params: Params, schedule: sch.BeltSchedule,
                                     config: Config, *, block: int = DEFAULT_BLOCK,
                                     noise: noise_mod.Noise | None = None, carry=None,
                                     p_default=None) -> SimResult:
    """:func:`~locad_jax.population.simulation.simulate_population_traced` with the stride
    loop checkpointed in blocks of ``block`` strides (for reverse mode).

    The same inputs (resolved config, float64 schedule, nothing checked) and
    the same result; under ``jax.grad`` the backward pass keeps one carry per
    block and recomputes each block's strides. ``block`` must be a multiple of
    ``config.record_every``.
    """
    return simulate_population_traced(keys, params, schedule, config, noise=noise, carry=carry,
                                      p_default=p_default, checkpoint=block)


def forward_gradients(f: Callable, z):
    """Values and gradients of independent rows by forward mode: for ``f(z) -> (values (U,),
    aux)`` with ``z`` (U, n) whose row u affects only ``values[u]``, returns ``(values (U,),
    gradients (U, n), aux)``: one ``jax.jvp`` per column, its tangent the same unit vector
    for every row."""
    n = z.shape[1]
    basis = jnp.broadcast_to(jnp.eye(n)[:, None, :], (n,) + z.shape)
    vals, tans, aux = jax.vmap(lambda t: jax.jvp(f, (z,), (t,), has_aux=True),
                               out_axes=(None, 0, None))(basis)
    return vals, tans.T, aux


class GradientFunction(NamedTuple):
    """A compiled ``theta -> (value, gradient)`` of a population objective.

    Attributes:
      fun: ``fun(theta (n,)) -> (value (), gradient (n,))``, jitted.
      value: ``value(theta) -> ()``, jitted (the objective alone).
      x0: (n,) the named parameters' values in ``params``, flattened.
      names: the parameter names, in order.
      labels: (n,) name of each flattened entry (``gains[0,1]``).
      shapes: each named leaf's shape.
      mode: "forward" or "reverse" (resolved from "auto").
      block: strides per checkpointed block (reverse mode).
      config: the resolved configuration the run uses.
    """

    fun: Callable
    value: Callable
    x0: np.ndarray
    names: tuple
    labels: tuple
    shapes: tuple
    mode: str
    block: int
    config: Config

    def __call__(self, theta=None):
        return self.fun(self.x0 if theta is None else jnp.asarray(theta, jnp.float64))

    def unflatten(self, flat) -> dict:
        """``{name: array of the leaf's shape}`` from a flat (n,) vector."""
        out, j = {}, 0
        for name, shape in zip(self.names, self.shapes):
            size = int(np.prod(shape, dtype=int))
            out[name] = jnp.reshape(jnp.asarray(flat)[j:j + size], shape)
            j += size
        return out


class Gradient(NamedTuple):
    """Value and gradient of a population objective at one point.

    Attributes:
      value: () the objective.
      grad: ``{name: array of the leaf's shape}``.
      flat: (n,) the gradient flattened (order of ``labels``).
      labels: (n,) name of each flattened entry.
      mode: the mode used.
    """

    value: jnp.ndarray
    grad: dict
    flat: jnp.ndarray
    labels: tuple
    mode: str


def _labels(name, shape):
    if not shape:
        return [name]
    return [f"{name}[{','.join(map(str, ix))}]" for ix in np.ndindex(*shape)]


def _setter(params: Params, names):
    """``(x0, labels, shapes, set(theta) -> Params)`` for the named leaves of ``params``."""
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    known = specs(params)
    if not names:
        raise ValueError("names: give at least one parameter name to differentiate")
    for name in names:
        if name not in known:
            raise ValueError(f"names: unknown parameter {name!r}; known: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"names: {names!r} lists a parameter twice")
    values = [np.asarray(known[name].value, np.float64) for name in names]
    shapes = tuple(v.shape for v in values)
    x0 = np.concatenate([v.ravel() for v in values])
    labels = tuple(lab for name, s in zip(names, shapes) for lab in _labels(name, s))

    def put(theta):
        prm, j = params, 0
        for name, shape in zip(names, shapes):
            size = int(np.prod(shape, dtype=int))
            prm = sp.replace(prm, name, jnp.reshape(theta[j:j + size], shape))
            j += size
        return prm

    return names, x0, labels, shapes, put


def gradient_function(objective: Callable, names, *, schedule, config: Config = Config(),
                      params: Params = Params(), keys=None, seed: int = 0,
                      participants: int = 1, noise: noise_mod.Noise | None = None,
                      p_default=None, mode: str = "auto",
                      block: int | None = None) -> GradientFunction:
    """Build the compiled value-and-gradient of ``objective`` over the named parameters.

    Args:
      objective: ``objective(result: SimResult) -> ()`` or ``(P,)``; a
        per-participant vector is averaged over the population (a
        population-averaged objective). Must be a JAX function of the result.
      names: parameter names (dotted, e.g. ``"exo.magnitude"``) to
        differentiate; shaped leaves are flattened (module docstring).
      schedule: a :class:`BeltSchedule` or rows ``[t, v1, v2]`` (shared).
      config: static configuration (e.g. ``Config(n_strides=1000, relax=1e-2)``).
      params: the parameters (the named ones are the point ``x0``); leaves
        may be per participant (leading axis P).
      keys: (P,) participant keys, or None: ``participant_keys(seed, participants)``.
        Fixed for every evaluation (common random numbers).
      noise: explicit noise streams (P, n_strides, ...) instead of keys.
      mode: "auto", "forward" or "reverse".
      block: strides per checkpointed block in reverse mode (1 .. n_strides;
        None: ``min(DEFAULT_BLOCK, n_strides)``).

    Returns:
      :class:`GradientFunction` (call it with a flat ``theta``; no argument: at ``x0``).

    Raises:
      ValueError: unknown or repeated parameter name (``names``), bad
        ``mode``, ``block``, ``participants``, keys or parameters.
    """
    if mode not in MODES:
        raise ValueError(f"mode={mode!r}: must be one of {MODES}")
    if block is None:
        block = min(DEFAULT_BLOCK, config.n_strides)
    if not isinstance(block, (int, np.integer)) or isinstance(block, bool) \
            or not 1 <= block <= config.n_strides:
        raise ValueError(f"block={block!r}: must be an integer in [1, n_strides={config.n_strides}]")
    names, x0, labels, shapes, put = _setter(params, names)
    for name in names:
        group = name.partition(".")[0] if "." in name else None
        owner = None if group is None else registry.owner(group)
        if owner is not None and owner.name not in config.selected:
            field = SLOTS[owner.slot].field
            raise ValueError(f"names: {name!r} belongs to component {owner.name!r}, which "
                             f"config {field}={getattr(config, field)!r} does not select "
                             "(select it to differentiate with respect to its parameters)")
    if not isinstance(block, (int, np.integer)) or block % config.record_every:
        raise ValueError(f"block={block!r}: must be a multiple of record_every="
                         f"{config.record_every}")
    if noise is None and keys is None:
        if not isinstance(participants, (int, np.integer)) or participants < 1:
            raise ValueError(f"participants={participants!r}: must be an integer >= 1")
        keys = participant_keys(seed, int(participants))
    x = inp.prepare(keys, params, schedule, config, noise=noise, p_default=p_default,
                    population=True)
    keys, noise, schedule, config, batch = x.keys, x.noise, x.schedule, x.config, x.batch
    if x.schedule.t.ndim != 1:
        raise ValueError("schedule: gradient functions take one schedule shared by the "
                         "population")
    if mode == "auto":
        mode = "forward" if x0.size <= FORWARD_MAX_ENTRIES else "reverse"
    if mode == "reverse":   # half steps differentiate through their Jacobians (compile time)
        config = config.replace(half_step_jacobian=True)
    p0 = x.p_default

    def scalar(out):
        out = jnp.asarray(out)
        if out.ndim == 1 and out.shape[0] == batch:
            out = jnp.mean(out)
        if out.shape != ():
            raise ValueError(f"objective: must return a scalar or one value per participant "
                             f"({batch},), got shape {out.shape}")
        return out

    def value(theta, checkpointed):
        prm = put(theta)
        if checkpointed:
            res = simulate_population_checkpointed(keys, prm, schedule, config, block=block,
                                                   noise=noise, p_default=p0)
        else:
            res = simulate_population_traced(keys, prm, schedule, config, noise=noise,
                                             p_default=p0)
        return scalar(objective(res))

    if mode == "forward":
        def fun(theta):
            f = functools.partial(value, checkpointed=False)
            # jacfwd with the value as auxiliary output: one pass for value and all tangents.
            grad, v = jax.jacfwd(lambda t: (lambda y: (y, y))(f(t)), has_aux=True)(theta)
            return v, grad
    else:
        fun = jax.value_and_grad(functools.partial(value, checkpointed=True))
    return GradientFunction(compiler.jit(fun), compiler.jit(functools.partial(value, checkpointed=False)),
                            x0, names, labels, shapes, mode, int(block), config)


def value_and_grad(objective: Callable, names, *, schedule, config: Config = Config(),
                   params: Params = Params(), keys=None, seed: int = 0, participants: int = 1,
                   noise: noise_mod.Noise | None = None, p_default=None, mode: str = "auto",
                   block: int | None = None) -> Gradient:
    """Value and gradient of ``objective`` at ``params`` (see :func:`gradient_function`).

    Examples:
      >>> import locad_jax as lj
      >>> g = lj.value_and_grad(lambda r: r.records["J"][:, -1], ["learning_rate"],
      ...                       schedule=[[0, -0.35, -0.35]],
      ...                       config=lj.Config(n_strides=40, record=("J",)))
      >>> sorted(g.grad)
      ['learning_rate']
    """
    gf = gradient_function(objective, names, schedule=schedule, config=config, params=params,
                           keys=keys, seed=seed, participants=participants, noise=noise,
                           p_default=p_default, mode=mode, block=block)
    v, flat = gf()
    return Gradient(v, gf.unflatten(flat), flat, gf.labels, gf.mode)
