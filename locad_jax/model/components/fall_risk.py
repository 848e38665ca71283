"""The fall-risk objective of the lab's follow-up model (slot ``objective``).

Kang, Mitra & Seethapathi, "Safety prioritization shapes locomotor adaptation and
performance" (preprint "Fall risk-aware adaptation explains suboptimal locomotor
performance"; MIT-Motor-Control/invLocAd, docs/model.md): the learner's cost is

    J = J0 + w Phi            (their eq. 2)

with ``J0`` the release's energy-plus-symmetry cost
(:data:`~locad_jax.model.components.objectives.ENERGY_SYMMETRY`) and ``Phi`` a fall-risk
penalty over the stride's stance phases:

* ``fall_risk`` (centre-of-mass margin): ``Phi = mean_k clip((h_safe - h_k) /
  max(h_safe - h_ground, eps), 0, 1) ** power`` with ``h_k`` the lowest centre-of-mass
  height ``L cos(theta)`` (leg lengths) of stance segment ``k``;
* ``fall_risk_capture`` (capture point): ``Phi = mean_k clip((X_k - limit) / max(scale,
  eps), 0, 1) ** power`` with ``X_k`` the largest ``|x + v / omega0|`` of segment ``k``
  (``x = sin theta``, ``v = omega cos theta`` in leg lengths and ``sqrt(g L)``,
  ``omega0 = sqrt(g / L) = 1``).

The segments are those of a stride's window from mid-stance to mid-stance, as the
follow-up's: the first leg's second half of stance (mid-stance to its end, ``theta`` from
0 to ``theta_e1``), the second leg's whole stance (heel strike at ``-theta_e1`` to its end
at ``theta_e2``) and the first leg's first half (``-theta_e2`` to mid-stance). Within a
half step ``theta`` rises monotonically (a walker whose speed reaches 0 has fallen), and
the new leg lands at ``-theta_e`` (MODEL.md, step 6), so the extreme of the height is
exact from the end-of-stance angles: ``h = cos(theta_e1)``, ``cos(max(theta_e1,
theta_e2))``, ``cos(theta_e2)``. The capture point's extreme is taken at the half steps'
ends (end of stance before push-off, mid-stance), where it lies whenever ``x + v`` rises
over the half step: ``d(x + v)/d theta = cos theta (1 + sin theta / omega) - omega sin
theta`` is positive for ``0 <= theta < 0.75`` at ``omega < 1`` (the half step to the end
of stance), and after heel strike (``theta < 0``) while the speed is not near stalling
(``omega`` above about ``|sin theta|``); inside a half step it is not checked.

``weight`` 0 (the default) leaves ``J = J0`` bitwise (Phi is computed but not added).
``energy_scaled`` 1 multiplies Phi by the stride's energy rate (their
``fallPenaltyScaleToEnergy``), 0 not; values in between blend the two.
"""

from typing import Annotated, NamedTuple

import jax.numpy as jnp

from ...numerics import portable, trig
from ..component import Column, Component, Record
from ..spec import Spec
from ..walker import lowest_height
from .objectives import stride_cost


class FallRiskParams(NamedTuple):
    """The fall-risk term's settings (``Params.fall_risk``); heights in leg lengths."""

    weight: Annotated[float, Spec("weight w of the fall-risk penalty Phi in J = J0 + w Phi", "cost units", lo=0.0)] = 0.0
    h_safe: Annotated[float, Spec("centre-of-mass height below which the penalty starts", "leg lengths", 0.0, 1.0)] = 0.95
    h_ground: Annotated[float, Spec("height at which the penalty reaches 1", "leg lengths", 0.0, 1.0)] = 0.90
    power: Annotated[float, Spec("exponent of the clipped penalty", "", lo=0.0)] = 2.0
    eps: Annotated[float, Spec("floor of the penalty's denominator (h_safe - h_ground, or scale)", "leg lengths", lo=0.0)] = 1e-6
    energy_scaled: Annotated[float, Spec("1: Phi times the stride's energy rate (their fallPenaltyScaleToEnergy); 0: not", "", 0.0, 1.0)] = 0.0
    capture_limit: Annotated[float, Spec("fall_risk_capture: |x + v / omega0| above which the penalty starts", "leg lengths", lo=0.0)] = 1.0
    capture_scale: Annotated[float, Spec("fall_risk_capture: excess over the limit at which the penalty reaches 1", "leg lengths", lo=0.0)] = 1.0


