"""The memory's context (slot ``context``): which task parameters the memory is indexed by.

A context component's ``sense`` hook gives the true context at a time
(:class:`~locad_jax.model.hooks.ContextValue`: its value and the anchor, the
context of the memory's nominal controller ``p_default``). The memory senses
it with multiplicative noise at each stride's end.

* ``belt_speeds`` (the release): the two belt speeds, anchor
  ``constants.CONTEXT_ANCHOR`` (tied belts at 0.35).
* ``foot_mass``: the added foot masses that are on
  (:func:`locad_jax.model.components.swing.added`), anchor no added mass
  (paper Methods: "for the added leg mass study, we used the added leg mass
  as the task parameter").
"""

import jax.numpy as jnp
import numpy as np

from .. import constants as C
from .. import schedule as sch
from ..component import Component
from ..hooks import ContextValue
from . import swing


def _belt_speeds(state, inputs, params):
    return state, ContextValue(sch.speeds(inputs.schedule, inputs.t),
                               jnp.asarray(C.CONTEXT_ANCHOR))


def _foot_mass(state, inputs, params):
    return state, ContextValue(swing.added(params.body, inputs.t), jnp.asarray(np.zeros(2)))


BELT_SPEEDS = Component("belt_speeds", "context", hooks={"sense": _belt_speeds},
                        doc="the two belt speeds (the release)")
FOOT_MASS = Component("foot_mass", "context", hooks={"sense": _foot_mass},
                      doc="the added foot masses that are on (Fig. 2b)")
