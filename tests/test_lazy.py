"""Work done only where needed (:mod:`locad_jax.numerics.lazy`)."""

import re

import jax
import jax.numpy as jnp
import numpy as np

import locad_jax  # noqa: F401  (float64)
from locad_jax.numerics import compiler, lazy


def _inside_while_bodies(hlo: str, op: str) -> list:
    """For each computation of compiled ``hlo`` holding an ``op`` instruction: whether
    it is a while loop's body or called (transitively) from one."""
    comps, calls, name = {}, {}, None
    for line in hlo.splitlines():
        head = re.match(r"^(?:ENTRY )?%([\w.\-]+) ", line)
        if head and line.rstrip().endswith("{"):
            name = head.group(1)
            comps[name], calls[name] = [], set()
        elif name is not None:
            comps[name].append(line)
            calls[name].update(re.findall(r"(?:calls|to_apply|body|condition)=%([\w.\-]+)", line))
    bodies = {b for lines in comps.values() for line in lines
              for b in re.findall(r"body=%([\w.\-]+)", line)}
    reach, todo = set(), list(bodies)
    while todo:
        c = todo.pop()
        if c not in reach:
            reach.add(c)
            todo.extend(calls.get(c, ()))
    return [c in reach for c, lines in comps.items() if any(f" {op}(" in ln for ln in lines)]


def test_work_on_the_operands_stays_in_the_loop():
    M = jnp.asarray(np.random.default_rng(0).normal(size=(12, 13)))
    f = compiler.jit(jax.vmap(lambda p, x: lazy.when(p, lambda x: x @ M, jnp.zeros(13), x)))
    pred = jnp.asarray([True, False, True, False])
    x = jnp.asarray(np.random.default_rng(1).normal(size=(4, 12)))
    out = np.asarray(f(pred, x))
    np.testing.assert_array_equal(out[[1, 3]], 0.0)
    np.testing.assert_allclose(out[[0, 2]], np.asarray(x)[[0, 2]] @ np.asarray(M), rtol=1e-13)
    placed = _inside_while_bodies(f.lower(pred, x).compile().as_text(), "dot")
    assert placed and all(placed)      # the product is computed only where the loop runs
