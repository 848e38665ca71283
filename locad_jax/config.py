"""Static configuration of a simulation: one hashable object, resolved at the boundary.

:class:`Config` holds every switch and size that shapes the computation
(changing it recompiles): strides, window, which components are used
(objective, sensing path, devices), the half step's numerics and what is
recorded. The numerics that depend on the inputs (how many segments a half
step needs for the schedule's knots and the devices' switch-on events,
which devices act) are derived from the concrete schedule and parameters by
:func:`resolve`, which ``simulate``, ``simulate_population`` and the runner
call before tracing; a configuration that cannot represent them is
rejected with a message naming the field.
"""

import dataclasses

import jax
import numpy as np

from . import devices as dev
from . import explicit, memory, objective, pacing, relax as rx, schedule as sch, sensing

RECORD_FIELDS = (
    "t_start", "t_end", "context", "state", "p_good", "p_try", "J", "f_energy", "grad",
    "memory_M", "memory_e", "memory_cos", "v_belt", "theta_end", "push_off", "step_time",
    "first_half_time", "stance_time", "step_energy", "work_pushoff", "work_heelstrike",
    "fallen", "foot_mass", "explicit_correction", "explicit_on", "impulse_phase",
    "proprio_correction", "common_speed",
)
MEMORY_DERIVATIVES = ("forward", "exact")
#: Longest half step the segment count allows for (non-dimensional; a normal one lasts ~0.85).
MAX_HALF_STEP = 4.0


@dataclasses.dataclass(frozen=True)
class Config:
    """Static configuration (hashable; changing it recompiles).

    Attributes:
      n_strides: strides to simulate (>= 1).
      window: strides in the rolling least-squares window (> 13).
      internal_model: asymptotic gradient through the dynamics model (eq. 7);
        False uses the one-stride gradient G.
      memory_derivative: "forward" (release: forward differences, step
        1e-4) or "exact".
      energy_gate: no memory step when the last sensed J is below J_mem
        (switched off in every released run).
      prediction_error_gate: zero the gradient when the newest residual of
        the J model exceeds ``Params.prediction_error_threshold``.
      physical_second_half: the second half of stance uses the heel-strike
        belt (the release uses the push-off belt).
      objective: name in :data:`locad_jax.objective.REGISTRY`.
      sensing: name in :data:`locad_jax.sensing.REGISTRY`.
      context: the memory's context, a name in :data:`locad_jax.memory.CONTEXTS`
        ("belt_speeds": the release; "foot_mass": the added foot masses).
      pacing: name in :data:`locad_jax.pacing.REGISTRY` of an external cue the
        walker tracks ("none": no pacing; "metronome": Fig. 4e's broad experience).
      devices: names in :data:`locad_jax.devices.REGISTRY` that act, or
        None: the ones whose parameters are active (derived by :func:`resolve`).
      explicit_feedback: whether the explicit-feedback module
        (:mod:`locad_jax.explicit`) acts, or None: when ``Params.explicit.gain``
        is non-zero (derived by :func:`resolve`). False leaves it out of the
        computation (bitwise the release's).
      segments: time segments per half step (1 + events it can hold), or
        None: derived from the schedule and devices by :func:`resolve`.
      nodes: Gauss-Legendre nodes per sub-interval of a half step.
      newton_iters: Newton iterations to locate an event.
      record: names of the per-stride records to keep (see RECORD_FIELDS).
      record_every: keep every k-th stride (strides 0, k, 2k, ...; 0-based).
      relax: temperature of the smooth relaxations of the hard switches
        (:mod:`locad_jax.relax`; >= 0, 0 = exact, the release).
      half_step_jacobian: differentiate each half step through its explicit
        Jacobian (:mod:`locad_jax.halfstep`): the same values, a reverse mode
        that compiles in seconds; reverse-mode gradient functions set it.
    """

    n_strides: int = 300
    window: int = 30
    internal_model: bool = True
    memory_derivative: str = "forward"
    energy_gate: bool = False
    prediction_error_gate: bool = False
    physical_second_half: bool = False
    objective: str = "energy_symmetry"
    sensing: str = "velocity_noise"
    context: str = "belt_speeds"
    pacing: str = "none"
    devices: tuple | None = None
    explicit_feedback: bool | None = None
    segments: int | None = None
    nodes: int = 12
    newton_iters: int = 3
    record: tuple = RECORD_FIELDS
    record_every: int = 1
    relax: float = 0.0
    half_step_jacobian: bool = False

    def __post_init__(self):
        def bad(field, why):
            raise ValueError(f"config {field}={getattr(self, field)!r}: {why}")

        if not isinstance(self.n_strides, int) or self.n_strides < 1:
            bad("n_strides", "must be an integer >= 1")
        if not isinstance(self.window, int) or self.window < 14:
            bad("window", "must be an integer >= 14 (13 unknowns per least-squares fit)")
        if self.memory_derivative not in MEMORY_DERIVATIVES:
            bad("memory_derivative", f"must be one of {MEMORY_DERIVATIVES}")
        if self.objective not in objective.REGISTRY:
            bad("objective", f"must be one of {tuple(objective.REGISTRY)}")
        if self.sensing not in sensing.REGISTRY:
            bad("sensing", f"must be one of {tuple(sensing.REGISTRY)}")
        if self.context not in memory.CONTEXTS:
            bad("context", f"must be one of {tuple(memory.CONTEXTS)}")
        need = objective.REGISTRY[self.objective].sensing
        if need is not None and self.sensing != need:
            bad("sensing", f"objective {self.objective!r} needs sensing {need!r}")
        if self.pacing not in pacing.REGISTRY:
            bad("pacing", f"must be one of {tuple(pacing.REGISTRY)}")
        if self.devices is not None:
            object.__setattr__(self, "devices", tuple(self.devices))
            unknown = [d for d in self.devices if d not in dev.REGISTRY]
            if unknown:
                bad("devices", f"unknown device {unknown[0]!r}; known: {tuple(dev.REGISTRY)}")
        if self.explicit_feedback not in (None, True, False):
            bad("explicit_feedback", "must be None (derived), True or False")
        if self.segments is not None and (not isinstance(self.segments, int) or self.segments < 1):
            bad("segments", "must be None (derived) or an integer >= 1")
        if not isinstance(self.nodes, int) or self.nodes < 2:
            bad("nodes", "must be an integer >= 2")
        if not isinstance(self.newton_iters, int) or self.newton_iters < 0:
            bad("newton_iters", "must be an integer >= 0")
        object.__setattr__(self, "record", tuple(self.record))
        unknown = [r for r in self.record if r not in RECORD_FIELDS]
        if unknown:
            bad("record", f"unknown field {unknown[0]!r}; known: {', '.join(RECORD_FIELDS)}")
        object.__setattr__(self, "relax", rx.validate(self.relax))
        if not isinstance(self.half_step_jacobian, bool):
            bad("half_step_jacobian", "must be True or False")
        if not isinstance(self.record_every, int) or not 1 <= self.record_every <= self.n_strides:
            bad("record_every", f"must be an integer in [1, n_strides={self.n_strides}]")

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    @property
    def device_list(self) -> tuple:
        """The :class:`~locad_jax.devices.Device` entries in use (needs a resolved config)."""
        if self.devices is None:
            raise ValueError("config devices=None is not resolved: pass the config through "
                             "locad_jax.config.resolve (simulate does)")
        return tuple(dev.REGISTRY[name] for name in self.devices)

    @property
    def half_step_segments(self) -> int:
        if self.segments is None:
            raise ValueError("config segments=None is not resolved: pass the config through "
                             "locad_jax.config.resolve (simulate does)")
        return self.segments


