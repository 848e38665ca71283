"""The model's side of a fit: what it compares with the observations (step length
asymmetry, per-leg step lengths in metres, the energy rate through the calorimetry
lag), from the simulation's records, in JAX."""

from __future__ import annotations

from ...model.walker import energy_rate
from ..measures import calorimetry, step_length_asymmetry, step_lengths


#: What a fit compares (``target``): the step length asymmetry, or the fast and slow legs'
#: step lengths in metres (the model's through the protocol's leg length), or the energy
#: time course alone (the observations are an energy table, :func:`load_energy`).
TARGETS = ("step_length_asymmetry", "step_lengths", "energy")

def model_sla(records):
    """(K, R) step length asymmetry of the records ``theta_end`` (K, R, 2) and
    ``v_belt`` (K, R, 2): the table's ``step_length_asymmetry``, in JAX (NaN from a
    participant's fall on, as the table)."""
    import jax.numpy as jnp

    sla = step_length_asymmetry(records["theta_end"], records["v_belt"])
    return jnp.where(records["fallen"], jnp.nan, sla)


def model_step_lengths(records, leg_length):
    """(K, R, 2) the fast and the slow leg's step lengths (m) of the records ``theta_end``
    and ``v_belt`` (fast: the step landing on the belt faster at the stride's start, belt 1
    when tied; :data:`SLA_CONVENTION`), NaN from a participant's fall on."""
    import jax.numpy as jnp

    D = step_lengths(records["theta_end"]) * leg_length          # odd (lands on belt 2), even
    v = records["v_belt"]
    belt2_fast = (jnp.abs(v[..., 1]) > jnp.abs(v[..., 0]))[..., None]
    fast_slow = jnp.where(belt2_fast, D, D[..., ::-1])
    return jnp.where(records["fallen"][..., None], jnp.nan, fast_slow)


def model_energy(records, onset=-1, tau=1.0):
    """(K, R) the energy rate as calorimetry sees it (the table's
    ``metabolic_rate_calorimetry``: :func:`~locad_jax.workflows.measures.calorimetry` of the
    stride energy rate, lag ``tau`` in time units), or its percent change from stride
    ``onset`` (>= 0), per participant; NaN from a participant's fall on. ``onset`` and
    ``tau`` may be traced (one compiled program for every fit)."""
    import jax
    import jax.numpy as jnp

    rate = energy_rate(records["step_energy"], records["step_time"])
    lagged = jax.vmap(lambda r, t: calorimetry(r, t, tau))(rate, records["t_end"])
    ref = jnp.take(lagged, jnp.maximum(onset, 0), axis=1)[:, None]
    lagged = jnp.where(onset >= 0, 100.0 * (lagged / ref - 1.0), lagged)
    return jnp.where(records["fallen"], jnp.nan, lagged)


#: What the model side of a fit computes, per condition (the last axis of
#: :func:`model_values`): the asymmetry, the fast and slow legs' step lengths (m), the
#: energy (:func:`model_energy`). A fit compares some of them (:func:`channels`).
CHANNELS = ("step_length_asymmetry", "step_length_fast", "step_length_slow", "energy")


def channels(target: str, energy: bool) -> tuple:
    """Indices into :data:`CHANNELS` a fit compares: the ``target``'s (:data:`TARGETS`),
    then the energy's when an energy table is fitted jointly (``energy``)."""
    own = {"step_length_asymmetry": (0,), "step_lengths": (1, 2), "energy": (3,)}[target]
    return own + ((3,) if energy and target != "energy" else ())


def model_values(records, leg_length=1.0, onset=-1, tau=1.0):
    """(K, R, 4) every channel of :data:`CHANNELS` per participant and stride: the step
    length asymmetry (:func:`model_sla`), the fast and slow step lengths in metres
    (:func:`model_step_lengths`), the energy (:func:`model_energy`: the rate through the
    calorimetry lag ``tau``, or its percent change from stride ``onset``)."""
    import jax.numpy as jnp

    return jnp.concatenate([model_sla(records)[..., None],
                            model_step_lengths(records, leg_length),
                            model_energy(records, onset, tau)[..., None]], axis=-1)


def population_curve(records, leg_length=1.0, onset=-1, tau=1.0):
    """(R, 4) mean of :func:`model_values` over participants still walking (NaN where
    none is)."""
    import jax.numpy as jnp

    y = model_values(records, leg_length, onset, tau)
    ok = jnp.isfinite(y)
    n = ok.sum(axis=0)
    return jnp.where(n > 0, jnp.where(ok, y, 0.0).sum(axis=0) / jnp.maximum(n, 1), jnp.nan)
