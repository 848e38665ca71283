"""Static configuration of a simulation: one hashable object, resolved at the boundary.

:class:`Config` holds every switch and size that shapes the computation
(changing it recompiles): strides, window, the components selected by name
in each slot of the stride (:mod:`locad_jax.model.component`), the half
step's numerics and what is recorded. The numerics that depend on the inputs
(how many segments a half step needs for the schedule's knots and the
devices' events) are derived from the concrete schedule and parameters by
:func:`resolve`, once per run, at the public boundary; a configuration that
cannot represent them, or parameters that ask for a component that is not
selected, are rejected with a message naming the field.
"""

import dataclasses

import jax
import numpy as np

from ..numerics import relax as rx
from . import constants as C
from . import records, registry, schedule as sch
from .component import SLOTS

MEMORY_DERIVATIVES = ("forward", "exact")
#: Largest number of strides of one run: the per-stride noise key is ``fold_in(key,
#: stride)`` and the key streams of :mod:`locad_jax.population.streams` start above it.
MAX_STRIDES = 1_000_000


@dataclasses.dataclass(frozen=True)
class Config:
    """Static configuration (hashable; changing it recompiles).

    Components, by name (``locad components`` lists them; a user's own once
    registered with :func:`locad_jax.register`):

    Attributes:
      learner: the learner (slot ``learner``).
      memory: the motor memory (slot ``memory``).
      context: the memory's context (slot ``context``): ``"belt_speeds"``
        (the release) or ``"foot_mass"``.
      pacing: external cues the walker tracks (slot ``pacing``), in order;
        ``("metronome",)`` for Fig. 4e.
      commands: modules that change the command walked (slot ``command``);
        ``("explicit",)`` for Fig. 10's explicit feedback.
      sensing: the sensing path (slot ``sensing``).
      devices: devices acting on the walker (slot ``device``), in order.
      swing: the swing foot (slot ``swing``).
      objective: the learner's cost (slot ``objective``).

    Numerics and switches:

    Attributes:
      n_strides: strides to simulate (1 .. :data:`MAX_STRIDES`).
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
      segments: time segments per half step (1 + events it can hold), or
        None: derived from the schedule and devices by :func:`resolve`.
      nodes: Gauss-Legendre nodes per sub-interval of a half step.
      newton_iters: Newton iterations to locate an event.
      record: names of the per-stride records to keep
        (:func:`locad_jax.model.records.names`).
      record_every: keep every k-th stride (strides 0, k, 2k, ...; 0-based).
      relax: temperature of the smooth relaxations of the hard switches
        (:mod:`locad_jax.numerics.relax`; >= 0, 0 = exact, the release).
      half_step_jacobian: differentiate each half step through its explicit
        Jacobian (:mod:`locad_jax.model.halfstep`): the same values, a reverse
        mode that compiles in seconds; reverse-mode gradient functions set it.
    """

    n_strides: int = 300
    window: int = 30
    internal_model: bool = True
    memory_derivative: str = "forward"
    energy_gate: bool = False
    prediction_error_gate: bool = False
    physical_second_half: bool = False
    learner: str = "least_squares"
    memory: str = "linear"
    context: str = "belt_speeds"
    pacing: tuple = ()
    commands: tuple = ()
    sensing: str = "velocity_noise"
    devices: tuple = ()
    swing: str = "point_foot"
    objective: str = "energy_symmetry"
    segments: int | None = None
    nodes: int = 12
    newton_iters: int = 3
    record: tuple | None = None
    record_every: int = 1
    relax: float = 0.0
    half_step_jacobian: bool = False
    fall_com_height: float | None = None

    def __post_init__(self):
        def bad(field, why):
            raise ValueError(f"config {field}={getattr(self, field)!r}: {why}")

        if not isinstance(self.n_strides, int) or not 1 <= self.n_strides <= MAX_STRIDES:
            bad("n_strides", f"must be an integer in [1, {MAX_STRIDES}]")
        if not isinstance(self.window, int) or self.window < 14:
            bad("window", "must be an integer >= 14 (13 unknowns per least-squares fit)")
        if self.memory_derivative not in MEMORY_DERIVATIVES:
            bad("memory_derivative", f"must be one of {MEMORY_DERIVATIVES}")
        for slot in SLOTS.values():
            value = getattr(self, slot.field)
            if slot.many:
                if isinstance(value, str):
                    value = (value,)
                try:
                    value = tuple(value)
                except TypeError:
                    bad(slot.field, f"must be a sequence of component names (slot {slot.name!r})")
                object.__setattr__(self, slot.field, value)
                if len(set(value)) != len(value):
                    bad(slot.field, "names a component twice")
                names = value
            else:
                names = (value,)
            for name in names:
                try:
                    registry.get(name, slot.name)
                except ValueError as err:
                    bad(slot.field, str(err))
        for c in self.components:
            missing = [r for r in c.requires if r not in self.selected]
            if missing:
                need = registry.get(missing[0])
                bad(SLOTS[need.slot].field, f"component {c.name!r} needs component "
                    f"{need.name!r} (slot {need.slot!r}) selected")
        unknowns = 1 + 4 + 8 + self.learner_states + self.learner_controls
        if self.window <= unknowns:
            bad("window", f"must exceed the {unknowns} unknowns per least-squares fit of the "
                "selected components (an intercept, the learner's state and controls)")
        if self.segments is not None and (not isinstance(self.segments, int) or self.segments < 1):
            bad("segments", "must be None (derived) or an integer >= 1")
        if not isinstance(self.nodes, int) or self.nodes < 2:
            bad("nodes", "must be an integer >= 2")
        if not isinstance(self.newton_iters, int) or self.newton_iters < 0:
            bad("newton_iters", "must be an integer >= 0")
        known = records.names()
        rec = known if self.record is None else tuple(self.record)
        object.__setattr__(self, "record", rec)
        unknown = [r for r in rec if r not in known]
        if unknown:
            bad("record", f"unknown record {unknown[0]!r}; known: {', '.join(known)}")
        object.__setattr__(self, "relax", rx.validate(self.relax))
        if not isinstance(self.half_step_jacobian, bool):
            bad("half_step_jacobian", "must be True or False")
        if not isinstance(self.record_every, int) or not 1 <= self.record_every <= self.n_strides:
            bad("record_every", f"must be an integer in [1, n_strides={self.n_strides}]")
        h = self.fall_com_height
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, float))
                              or not 0.0 <= h < 1.0):
            bad("fall_com_height", "must be None (off) or a height in [0, 1) leg lengths")

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    @property
    def selected(self) -> tuple:
        """Names of the selected components, in the stride's slot order."""
        out = []
        for slot in SLOTS.values():
            value = getattr(self, slot.field)
            out += list(value) if slot.many else [value]
        return tuple(out)

    @property
    def components(self) -> tuple:
        """The selected :class:`~locad_jax.model.component.Component` objects, in slot order."""
        return tuple(registry.get(n) for n in self.selected)

    @property
    def learner_states(self) -> int:
        """Entries the selected components add to the learner's state (4 without)."""
        return sum(c.learner_states for c in self.components)

    @property
    def learner_controls(self) -> int:
        """Entries the selected components add to the tuned controller (8 without)."""
        return sum(c.learner_controls for c in self.components)

    def slot(self, name: str) -> tuple:
        """The selected components of slot ``name``, in order."""
        value = getattr(self, SLOTS[name].field)
        return tuple(registry.get(n) for n in (value if SLOTS[name].many else (value,)))

    def one(self, name: str):
        """The component selected in a slot that takes exactly one."""
        return registry.get(getattr(self, SLOTS[name].field))

    @property
    def half_step_segments(self) -> int:
        if self.segments is None:
            raise ValueError("config segments=None is not resolved: pass the config through "
                             "locad_jax.model.config.resolve (simulate does)")
        return self.segments