def _is_concrete(tree) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def active_devices(params) -> tuple:
    """Names of the registered devices whose parameter group acts (traced groups count)."""
    return tuple(d.name for d in dev.REGISTRY.values()
                 if not _is_concrete(getattr(params, d.field)) or d.active(getattr(params, d.field)))


def segments_needed(schedule: sch.BeltSchedule, n_events: int) -> int:
    """Segments per half step for the schedule's knots plus ``n_events`` device events.

    A half step lasting at most :data:`MAX_HALF_STEP` holds at most
    ``floor(MAX_HALF_STEP / gap) + 1`` knots (``gap``: the smallest positive
    knot spacing over every schedule of a batch).
    """
    gap = sch.min_knot_gap(schedule)
    knots = 1 if not np.isfinite(gap) else int(MAX_HALF_STEP // gap) + 1
    return 1 + knots + n_events


def resolve(config: Config, schedule: sch.BeltSchedule, params) -> Config:
    """``config`` with its devices and segments derived from concrete inputs.

    Devices: with ``config.devices=None``, those whose parameter group is
    active (traced groups count as active); an explicit list must include
    every active one. Explicit feedback: with ``config.explicit_feedback=None``,
    on when ``params.explicit.gain`` is non-zero (or traced); False with a
    non-zero gain is rejected. Segments: with ``config.segments=None``, what the
    schedule and devices need; an explicit value must be at least that.

    Raises:
      ValueError: naming the field that cannot represent the inputs.
    """
    active = active_devices(params)
    devices = active if config.devices is None else config.devices
    missing = [name for name in active if name not in devices]
    if missing:
        d = dev.REGISTRY[missing[0]]
        raise ValueError(f"config devices={devices!r} leaves out {d.name!r}, but params "
                         f"{d.field} is active (non-zero magnitude); add it or set its "
                         "magnitude to 0")
    # Every device force has one switch-on event, unless it says otherwise (impulses).
    n_events = sum(1 if d.events is None else d.events(getattr(params, d.field))
                   for d in (dev.REGISTRY[name] for name in devices))
    need = segments_needed(schedule, n_events)
    if config.segments is not None and config.segments < need:
        raise ValueError(f"config segments={config.segments}: the schedule's knots "
                         f"(smallest gap {sch.min_knot_gap(schedule):.4g} time units) and "
                         f"{n_events} device event(s) need {need} segments per half step; "
                         "leave segments=None to derive it")
    on = explicit.active(params.explicit)
    if config.explicit_feedback is False and on:
        raise ValueError("config explicit_feedback=False, but params explicit.gain is non-zero; "
                         "set it to None or True, or the gain to 0")
    feedback = on if config.explicit_feedback is None else config.explicit_feedback
    return config.replace(devices=devices, explicit_feedback=feedback,
                          segments=config.segments or need)
