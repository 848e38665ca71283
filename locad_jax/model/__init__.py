"""The model of one participant, pure JAX: the plant, the components and the stride.

Layers inside: :mod:`.constants`, :mod:`.spec`, :mod:`.schedule`,
:mod:`.noise`, :mod:`.forces`, :mod:`.component` and :mod:`.hooks` (the
protocol) < :mod:`.halfstep`, :mod:`.walker`, :mod:`.controller` (the plant)
< :mod:`.components` (the mechanisms) < :mod:`.registry` < :mod:`.params`,
:mod:`.records` < :mod:`.config` < :mod:`.stride`.
"""
