"""Populations of participants: the stride loop, vmapped and split over devices, and what
is computed through it (gradients, gait analysis).

:mod:`.inputs` (the one path from a user's inputs to the loop's), :mod:`.loop` (the stride
loop), :mod:`.simulation` (``simulate``, ``simulate_population``), :mod:`.streams` (the key
streams), :mod:`.differentiable` (gradients through whole runs), :mod:`.gait` (the stride map,
periodic gaits, Floquet multipliers, the internal model at a gait).
"""
