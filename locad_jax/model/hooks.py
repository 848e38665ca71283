"""What the stride hands each hook, and what a hook gives back.

Every hook has the signature ``fn(state, inputs, params) -> (state,
outputs)`` (:mod:`locad_jax.model.component`); ``params`` is the whole
:class:`~locad_jax.model.params.Params`. This module names the ``inputs``
of each slot's hooks and the outputs the stride expects, in the order the
stride calls them (:mod:`locad_jax.model.stride`). Every ``inputs`` carries
the resolved static ``config``. Scalars are ``()`` arrays; times in
sqrt(L/g), speeds in sqrt(g L), angles in rad.
"""

from typing import NamedTuple

import jax.numpy as jnp


# --- stride start ------------------------------------------------------------------

class Propose(NamedTuple):
    """``learner.propose`` (step 1-2): outputs a :class:`Proposal`."""

    config: object


class Proposal(NamedTuple):
    """Output of ``learner.propose``.

    Attributes:
      step: (8 + k_c,) the step added to the controller (and to the devices' tuned controls).
      gradient: (8 + k_c,) the gradient estimate it was taken from (the memory's tuning
        reads its first 8).
    """

    step: jnp.ndarray
    gradient: jnp.ndarray


class ContextValue(NamedTuple):
    """Output of ``context.sense``: the memory's context.

    Attributes:
      value: (2,) the true context at the time asked.
      anchor: (2,) the context of the memory's nominal controller ``p_default``.
    """

    value: jnp.ndarray
    anchor: jnp.ndarray


class Sense(NamedTuple):
    """``context.sense``: the context at time ``t``; outputs a :class:`ContextValue`."""

    schedule: object
    t: jnp.ndarray
    config: object


class Recall(NamedTuple):
    """``memory.recall`` (step 3-4); outputs an object with ``dm`` (8,), the step toward memory.

    Attributes:
      p_good: (8,) the controller before this stride.
      g: (8,) the learner's gradient estimate.
      last_J: () the last stride's sensed cost (inf before the first).
      p_default: (8,) the default controller.
      anchor: (2,) the context's anchor.
    """

    p_good: jnp.ndarray
    g: jnp.ndarray
    last_J: jnp.ndarray
    p_default: jnp.ndarray
    anchor: jnp.ndarray
    config: object


class Pace(NamedTuple):
    """``pacing.command`` (step 5): outputs a change (8,) of ``p_good``.

    Attributes:
      t: () the stride's start time.
      p_good: (8,) the controller after the learner's and the memory's steps.
    """

    t: jnp.ndarray
    p_good: jnp.ndarray
    config: object


class Command(NamedTuple):
    """``command.command`` (step 5b): outputs an object with ``p_cmd`` (8,), the command
    walked, and ``p_learn`` (8,), the controller the learner records as tried.

    Attributes:
      p_cmd: (8,) the command so far (``p_try``, or an earlier module's output).
      p_try: (8,) the controller the learner tries.
      t: () the stride's start time.
      p_learn: (8,) what the learner records so far (``p_try``, or an earlier module's).
    """

    p_cmd: jnp.ndarray
    p_try: jnp.ndarray
    t: jnp.ndarray
    config: object
    p_learn: jnp.ndarray = None


class Tune(NamedTuple):
    """``device.tune`` (step 5, components with ``learner_controls``): outputs (k,), the
    component's controls tried this stride (its nominal after the learner's step, plus
    exploration); the state returned holds them for its other hooks.

    Attributes:
      step: (k,) the learner's step on the component's controls.
      explore: (k,) the exploration added to them (``exploration`` times standard normals).
      t: () the stride's start time.
    """

    step: jnp.ndarray
    explore: jnp.ndarray
    t: jnp.ndarray
    config: object


class LearnerInput(NamedTuple):
    """``device.learner_state`` (components with ``learner_states``), at the stride's start
    and end: outputs (k,), the entries the component appends to the learner's state.

    Attributes:
      t: () the mid-stance time.
    """

    t: jnp.ndarray
    config: object


# --- each step -------------------------------------------------------------------

class Observation(NamedTuple):
    """Output of ``sensing.observe``: what the controller sees at mid-stance.

    Attributes:
      state: (5,) mid-stance state (theta, omega, y, S, v_sw) for the position
        and integral errors.
      omega: sensed stance speed relative to the stance belt (proprioception).
      v_lab: sensed body speed in the lab frame (vision): omega + belt speed.
    """

    state: jnp.ndarray
    omega: jnp.ndarray
    v_lab: jnp.ndarray


