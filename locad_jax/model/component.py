"""The component protocol: how every mechanism of the model plugs into the stride.

A :class:`Component` is a named mechanism in one *slot* of the stride (the
learner, the memory, a device, ...). It declares

* ``params``: its parameter group, a NamedTuple whose fields carry
  :class:`~locad_jax.model.spec.Spec` annotations; it lives in the parameter
  tree under ``Params.<group>`` (default: the component's name), so its
  leaves are named ``<group>.<field>`` for ``--set``, sweeps and ``run.json``;
* ``init(params, start) -> state``: its state at the start of a run
  (``params`` is the whole :class:`~locad_jax.model.params.Params`, ``start``
  a :class:`Start`); the stride's carry holds the states by component name;
* ``hooks``: its steps, ``{hook: fn}`` with one signature for all,
  ``fn(state, inputs, params) -> (state, outputs)``; each slot
  (:data:`SLOTS`) names the hooks it calls, where in the stride, and their
  inputs and outputs (:mod:`locad_jax.model.stride`);
* ``records``: its per-stride records (:class:`Record`: name, shape, unit,
  meaning, table columns, the value filled in when the component is not
  selected), computed by its ``record`` hook at the stride's end;
* ``events(group) -> int``: events it adds to a half step (a device's
  switch-on; the half step's segments are counted from them);
* ``active(group) -> bool``: whether concrete parameters ask for it (a
  group set active for a component that is not selected is an error naming
  both, :func:`locad_jax.model.config.resolve`);
* ``learner_states``, ``learner_controls``: entries it adds to the learner's
  state (hook ``learner_state``) and to the controller the learner tunes
  (hook ``tune``, the component holding their nominal values): a device
  whose input is "an additional input state in the controller" (Methods).

Components are selected by name in the static configuration
(:class:`~locad_jax.model.config.Config`) and registered by name
(:func:`locad_jax.model.registry.register`), ours and a user's alike.
"""

import dataclasses
import math
from typing import Callable, Mapping, NamedTuple


class Slot(NamedTuple):
    """A place in the stride where components plug in.

    Attributes:
      name: the slot's name (``Component.slot``).
      field: the :class:`~locad_jax.model.config.Config` field selecting its components.
      many: whether any number of components may be selected (in order) or exactly one.
      hooks: the hooks the stride calls, in order (``record`` is always optional).
      required: hooks every component of the slot must have.
      doc: one line.
    """

    name: str
    field: str
    many: bool
    hooks: tuple
    required: tuple
    doc: str


#: The slots, in the model's order of operations within a stride (docs/MODEL.md, "The stride").
SLOTS = {s.name: s for s in (
    Slot("learner", "learner", False, ("propose", "update", "record"), ("propose", "update"),
         "reinforcement learner: the gradient step at the stride's start, the refit at its end"),
    Slot("memory", "memory", False, ("recall", "update", "record"), ("recall", "update"),
         "motor memory: recall and a step toward it at the start, formation at the end"),
    Slot("context", "context", False, ("sense",), ("sense",),
         "the memory's context (task parameters) at a time"),
    Slot("pacing", "pacing", True, ("command", "update", "record"), ("command", "update"),
         "external cues the walker tracks: a change of the controller after the learner's"),
    Slot("command", "commands", True, ("command", "update", "record"), ("command",),
         "modules in parallel with the implicit controller that change the command walked"),
    Slot("sensing", "sensing", False, ("observe", "record"), ("observe",),
         "what the controller senses at each mid-stance"),
    Slot("device", "devices", True, ("tune", "learner_state", "feedback", "stance", "record"),
         ("stance",), "devices acting on the walker: a stance force each step, an optional "
         "controller input, optionally with a state and a nominal the learner tunes"),
    Slot("swing", "swing", False, ("land", "record"), ("land",),
         "the swing foot: where it lands given the controls"),
    Slot("objective", "objective", False, ("cost", "record"), ("cost",),
         "the learner's cost of a stride"),
)}


class Column(NamedTuple):
    """A table column (``strides.parquet``) made from one entry of a record.

    Attributes:
      name: column name.
      doc: its meaning (``docs/COLUMNS.md``, the Parquet metadata).
      unit: its unit (None: the record's).
    """

    name: str
    doc: str
    unit: str | None = None


class Record(NamedTuple):
    """A per-stride record a component (or the stride) declares.

    Attributes:
      name: record name (``Config.record``, ``SimResult.records``).
      shape: shape of one stride's value (``()``, ``(2,)``, ...).
      unit: unit of the value.
      doc: meaning, one sentence.
      columns: table columns (``strides.parquet``): one :class:`Column` per
        entry of the last axis (None skips an entry), or one for a scalar;
        ``()``: not a table column.
      fill: value recorded where the component is not selected.
      dtype: "float" or "bool".
    """

    name: str
    shape: tuple = ()
    unit: str = "non-dimensional"
    doc: str = ""
    columns: tuple = ()
    fill: float = math.nan
    dtype: str = "float"


