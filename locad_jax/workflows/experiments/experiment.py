"""The experiment: a protocol, settings, the components it selects, and its population.

An :class:`Experiment` is data: the belt protocol
(:class:`~locad_jax.workflows.protocols.Protocol`), parameter changes by
name, static configuration changes (the components it selects by slot), the
number of strides and the paper figure. :meth:`Experiment.population` gives a
population's parameters and schedules from the participants' keys (key
streams: :mod:`locad_jax.population.streams`). The built-in ones are in
:mod:`locad_jax.workflows.experiments.catalogue`; users write their own in
TOML (:mod:`locad_jax.workflows.experiments.toml`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import protocols as pr

#: Phase label of the strides the explicit-feedback module acts on (the protocols' and the
#: table's); :func:`protocol_settings` sets the module's window from it.
EXPLICIT_LABEL = "explicit-feedback"


class Experiment(NamedTuple):
    """A runnable experiment.

    Attributes:
      name: readable name (used by the command line).
      alias: the release's run-type name ("" for user experiments).
      figure: the paper figure it reproduces.
      description: one line.
      protocol: the belt protocol.
      n_strides: strides simulated.
      settings: parameter changes from the defaults (``Params`` names,
        ``exo.<field>`` for the exoskeleton).
      learning_rate_spread: per-participant learning rate
        ``alpha (1 + spread n)``, ``n ~ N(0, 1)`` (the release's
        inter-participant variability).
      config: static :class:`~locad_jax.model.config.Config` changes: the
        components it selects by slot (``{"devices": ("exo",)}``,
        ``{"objective": "energy"}``) and switches.
      varied: parameters drawn per participant from the participant's key:
        ``{name: (lo, hi)}`` uniform on [lo, hi) (e.g. a device's initial
        phase spread over the cycle), or ``{name: Dist}`` a distribution
        around the nominal value (:mod:`locad_jax.workflows.variability`:
        ``lognormal:0.25``, ``truncnormal:...``); a distribution of
        ``learning_rate`` replaces ``learning_rate_spread``.
      records: per-stride records beyond the table's own that this
        experiment's columns need (their columns are declared with the records,
        :class:`~locad_jax.model.component.Record`).
      imports: modules imported before it runs (a TOML file's ``imports``: the user's
        own components); recorded in ``run.json``, so ``--from`` imports them too.
    """

    name: str
    alias: str
    figure: str
    description: str
    protocol: pr.Protocol
    n_strides: int
    settings: dict
    learning_rate_spread: float = 0.0
    config: dict = {}
    varied: dict = {}
    records: tuple = ()
    imports: tuple = ()

    def params(self, **overrides) -> Params:
        """Default parameters with the protocol's settings (:func:`protocol_settings`),
        this experiment's settings and ``overrides``, in that order."""
        from ...model.params import Params, replace_params

        settings = {**protocol_settings(self.protocol), **self.settings}
        return replace_params(replace_params(Params(), **settings), **overrides)

    def population(self, keys, **overrides):
        """``(params, schedule)`` of a population with one key per participant.

        Per-participant draws (learning-rate spread, belt noise) use keys
        folded from the participant's key, apart from its simulation noise.
        """
        import jax
        import jax.numpy as jnp

        from ...model.params import flat_params, replace_params
        from ...numerics import portable
        from ...population import streams
        from .. import variability as va

        params = self.params(**overrides)
        dists = {k: v for k, v in self.varied.items() if isinstance(v, va.Dist)}
        if self.learning_rate_spread and "learning_rate" not in dists:
            z = jax.vmap(portable.normal)(streams.stream_keys(keys, "learning_rate_spread"))
            params = params._replace(
                learning_rate=jnp.asarray(params.learning_rate) * (1.0 + self.learning_rate_spread * z))
        legacy = sorted((k, v) for k, v in self.varied.items() if k not in dists)
        for j, (name, (lo, hi)) in enumerate(legacy):
            u = jax.vmap(jax.random.uniform)(streams.uniform_keys(keys, j))
            params = replace_params(params, **{name: lo + (hi - lo) * u})
        if dists:
            nominal = flat_params(params)
            for name, dist in sorted(dists.items()):
                va.validate(name, dist, nominal[name])
                params = replace_params(params, **{name: va.draw(keys, name, dist, nominal[name])})
        schedule = pr.schedules(self.protocol, streams.stream_keys(keys, "belt_noise"))
        return params, schedule

    @property
    def varied_names(self) -> tuple:
        """Parameters drawn per participant (recorded as table columns): ``varied``'s
        and ``learning_rate`` under a learning-rate spread."""
        names = set(self.varied) | ({"learning_rate"} if self.learning_rate_spread else set())
        return tuple(sorted(names))

    def with_vary(self, dists: dict) -> Experiment:
        """This experiment with parameter distributions ``{name: Dist or text}`` added
        (:mod:`locad_jax.workflows.variability`); one of ``learning_rate`` replaces the
        learning-rate spread, and ``none`` removes a parameter's variation."""
        from .. import variability as va

        varied = dict(self.varied)
        spread = self.learning_rate_spread
        for name, d in dists.items():
            va.check_name(name)
            d = va.parse(name, d)
            varied.pop(name, None)
            if name == "learning_rate":
                spread = 0.0
            if not d.none:
                varied[name] = d
        return self._replace(varied=varied, learning_rate_spread=spread)

    def with_components(self, names) -> Experiment:
        """This experiment with the named components selected, each in its slot (a slot
        of one component takes it instead of its own; a slot of many adds it)."""
        from ...model import registry
        from ...model.component import SLOTS

        config = dict(self.config)
        for name in names:
            slot = SLOTS[registry.get(name).slot]
            if slot.many:
                current = config.get(slot.field, ())
                current = (current,) if isinstance(current, str) else tuple(current)
                config[slot.field] = current + (() if name in current else (name,))
            else:
                config[slot.field] = name
        return self._replace(config=config)

    def to_dict(self) -> dict:
        """Everything that defines the experiment, JSON-ready (see :meth:`from_dict`)."""
        p = self.protocol
        return {"name": self.name, "alias": self.alias, "figure": self.figure,
                "description": self.description, "n_strides": self.n_strides,
                "settings": {k: _plain(v) for k, v in self.settings.items()},
                "learning_rate_spread": self.learning_rate_spread, "config": _plain(self.config),
                "varied": {k: v.text if hasattr(v, "kind") else list(v)
                           for k, v in self.varied.items()},
                "records": list(self.records), "imports": list(self.imports),
                "protocol": {"phases": [ph._asdict() for ph in p.phases], "ramp_s": p.ramp_s,
                             "leg_length": p.leg_length, "speeds_in": p.speeds_in,
                             "noise": None if p.noise is None else p.noise._asdict()}}

    @classmethod
    def from_dict(cls, d: dict, where: str = "experiment_spec") -> Experiment:
        """The experiment of :meth:`to_dict` (numbers may be "inf"/"nan" strings), checked
        as strictly as a TOML experiment: ValueError, one line starting with ``where``,
        naming the field (phases counted from 1). Its ``imports`` are imported first
        (they register the components it uses)."""
        import importlib

        from ...model.config import Config, check_selected
        from ...model.params import validate_params
        from .. import variability as va
        from .fields import number

        def num(field, v, **kw):   # strict JSON writes non-finite numbers as strings
            return number(where, field, float(v) if v in ("inf", "-inf", "nan") else v, **kw)

        def table(value, field):
            if not isinstance(value, dict):
                raise ValueError(f"{where}: {field}: expected an object, got {value!r}")
            return value

        def keys(value, field, known, required=()):
            bad = set(table(value, field)) - set(known)
            if bad:
                raise ValueError(f"{where}: {field}: unknown key {sorted(bad)[0]!r}; "
                                 f"known: {', '.join(sorted(known))}")
            for k in required:
                if k not in value:
                    raise ValueError(f"{where}: {field}: missing {k!r}")

        fields = ("name", "alias", "figure", "description", "n_strides", "settings",
                  "learning_rate_spread", "config", "varied", "records", "imports", "protocol")
        keys(d, "experiment_spec", fields, ("name", "n_strides", "settings", "protocol"))
        for name in d.get("imports", ()):
            importlib.import_module(name)
        p = d["protocol"]
        keys(p, "protocol", ("phases", "ramp_s", "leg_length", "speeds_in", "noise"),
             ("phases",))
        if not isinstance(p["phases"], list) or not p["phases"]:
            raise ValueError(f"{where}: protocol phases: give one or more phases")
        phases = []
        for j, ph in enumerate(p["phases"]):
            at = f"protocol phase {j + 1}"
            keys(ph, at, pr.Phase._fields, ("seconds", "v1", "v2"))
            ramp = ph.get("ramp_s")
            phases.append(pr.Phase(
                num(f"{at} seconds", ph["seconds"], minimum=0),
                num(f"{at} v1", ph["v1"]), num(f"{at} v2", ph["v2"]),
                str(ph.get("label", "")),
                None if ramp is None else num(f"{at} ramp_s", ramp, minimum=0)))
        noise = p.get("noise")
        if noise is not None:
            keys(noise, "protocol noise", pr.BeltNoise._fields)
            noise = pr.BeltNoise(**{k: v if v is None or k.endswith("knot") or k == "scale_belt2"
                                    else num(f"protocol noise {k}", v)
                                    for k, v in noise.items()})
        if p.get("speeds_in", "nondim") not in ("nondim", "m/s"):
            raise ValueError(f"{where}: protocol speeds_in = {p['speeds_in']!r}: 'nondim' or "
                             "'m/s'")
        protocol = pr.Protocol(phases, num("protocol ramp_s", p.get("ramp_s", 10.0), minimum=0),
                               num("protocol leg_length", p.get("leg_length", 0.95),
                                   minimum=1e-9),
                               p.get("speeds_in", "nondim"), noise)
        settings = {}
        for k, v in table(d["settings"], "settings").items():
            vals = v if isinstance(v, list) else [v]
            nums = [num(f"settings {k}", x) for x in _flat(vals)]
            settings[k] = np.reshape(nums, np.shape(vals)).tolist() if isinstance(v, list) \
                else nums[0]
        config = {k: tuple(v) if isinstance(v, list) else v
                  for k, v in table(d.get("config", {}), "config").items()}
        varied = {}
        for k, v in table(d.get("varied", {}), "varied").items():
            try:
                varied[k] = (va.parse(k, v) if isinstance(v, str)
                             else (num(f"varied {k}", v[0]),
                                   num(f"varied {k}", v[1])))
            except (TypeError, IndexError):
                raise ValueError(f"{where}: varied {k}: a distribution or [lo, hi]") from None
        exp = cls(str(d["name"]), str(d.get("alias", "")), str(d.get("figure", "user")),
                  str(d.get("description", "")), protocol,
                  num("n_strides", d["n_strides"], integer=True, minimum=1), settings,
                  num("learning_rate_spread", d.get("learning_rate_spread", 0.0), minimum=0),
                  config, varied, tuple(d.get("records", ())),
                  tuple(d.get("imports", ())))
        try:
            protocol.knots()
            validate_params(exp.params())
            check_selected(Config(**config), exp.params())
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: {err}") from None
        return exp

    @property
    def tied(self) -> bool:
        """Whether the belts are tied throughout (stride frequency is the measure)."""
        k = self.protocol.knots()
        return bool((k[:, 1] == k[:, 2]).all())


def paper_figure(figure: str) -> str:
    """The paper's figure number of an experiment's ``figure``: the release's numbering
    (``"Fig. 3a (paper 4a)"``) gives way to the paper's (``"Fig. 4a"``)."""
    import re

    return re.sub(r"Fig\. \S+ \(paper (\S+)\)", r"Fig. \1", figure).replace(" / ", ", ")


def protocol_settings(protocol: pr.Protocol) -> dict:
    """Parameters a protocol sets by its phase labels: the explicit-feedback module's
    window (``explicit.t_on``, ``explicit.t_off``) is the span of the phases labelled
    ``explicit-feedback`` (:data:`EXPLICIT_LABEL`), so that the module acts
    on exactly the strides the table labels so."""
    span = protocol.span(EXPLICIT_LABEL)
    return {} if span is None else {"explicit.t_on": span[0], "explicit.t_off": span[1]}


def _flat(values):
    """The numbers of a nested list, in order."""
    for v in values:
        if isinstance(v, list):
            yield from _flat(v)
        else:
            yield v


def _plain(v):
    """JSON-ready copy of a setting or config value (tuples and arrays as lists)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list, np.ndarray)):
        return [_plain(x) for x in v]
    return v.item() if isinstance(v, np.generic) else v