class Observe(NamedTuple):
    """``sensing.observe``, at each step's start (mid-stance); outputs an :class:`Observation`.

    Attributes:
      s: (5,) the true mid-stance state.
      v_belt: () the stance belt's speed.
      z: () the step's standard-normal velocity noise draw.
      step_odd: static, whether the step stands on belt 1.
    """

    s: jnp.ndarray
    v_belt: jnp.ndarray
    z: jnp.ndarray
    step_odd: bool
    config: object


class Feedback(NamedTuple):
    """``device.feedback``, before the controller: outputs (2,), added to (theta_end, P).

    Attributes:
      t: () the step's start time.
      step_odd: static.
    """

    t: jnp.ndarray
    step_odd: bool
    config: object


class Land(NamedTuple):
    """``swing.land``, after the controller: outputs a :class:`Landing`.

    Attributes:
      controls: the controller's :class:`~locad_jax.model.controller.Controls`.
      t: () the stride's start time.
      step_odd: static.
    """

    controls: object
    t: jnp.ndarray
    step_odd: bool
    config: object


class Landing(NamedTuple):
    """Output of ``swing.land``: the realised controls and the step's foot masses.

    Attributes:
      controls: the controls the plant walks (end-of-stance angle where the foot lands).
      foot_mass: ``(swing foot, stance foot)`` masses (body masses).
    """

    controls: object
    foot_mass: tuple


class Stance(NamedTuple):
    """``device.stance``, after the swing: outputs the step's stance force
    (:mod:`locad_jax.model.forces`); the state returned is the device's after the step.

    Attributes:
      theta_end: () the step's end-of-stance angle.
      t: () the step's start time.
      step_odd: static.
    """

    theta_end: jnp.ndarray
    t: jnp.ndarray
    step_odd: bool
    config: object


# --- stride end --------------------------------------------------------------------

class Cost(NamedTuple):
    """``objective.cost`` (step 7): outputs the stride's cost J () before sensory noise.

    Attributes:
      outs: the stride's :class:`~locad_jax.model.walker.StepOut` of (2,) arrays.
      midstance: (2, 5) the mid-stance states the two steps reach.
      sensing: the sensing component's state after the stride.
      schedule: the belt schedule (None where a caller has none).
      stance_time: (2,) stance times on belt 1 and belt 2 in this stride (belt 1's from
        the previous stride's last half step, or this stride's at its first stride).
    """

    outs: object
    midstance: jnp.ndarray
    sensing: object
    config: object
    schedule: object = None
    stance_time: jnp.ndarray = None


class Learn(NamedTuple):
    """``learner.update`` (steps 8-11); outputs anything (the stride ignores it).

    Attributes:
      i: () int, the stride's 0-based index.
      s, s_next: (5 + k_s,) mid-stance states before and after the stride, with the
        devices' ``learner_state`` entries appended (``Config.learner_states``).
      p_try: (8 + k_c,) the controller tried, with the devices' tuned controls
        (``Config.learner_controls``).
      J: () the sensed cost.
      stop: () bool, the walker has fallen (keep the window as it is).
    """

    i: jnp.ndarray
    s: jnp.ndarray
    p_try: jnp.ndarray
    s_next: jnp.ndarray
    J: jnp.ndarray
    stop: jnp.ndarray
    config: object


class Remember(NamedTuple):
    """``memory.update`` (steps 12-13); outputs anything.

    Attributes:
      i: () int, the stride's index.
      p_good: (8,) the stride's controller.
      J: () the sensed cost.
      used: the ``recall`` hook's outputs of this stride.
      p_default: (8,) the default controller.
      context: (2,) the true context at the stride's end.
      z_context: (2,) the standard-normal draws of the context's sensory noise.
      anchor: (2,) the context's anchor.
    """

    i: jnp.ndarray
    p_good: jnp.ndarray
    J: jnp.ndarray
    used: object
    p_default: jnp.ndarray
    context: jnp.ndarray
    z_context: jnp.ndarray
    anchor: jnp.ndarray
    config: object


class AfterStride(NamedTuple):
    """``pacing.update`` and ``command.update``, after the stride; outputs anything.

    Attributes:
      outs: the stride's :class:`~locad_jax.model.walker.StepOut` of (2,) arrays.
      t_start, t_end: () the stride's start and end times.
    """

    outs: object
    t_start: jnp.ndarray
    t_end: jnp.ndarray
    config: object


class RecordInputs(NamedTuple):
    """``record``, at the stride's end (every slot): outputs ``{record name: value}``.

    The ``state`` argument is the component's state after the stride.

    Attributes:
      before: the component's state before the stride.
      outs: the stride's :class:`~locad_jax.model.walker.StepOut` of (2,) arrays.
      t_start, t_end: () the stride's start and end times.
      outputs: ``{hook: outputs}`` of this component's hooks in this stride
        (per-step hooks: the even step's).
    """

    before: object
    outs: object
    t_start: jnp.ndarray
    t_end: jnp.ndarray
    outputs: dict
    config: object
