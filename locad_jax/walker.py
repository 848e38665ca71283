"""The walker's step: mid-stance to mid-stance (MODEL.md "One step").

Inputs are the mid-stance state ``s = (theta, omega, y, S, v_sw)``, the
step's controller nominals and the time; the step applies the feedback
controller, integrates the first half of stance, applies push-off and heel
strike, integrates the second half and prices the step.
"""

from typing import NamedTuple

import jax.numpy as jnp

from . import constants as C
from . import controller, devices, halfstep, schedule as sch


class StepOptions(NamedTuple):
    """Static options of the step.

    Attributes:
      quad: half-step numerics.
      physical_second_half: the second half of stance uses the heel-strike
        belt (physically right) instead of the push-off belt (the release).
    """

    quad: halfstep.Quadrature = halfstep.Quadrature()
    physical_second_half: bool = False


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


def swing_cost(T, v_start, v_end):
    """Swing cost of moving the foot from speed ``v_start`` to ``v_end`` in ``T``."""
    f = C.FOOT_MASS * (v_end - v_start) / (T * T)
    return C.SWING_COEF * jnp.sqrt(f * f + C.SWING_EPS ** 2)


def step(state, nominals, t0, step_odd: bool, gains, velocity_noise, schedule: sch.BeltSchedule,
         exo: devices.Exoskeleton, options: StepOptions):
    """One step from mid-stance to the next mid-stance.

    Args:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw).
      nominals: (5,) this step's (theta_end_n, omega_n, P_n, y_n, S_n).
      t0: start time.
      step_odd: static; odd steps stand on belt 1, even steps on belt 2.
      gains: (2, 4) feedback gains (rows theta_end, P).
      velocity_noise: sensed speed error added to d_omega (already scaled).
      schedule: belt schedule.
      exo: exoskeleton.
      options: static step options.

    Returns:
      ``(next_state (5,), StepOut)``. A fallen step's outputs are not
      meaningful; its ``fallen`` flag is set.
    """
    theta, omega, y, S, v_sw = (state[i] for i in range(5))
    belt_p, belt_h = (0, 1) if step_odd else (1, 0)
    vp0 = sch.speed(schedule, t0, belt_p)
    theta_e, P = controller.controls(state, nominals, vp0, gains, velocity_noise)

    # First half: single support until the leg reaches theta_e.
    h1 = halfstep.half_step(theta, omega, t0, theta_e, belt_p, schedule, exo, options.quad)
    tE, omega_e, y_e = h1.t, h1.omega, y + h1.dy
    T1 = tE - t0

    # Push-off along the trailing leg, then heel strike on the leading leg.
    ce, se = jnp.cos(theta_e), jnp.sin(theta_e)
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
    belt_2 = belt_h if options.physical_second_half else belt_p
    y_hs = y_e + D
    h2 = halfstep.half_step(-theta_e, jnp.sqrt(jnp.sum(v_ahs ** 2)), tE, jnp.zeros_like(theta_e),
                            belt_2, schedule, exo, options.quad)
    tM, omega_m, y_m = h2.t, h2.omega, y_hs + h2.dy
    T2 = tM - tE

    S_new = S + (y_m - nominals[3])
    v_AC = (y_hs - y) / T1
    v_BD = (y_m - y_e) / T2
    C1 = swing_cost(T1, v_sw, v_AC)
    C3 = swing_cost(T2, vpE, v_BD)
    E = C.B_POS * W_po + C.B_NEG * W_hs + C1 + C3

    new_state = jnp.stack([jnp.zeros_like(theta), omega_m, y_m, S_new, v_BD])
    out = StepOut(
        theta_end=theta_e, push_off=P, end_omega=omega_e, end_y=y_e,
        t_end_of_stance=tE, t_midstance=tM, first_half_time=T1, second_half_time=T2,
        step_time=T1 + T2, energy=E, work_pushoff=W_po, work_heelstrike=W_hs,
        swing_cost=C1 + C3, fallen=h1.fallen | h2.fallen,
    )
    return new_state, out
