"""Work done only where it is needed, also under ``vmap``.

``jax.lax.cond`` under ``vmap`` with a batched predicate computes both
branches for every participant. :func:`when` instead runs its function in a
``lax.while_loop`` that runs once or not at all: under ``vmap`` once when the
predicate holds for any participant (the others keep ``otherwise``), else
not at all. That pays where the predicate is rare and shared, as events in a
half step are (a belt-speed knot falls in few half steps) or the learner's
periodic refresh (all participants share the stride index). A while loop
cannot be transposed: callers that ``jax.grad`` must carry their own
derivative rule (:func:`locad_jax.model.halfstep.half_step`,
:func:`locad_jax.model.components.learner.refresh`), unless nothing differentiated flows into
it (the blocks of noise in :mod:`locad_jax.population.simulation`, drawn from keys).
"""

import jax
import jax.numpy as jnp


def when(pred, fn, otherwise):
    """``fn()`` where ``pred`` (() bool), else ``otherwise`` (a pytree like ``fn()``'s)."""
    return jax.lax.while_loop(lambda c: c[0], lambda c: (jnp.zeros_like(c[0]), fn()),
                              (jnp.asarray(pred), otherwise))[1]
