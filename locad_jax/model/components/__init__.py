"""The model's mechanisms, one module each, each a :class:`~locad_jax.model.component.Component`.

=============  ==================  ===============================================
slot           component           module
=============  ==================  ===============================================
learner        ``least_squares``   :mod:`.learner` (eqs. 5-7)
memory         ``linear``          :mod:`.memory` (eqs. 3-4)
context        ``belt_speeds``,    :mod:`.contexts`
               ``foot_mass``
pacing         ``metronome``       :mod:`.pacing` (Fig. 4e)
command        ``explicit``        :mod:`.explicit` (Fig. 10)
sensing        ``velocity_noise``, :mod:`.sensing`, :mod:`.observer` (eqs. 10-11)
               ``observer``
device         ``exo``,            :mod:`.devices` (Supp. Figs. 4, 7; Figs. 2d, 4e)
               ``exo_delayed``,
               ``exo_periodic``,
               ``exo_periodic_learned``,
               ``exo_freq``
swing          ``point_foot``      :mod:`.swing` (Fig. 2b)
objective      ``energy_symmetry``, :mod:`.objectives`, :mod:`.task_error` (Fig. 8)
               ``energy``,
               ``symmetry``,
               ``task_error``,
               ``state_error``,
               ``fall_risk``,      :mod:`.fall_risk` (the follow-up model)
               ``fall_risk_capture``
=============  ==================  ===============================================
"""

from . import (contexts, explicit, fall_risk, learner, memory, objectives, pacing, sensing,
               swing)
from .devices import DEVICES, periodic

#: Built-in components in registration order (the order of ``Params``' groups).
BUILTIN = (
    learner.COMPONENT, memory.COMPONENT, contexts.BELT_SPEEDS, contexts.FOOT_MASS,
    *DEVICES[:3], swing.COMPONENT, explicit.COMPONENT,
    sensing.VELOCITY_NOISE, sensing.OBSERVER,
    objectives.ENERGY_SYMMETRY, objectives.ENERGY, objectives.SYMMETRY, objectives.TASK_ERROR,
    DEVICES[3], pacing.METRONOME, objectives.STATE_ERROR, periodic.LEARNED,
    fall_risk.MARGIN, fall_risk.CAPTURE,
)