def segment_heights(theta_end):
    """(..., 3) the lowest centre-of-mass height (leg lengths) of the stride's three stance
    segments from its (..., 2) end-of-stance angles (exact; see the module)."""
    a = jnp.abs(theta_end)
    return trig.cos(jnp.stack([a[..., 0], jnp.maximum(a[..., 0], a[..., 1]), a[..., 1]], -1))


def capture_points(theta_end, end_omega, mid_omega):
    """(..., 3) the largest ``|x + v|`` (leg lengths) of the three stance segments, from
    each step's (..., 2) end-of-stance angle, speed at the end of stance and speed at the
    mid-stance it reaches: ``x + v`` rises over each half step (see the module), so a
    segment's largest value is at its half steps' ends: the end of stance (``sin theta_e +
    omega_e cos theta_e``) and the mid-stance (``omega_m``)."""
    end = jnp.abs(trig.sin(theta_end) + end_omega * trig.cos(theta_end))
    mid = jnp.abs(mid_omega)
    return jnp.stack([end[..., 0], jnp.maximum(mid[..., 0], end[..., 1]), mid[..., 1]], -1)


def penalty(excess, width, fr: FallRiskParams):
    """``clip(excess / max(width, eps), 0, 1) ** power``, elementwise."""
    return portable.power(jnp.clip(excess / jnp.maximum(width, fr.eps), 0.0, 1.0), fr.power)


def margin_penalty(theta_end, fr: FallRiskParams):
    """() Phi of the centre-of-mass margin from the stride's (2,) end-of-stance angles."""
    h = segment_heights(theta_end)
    return jnp.mean(penalty(fr.h_safe - h, fr.h_safe - fr.h_ground, fr), axis=-1)


def _cost(phi_fn):
    def cost(state, inputs, params):
        o, fr = inputs.outs, params.fall_risk
        J0, f_energy = stride_cost(o.energy, o.step_time, o.theta_end, params.lambda_energy)
        phi = phi_fn(o, inputs, fr) * (1.0 - fr.energy_scaled + fr.energy_scaled * f_energy)
        return state, jnp.where(fr.weight == 0.0, J0, J0 + fr.weight * phi)
    return cost


def _margin(o, inputs, fr):
    return margin_penalty(o.theta_end, fr)


def _capture(o, inputs, fr):
    x = capture_points(o.theta_end, o.end_omega, o.state_next[:, 1])
    return jnp.mean(penalty(x - fr.capture_limit, fr.capture_scale, fr), axis=-1)


def _record(phi_fn):
    def record(state, inputs, params):
        o = inputs.outs
        return state, {"com_height_min": lowest_height(o.theta_end),
                       "fall_risk_penalty": phi_fn(o, inputs, params.fall_risk)}
    return record


RECORDS = (
    Record("com_height_min", (), "leg lengths", "lowest centre-of-mass height L cos(theta) "
           "over the stride's stance phases (exact from the end-of-stance angles)",
           (Column("com_height_min", "fall-risk objective: lowest centre-of-mass height of "
                                     "the stride's stance phases, leg lengths"),)),
    Record("fall_risk_penalty", (), "", "the fall-risk penalty Phi of the stride (before "
           "its weight and any energy scaling)",
           (Column("fall_risk_penalty", "fall-risk objective: the stride's penalty Phi "
                                        "(0 to 1, before its weight)"),)),
)

MARGIN = Component(
    "fall_risk", "objective", params=FallRiskParams, group="fall_risk",
    hooks={"cost": _cost(_margin), "record": _record(_margin)}, records=RECORDS,
    doc="J0 (energy_symmetry) + w Phi, Phi the centre-of-mass height margin (the "
        "follow-up model's fall risk)")
CAPTURE = Component(
    "fall_risk_capture", "objective", params=FallRiskParams, group="fall_risk",
    hooks={"cost": _cost(_capture), "record": _record(_capture)}, records=RECORDS,
    doc="J0 (energy_symmetry) + w Phi, Phi the capture point's excess over a limit")
