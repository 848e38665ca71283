"""The plant: the walker's step from mid-stance to mid-stance (docs/MODEL.md "One step").

Inputs are the mid-stance state ``s = (theta, omega, y, S, v_sw)``, the
step's controls (end-of-stance angle, push-off impulse), the time and the
environment (belts, devices); the step integrates the first half of stance,
applies push-off and heel strike, integrates the second half and prices the
step. Who chose the controls (:mod:`locad_jax.model.controller`) is not its concern.
"""

from typing import NamedTuple

import jax.numpy as jnp

from ..numerics import trig
from . import constants as C
from . import halfstep, schedule as sch
from .controller import Controls


class Environment(NamedTuple):
    """What the walker walks in during one step.

    Attributes:
      schedule: the belt schedule.
      forces: stance forces of the devices for this step (see
        :mod:`locad_jax.model.forces`); ``()`` without devices.
      foot_mass: ``(swing foot, stance foot)`` masses of this step (body
        masses; the swing component's), pricing the swing
        cost's first and second half; None: the release's ``C.FOOT_MASS``.
    """

    schedule: sch.BeltSchedule
    forces: tuple = ()
    foot_mass: tuple | None = None


class StepOut(NamedTuple):
    """Per-step outputs (scalars), non-dimensional."""

    theta_end: jnp.ndarray       # end-of-stance leg angle (rad)
    push_off: jnp.ndarray        # push-off impulse P
    end_omega: jnp.ndarray       # speed at end of stance
    end_y: jnp.ndarray           # stance-foot position at end of stance
    t_end_of_stance: jnp.ndarray
    t_midstance: jnp.ndarray
    first_half_time: jnp.ndarray
    second_half_time: jnp.ndarray
    step_time: jnp.ndarray
    energy: jnp.ndarray          # metabolic cost of the step
    work_pushoff: jnp.ndarray
    work_heelstrike: jnp.ndarray
    swing_cost: jnp.ndarray      # C1 + C3
    fallen: jnp.ndarray          # bool
    state_next: jnp.ndarray      # (5,) mid-stance state the step reaches


def lowest_height(theta_end):
    """(...) the lowest centre-of-mass height ``cos theta`` (leg lengths) of a stride's
    stance phases from its (..., 2) end-of-stance angles: within a half step theta rises
    monotonically and the new leg lands at ``-theta_e``, so the extreme angle is the
    largest ``|theta_e|`` (exact)."""
    return trig.cos(jnp.max(jnp.abs(theta_end), axis=-1))


def energy_rate(step_energy, step_time):
    """Stride-average metabolic rate ``(E1 + E2) / (T1 + T2)`` from (..., 2) arrays."""
    return jnp.sum(step_energy, axis=-1) / jnp.sum(step_time, axis=-1)


def swing_cost(T, v_start, v_end, foot_mass=C.FOOT_MASS):
    """Swing cost of moving a foot of mass ``foot_mass`` from speed ``v_start`` to ``v_end`` in ``T``."""
    f = foot_mass * (v_end - v_start) / (T * T)
    return C.SWING_COEF * jnp.sqrt(f * f + C.SWING_EPS ** 2)


def step(state, controls: Controls, t0, step_odd: bool, env: Environment, nominal_y, config):
    """One step from mid-stance to the next mid-stance.

    Args:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw).
      controls: the step's end-of-stance angle and push-off impulse.
      t0: start time.
      step_odd: static; odd steps stand on belt 1, even steps on belt 2.
      env: belts and device forces.
      nominal_y: the step's nominal mid-stance position y_n (the station-
        keeping integral S accumulates ``y - y_n``).
      config: static configuration (numerics, ``physical_second_half``).

    Returns:
      ``(next_state (5,), StepOut)``. A fallen step's outputs are not
      meaningful; its ``fallen`` flag is set.
    """
    theta, omega, y, S, v_sw = (state[i] for i in range(5))
    schedule = env.schedule
    belt_p, belt_h = (0, 1) if step_odd else (1, 0)
    theta_e, P = controls

    # First half: single support until the leg reaches theta_e.
    h1 = halfstep.half_step(theta, omega, t0, theta_e, belt_p, schedule, env.forces, config)
    tE, omega_e, y_e = h1.t, h1.omega, y + h1.dy
    T1 = tE - t0

    # Push-off along the trailing leg, then heel strike on the leading leg.
    ce, se = trig.cos(theta_e), trig.sin(theta_e)
    v_e = omega_e * jnp.stack([ce, -se])
    v_po = v_e + P * jnp.stack([se, ce])
    W_po = jnp.abs(0.5 * jnp.sum(v_po ** 2) - 0.5 * jnp.sum(v_e ** 2))
    vpE = sch.speed(schedule, tE, belt_p)
    vhE = sch.speed(schedule, tE, belt_h)
    v_hs = v_po + jnp.stack([vpE - vhE, 0.0])
    u_l = jnp.stack([-se, ce])
    v_ahs = v_hs - jnp.dot(u_l, v_hs) * u_l
    W_hs = jnp.abs(0.5 * jnp.sum(v_ahs ** 2) - 0.5 * jnp.sum(v_hs ** 2))
    D = 2.0 * se

    # Second half: new stance leg from -theta_e to mid-stance.
    belt_2 = belt_h if config.physical_second_half else belt_p
    y_hs = y_e + D
    h2 = halfstep.half_step(-theta_e, jnp.sqrt(jnp.sum(v_ahs ** 2)), tE, jnp.zeros_like(theta_e),
                            belt_2, schedule, env.forces, config)
    tM, omega_m, y_m = h2.t, h2.omega, y_hs + h2.dy
    T2 = tM - tE

    S_new = S + (y_m - nominal_y)
    v_AC = (y_hs - y) / T1
    v_BD = (y_m - y_e) / T2
    m_swing, m_stance = (C.FOOT_MASS, C.FOOT_MASS) if env.foot_mass is None else env.foot_mass
    C1 = swing_cost(T1, v_sw, v_AC, m_swing)
    C3 = swing_cost(T2, vpE, v_BD, m_stance)
    E = C.B_POS * W_po + C.B_NEG * W_hs + C1 + C3

    new_state = jnp.stack([jnp.zeros_like(theta), omega_m, y_m, S_new, v_BD])
    out = StepOut(
        theta_end=theta_e, push_off=P, end_omega=omega_e, end_y=y_e,
        t_end_of_stance=tE, t_midstance=tM, first_half_time=T1, second_half_time=T2,
        step_time=T1 + T2, energy=E, work_pushoff=W_po, work_heelstrike=W_hs,
        swing_cost=C1 + C3, fallen=h1.fallen | h2.fallen, state_next=new_state,
    )
    return new_state, out
