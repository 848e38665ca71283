"""Fitting the model to observed curves (``locad fit``; docs/FITTING.md).

Workflow layer (pandas), one module per step: :mod:`.observations` reads and
checks what labs record (:func:`load_observed`, :func:`load_energy`),
:mod:`.curves` is the model's side of the comparison, :mod:`.problem` the
loss and its gradient, :mod:`.optimisers` the methods, :mod:`.fitter` the
fit (:func:`fit`), :mod:`.output` its files. The names below are imported
here; ``from locad_jax import fitting`` gives this package.

Method (also written into ``fit.json``):

* **Model curve.** The population-averaged simulated step length asymmetry
  of ``participants_model`` (K) simulated participants with common random
  numbers: the same K keys (from ``seed``) at every evaluation, so the loss
  is a deterministic, smoother function of the parameters. The asymmetry is
  :func:`locad_jax.workflows.measures.step_length_asymmetry` of the records
  ``theta_end`` and ``v_belt``, the table's ``step_length_asymmetry``
  (tested equal); participants that fell are left out of the average from
  their fall on.
* **Loss.** Mean squared difference between the model curve and the
  observed values at the observed strides: per participant over its own
  strides, for the group over every participant's strides pooled.
* **Optimiser.** Adam (``optax.adam``) in a free space: log for parameters
  bounded below by 0 (``params.specs()``), logit of the scaled value for
  ones bounded on both sides (of the scaled log where the bounds are positive and a
  decade or more apart), the value itself otherwise. Every fit unit
  (the group, each participant) and every start runs in one batch; Adam is
  elementwise, so that is exactly independent runs. Multiple starts
  (``starts``: the experiment's values or ``start_values``, and points
  spanning each parameter's range or ``bounds``); the start with the lowest
  loss is kept. A fit that did not converge is flagged (``warnings``; its
  interval is then marked unreliable).
* **Gradient.** Forward mode (``jax.jvp``, one per fitted parameter) through
  :func:`locad_jax.simulate_population_traced`; the loss and its gradient
  are :func:`loss_and_grad`, the one function to replace by another
  gradient (reverse mode, relaxed switches).
* **Intervals.** Bootstrap over participants of the per-participant fits:
  resample participants with replacement, take the mean of their fitted
  values in the free space; the group interval is the group fit shifted by
  that distribution's 2.5 and 97.5 percentiles about its mean (basic
  bootstrap percentiles, transformed back). It needs >= 2 participants.
"""

from .curves import (TARGETS, model_energy, model_sla, model_step_lengths, model_values,
                     population_curve)
from .fitter import INTERVAL, FitResult, fit
from .observations import (ALIGNMENTS, CONDITION_INDEX, ENERGY, MIN_STRIDES, REQUIRED, ROW,
                           SLA_CONVENTION, STEP_LENGTHS, WIDE_STRIDE, align, check_observed,
                           from_step_lengths, from_wide, load_energy, load_observed,
                           onset_stride, stride_times, with_conditions)
from .optimisers import (GRID, METHOD, METHODS, START_SPAN, Found, fit_warnings, grid_axes,
                         start_points)
from .output import figure, record, write
from .problem import Problem, Transform, loss_and_grad, problem, transforms, unit_losses

__all__ = [
    "ALIGNMENTS", "CONDITION_INDEX", "ENERGY", "FitResult", "Found", "GRID", "INTERVAL",
    "METHOD", "METHODS", "MIN_STRIDES", "Problem", "REQUIRED", "ROW", "SLA_CONVENTION",
    "START_SPAN", "STEP_LENGTHS", "TARGETS", "Transform", "WIDE_STRIDE", "align",
    "check_observed", "figure", "fit", "fit_warnings", "from_step_lengths", "from_wide",
    "grid_axes", "load_energy", "load_observed", "loss_and_grad", "model_energy", "model_sla",
    "model_step_lengths", "model_values", "onset_stride", "population_curve", "problem",
    "record", "start_points", "stride_times", "transforms", "unit_losses", "with_conditions",
    "write",
]