def is_concrete(tree) -> bool:
    """Whether no leaf of ``tree`` is a tracer."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def asks_for(component, group) -> bool:
    """Whether concrete parameters ``group`` ask for ``component``: its ``active`` rule, or,
    without one, any value different from the group's defaults (a traced group never asks)."""
    if group is None or not is_concrete(group):
        return False
    if component.active is not None:
        return bool(component.active(group))
    default = type(group)()
    return any(bool(np.any(np.asarray(a) != np.asarray(b)))
               for a, b in zip(jax.tree_util.tree_leaves(group), jax.tree_util.tree_leaves(default)))


def segments_needed(schedule: sch.BeltSchedule, n_events: int) -> int:
    """Segments per half step for the schedule's knots plus ``n_events`` device events.

    A half step lasting at most :data:`locad_jax.model.constants.MAX_HALF_STEP`
    holds at most ``floor(MAX_HALF_STEP / gap) + 1`` knots (``gap``: the
    smallest positive knot spacing over every schedule of a batch).
    """
    if not is_concrete(schedule.t):
        raise ValueError("schedule: its knot times must be concrete to resolve the config "
                         "(resolve it outside the transform and pass the resolved config)")
    gap = sch.min_knot_gap(schedule)
    knots = 1 if not np.isfinite(gap) else int(C.MAX_HALF_STEP // gap) + 1
    return 1 + knots + n_events


def check_selected(config: Config, params) -> None:
    """ValueError naming the group and the component if concrete parameters set a group
    of a component that ``config`` does not select (:func:`asks_for`)."""
    selected = set(config.selected)
    groups = {c.group for c in config.components}
    for c in registry.components():
        if (c.name in selected or c.group is None or c.group in groups
                or c.group not in params._fields):
            continue
        if asks_for(c, getattr(params, c.group)):
            field = SLOTS[c.slot].field
            raise ValueError(
                f"params {c.group}: set (non-default values ask for component {c.name!r}), but "
                f"config {field}={getattr(config, field)!r} does not select it; select it "
                f"(config {field}, `locad run --with {c.name}`, TOML [config] {field}) or leave "
                f"{c.group} at its defaults")


def resolve(config: Config, schedule: sch.BeltSchedule, params) -> Config:
    """``config`` with its segments derived from concrete inputs, after checking that every
    parameter group that asks for its component has it selected.

    Segments: with ``config.segments=None``, what the schedule and the
    selected components' events need; an explicit value must be at least that.
    Resolving a resolved config checks it again and returns it unchanged.

    Raises:
      ValueError: a component's parameters are set but it is not selected
        (naming both), or ``segments`` cannot represent the inputs.
    """
    check_selected(config, params)
    n_events = 0
    for c in config.components:
        if c.events is not None:
            n_events += c.events(c.group_of(params))
    need = segments_needed(schedule, n_events)
    if config.segments is not None and config.segments < need:
        raise ValueError(f"config segments={config.segments}: the schedule's knots "
                         f"(smallest gap {sch.min_knot_gap(schedule):.4g} time units) and "
                         f"{n_events} device event(s) need {need} segments per half step; "
                         "leave segments=None to derive it")
    return config if config.segments is not None else config.replace(segments=need)
