"""How the model's programs are compiled: :func:`jit` with the package's XLA options.

On a CPU, XLA hands reductions, dots and elementwise chains to YNNPACK
(``xla_cpu_experimental_ynn_fusion_type``). The model's reductions are tiny
(a window of 30 rows, a dozen quadrature nodes), and through YNNPACK they are
slow; XLA's own loops are much faster at these sizes (docs/PERFORMANCE.md).
Copy insertion runs its region analysis
(``xla_cpu_copy_insertion_use_region_analysis``), which leaves out copies of
loop-carried buffers that the default keeps: the same numbers, fewer copies per
stride. The options apply to this package's programs only (per-program compiler
options), only on a CPU, and only where the installed XLA knows them.
"""

import functools
import os

import jax

#: XLA options of every program the package compiles on a CPU.
CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": "",
               "xla_cpu_copy_insertion_use_region_analysis": True}


@functools.lru_cache(maxsize=None)
def options() -> tuple:
    """The options for the default backend, as ``(name, value)`` pairs: :data:`CPU_OPTIONS`
    on a CPU whose XLA accepts them, else none."""
    if jax.default_backend() != "cpu":
        return ()
    try:
        jax.jit(lambda x: x + 1, compiler_options=CPU_OPTIONS).lower(1.0).compile()
    except Exception:                      # an XLA without the option
        return ()
    return tuple(CPU_OPTIONS.items())


class _Jit:
    """``jax.jit(fun, **kwargs)`` with :func:`options`, made on first use (so that
    importing the package does not start JAX's backend). Called inside another
    transformation (``jax.grad``, a user's ``jax.jit``: traced arguments), it is a
    plain nested ``jax.jit``: the outer program's options apply."""

    def __init__(self, fun, kwargs):
        self._fun, self._kwargs = fun, kwargs
        functools.update_wrapper(self, fun)

    @functools.cached_property
    def _jitted(self):
        return jax.jit(self._fun, compiler_options=dict(options()) or None, **self._kwargs)

    @functools.cached_property
    def _nested(self):
        return jax.jit(self._fun, **self._kwargs)

    def __call__(self, *args, **kwargs):
        traced = any(isinstance(x, jax.core.Tracer)
                     for x in jax.tree_util.tree_leaves((args, kwargs)))
        return (self._nested if traced else self._jitted)(*args, **kwargs)

    def __getattr__(self, name):          # lower, trace, eval_shape, ...
        return getattr(self._jitted, name)


def jit(fun=None, **kwargs):
    """:func:`jax.jit` with the package's compiler options; also a decorator
    (``@jit(static_argnums=...)``)."""
    if fun is None:
        return lambda f: _Jit(f, kwargs)
    return _Jit(fun, kwargs)


@functools.lru_cache(maxsize=None)
def cpu_info() -> dict:
    """The first processor's ``vendor_id``, ``model name``, ``cpu family``, ``model``,
    ``stepping`` and ``flags`` (``/proc/cpuinfo``); empty where there is none."""
    keep = ("vendor_id", "model name", "cpu family", "model", "stepping", "flags")
    out = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in keep:
                    out.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return out


def core_count() -> int:
    """The cores this process may use (its CPU affinity), at least 1."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity else os.cpu_count() or 1


def use_cpu_devices(n: int | None = None) -> None:
    """Split CPU work over ``n`` host devices (default: one per usable core), so that a
    population runs on every core (:func:`locad_jax.population.simulation.row_sharding`).

    Must run before JAX starts its backend; with ``--xla_force_host_platform_device_count``
    in ``XLA_FLAGS`` it does nothing.
    """
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    if n is None:
        n = core_count()
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"devices={n!r}: must be an integer >= 1")
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except Exception as err:        # the backend has started: too late in this process
        if jax.local_device_count() != n:
            raise ValueError(f"devices={n}: JAX has already started with "
                             f"{jax.local_device_count()} device(s) in this process") from err
