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

XLA moves work on values from outside a loop out of it (loop-invariant code
motion), which would do that work every time; what ``fn`` computes from the
``operands`` given to :func:`when` stays inside (they pass through a select on
the loop's own predicate, which changes no value).
"""

import jax
import jax.numpy as jnp


def when(pred, fn, otherwise, *operands):
    """``fn(*operands)`` where ``pred`` (() bool), else ``otherwise`` (a pytree like
    ``fn``'s result); ``operands``: pytrees of arrays whose work must stay inside."""

    def body(c):
        live = c[0]
        ops = jax.tree_util.tree_map(lambda x: jnp.where(live, x, jnp.zeros_like(x)), operands)
        return jnp.zeros_like(live), fn(*ops)

    return jax.lax.while_loop(lambda c: c[0], body, (jnp.asarray(pred), otherwise))[1]
