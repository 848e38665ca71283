"""The components by name: ours and any a user registers.

:func:`register` adds a :class:`~locad_jax.model.component.Component`
(``locad_jax.register(MY_DEVICE)``: one line in the user's code); installed
packages may also offer components through the entry-point group
``locad_jax.components`` (each entry point a Component or a sequence of
them), loaded on first use. Registration order is the order of the
parameter groups in :class:`~locad_jax.model.params.Params` and of
``locad params``.
"""

import warnings
from importlib import metadata

from .component import Component
from .components import BUILTIN

ENTRY_POINTS = "locad_jax.components"

_REGISTRY: dict = {}
_plugins_loaded = False


def register(component: Component, *, replace: bool = False) -> Component:
    """Register ``component`` by its name; returns it (usable as a decorator target).

    Raises:
      ValueError: another component has the name (unless ``replace``), or its
        parameter group or a record name is another component's (a variant sharing the
        other's params class may share its group, and its records as the same objects).
    """
    if not isinstance(component, Component):
        raise TypeError(f"register: expected a locad_jax Component, got {type(component).__name__}")
    old = _REGISTRY.get(component.name)
    if old is not None and old is not component and not replace:
        raise ValueError(f"component {component.name!r} is already registered (slot {old.slot!r}); "
                         "pass replace=True to replace it")
    others = [c for n, c in _REGISTRY.items() if n != component.name]
    for c in others:
        # A variant of a component may share its group (the same params class) and records.
        if (component.group is not None and c.group == component.group
                and c.params is not component.params):
            raise ValueError(f"component {component.name!r}: parameter group {component.group!r} "
                             f"belongs to component {c.name!r}")
        clash = {r.name for r in c.records} & {r.name for r in component.records
                                                if r not in c.records}
        if clash:
            raise ValueError(f"component {component.name!r}: record {sorted(clash)[0]!r} is "
                             f"declared by component {c.name!r}")
    _REGISTRY[component.name] = component
    return component


def unregister(name: str) -> Component:
    """Remove the component ``name`` (a user's; returns it). Parameter trees made while it
    was registered keep its group."""
    if name in {c.name for c in BUILTIN}:
        raise ValueError(f"component {name!r} is built in; it cannot be unregistered")
    return _REGISTRY.pop(get(name).name)


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    try:
        eps = metadata.entry_points(group=ENTRY_POINTS)
    except Exception:        # a broken environment: no plugins
        return
    for ep in eps:
        try:
            obj = ep.load()
            for c in (obj if isinstance(obj, (list, tuple)) else (obj,)):
                register(c)
        except Exception as err:   # one broken plugin does not break the package
            warnings.warn(f"locad_jax: entry point {ep.name!r} ({ep.value}) failed to load: "
                          f"{err}", stacklevel=2)


def components(slot: str | None = None) -> tuple:
    """Registered components (of ``slot``), in registration order."""
    _load_plugins()
    return tuple(c for c in _REGISTRY.values() if slot is None or c.slot == slot)


def get(name: str, slot: str | None = None) -> Component:
    """The component ``name`` (in ``slot``); ValueError lists the known ones."""
    _load_plugins()
    c = _REGISTRY.get(name)
    if c is None or (slot is not None and c.slot != slot):
        known = ", ".join(c.name for c in components(slot))
        where = "" if slot is None else f" in slot {slot!r}"
        raise ValueError(f"unknown component {name!r}{where}; known: {known}")
    return c


def groups() -> dict:
    """``{group: params class}`` of the registered components with parameters."""
    return {c.group: c.params for c in components() if c.group is not None}


def owner(group: str) -> Component:
    """The component whose parameter group is ``group``."""
    for c in components():
        if c.group == group:
            return c
    raise ValueError(f"no component has parameter group {group!r}")


for _c in BUILTIN:
    register(_c)