class Start(NamedTuple):
    """What a component's ``init`` may read at the start of a run.

    Attributes:
      schedule: the belt schedule (:class:`~locad_jax.model.schedule.BeltSchedule`).
      t0: () start time (sqrt(L/g)).
      p_default: (8,) the default controller (the memory's anchor).
      context: the memory's context at ``t0``
        (:class:`~locad_jax.model.hooks.ContextValue`).
      config: the resolved static configuration.
    """

    schedule: object
    t0: object
    p_default: object
    context: object
    config: object


def stateless(params, start):
    """``init`` of a component without state: ``()``."""
    return ()


@dataclasses.dataclass(frozen=True, eq=False)
class Component:
    """A mechanism of the model (static: hashable, compared by identity).

    Attributes:
      name: registry name, selected in :class:`~locad_jax.model.config.Config`.
      slot: name in :data:`SLOTS`.
      hooks: ``{hook: fn(state, inputs, params) -> (state, outputs)}``; the
        slot says which hooks are called, with which inputs and outputs.
      params: NamedTuple class of its parameter group (Spec-annotated), or None.
      group: the parameter tree's field for that group (default: ``name``).
      init: ``init(params, start: Start) -> state`` (default: no state).
      records: its :class:`Record` declarations (values from the ``record`` hook).
      events: ``events(group) -> int`` on concrete values: events it adds to a
        half step (None: none).
      active: ``active(group) -> bool`` on concrete values: whether the
        parameters ask for it (None: never asks).
      requires: names of components that must be selected with it.
      learner_states: entries it appends to the learner's state x (hook ``learner_state``).
      learner_controls: entries it appends to the controller p the learner explores and
        tunes (hook ``tune``).
      keeps_when_stopped: fields of its state (a NamedTuple) that its own hooks leave
        unchanged once the walker has stopped (they see the ``stop`` flag); the stride's
        freeze of a fallen walker's carry skips them, so a large state costs no select.
      doc: one line.
    """

    name: str
    slot: str
    hooks: Mapping[str, Callable]
    params: type | None = None
    group: str | None = None
    init: Callable = stateless
    records: tuple = ()
    events: Callable | None = None
    active: Callable | None = None
    requires: tuple = ()
    learner_states: int = 0
    learner_controls: int = 0
    keeps_when_stopped: tuple = ()
    doc: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"component name {self.name!r}: must be a Python identifier")
        if self.slot not in SLOTS:
            raise ValueError(f"component {self.name!r}: unknown slot {self.slot!r}; "
                             f"slots: {', '.join(SLOTS)}")
        slot = SLOTS[self.slot]
        unknown = [h for h in self.hooks if h not in slot.hooks]
        if unknown:
            raise ValueError(f"component {self.name!r}: slot {self.slot!r} has no hook "
                             f"{unknown[0]!r}; its hooks: {', '.join(slot.hooks)}")
        missing = [h for h in slot.required if h not in self.hooks]
        if missing:
            raise ValueError(f"component {self.name!r}: slot {self.slot!r} needs hook "
                             f"{missing[0]!r}")
        if self.records and "record" not in self.hooks:
            raise ValueError(f"component {self.name!r}: declares records but has no "
                             "'record' hook")
        if self.params is None and self.group is not None:
            raise ValueError(f"component {self.name!r}: a group needs a params class")
        if self.params is not None:
            if not (isinstance(self.params, type) and hasattr(self.params, "_fields")):
                raise ValueError(f"component {self.name!r}: params must be a NamedTuple class")
            if self.group is None:
                object.__setattr__(self, "group", self.name)
        object.__setattr__(self, "hooks", dict(self.hooks))
        object.__setattr__(self, "records", tuple(self.records))
        for r in self.records:
            if r.columns and (len(r.shape) > 1 or len(r.columns) != (r.shape[0] if r.shape else 1)):
                raise ValueError(f"component {self.name!r}: record {r.name!r} of shape {r.shape} "
                                 "needs one column (or None) per entry of a () or (n,) shape")
        object.__setattr__(self, "requires", tuple(self.requires))
        kept = self.keeps_when_stopped
        if isinstance(kept, str) or not all(isinstance(f, str) and f.isidentifier() for f in kept):
            raise ValueError(f"component {self.name!r}: keeps_when_stopped={kept!r}: must be a "
                             "tuple of field names of its state")
        object.__setattr__(self, "keeps_when_stopped", tuple(kept))
        for n, hook in ((self.learner_states, "learner_state"), (self.learner_controls, "tune")):
            if not isinstance(n, int) or n < 0:
                raise ValueError(f"component {self.name!r}: learner_states and learner_controls "
                                 "must be integers >= 0")
            if n and hook not in self.hooks:
                raise ValueError(f"component {self.name!r}: adds learner entries but has no "
                                 f"{hook!r} hook")

    def has(self, hook: str) -> bool:
        """Whether the component has ``hook``."""
        return hook in self.hooks

    def call(self, hook: str, state, inputs, params):
        """``hooks[hook](state, inputs, params) -> (state, outputs)``."""
        return self.hooks[hook](state, inputs, params)

    def group_of(self, params):
        """This component's parameter group in ``params`` (None without one)."""
        return None if self.group is None else getattr(params, self.group)

    def __repr__(self):
        return f"Component({self.name!r}, slot={self.slot!r})"
