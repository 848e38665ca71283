"""Sweep behind docs/beyond/periodic-exo.md (output: periodic-exo-sweep.jsonl).

Run: python docs/beyond/periodic_exo_sweep.py > docs/beyond/periodic-exo-sweep.jsonl (about
3 min of compile + 1-2 s per point on 2 cores); with the argument ``lead``, the nominal lead
moved off the heel strike instead (docs/beyond/periodic-exo.md, "A nominal lead off heel
strike"); with ``learned``, the locking range of the device with the phase in the learner's
state and the lead in its controller (``exo_periodic_learned``, lead_unit 1 and 100, 1000
strides), with ``learned-lead`` that device from leads off heel strike (2000 strides), and
with ``lead-energy`` the energy rate over the locked phase (fixed leads, controller only)
(docs/beyond/periodic-exo.md, "The phase in the learner"; output
periodic-exo-learned-sweep.jsonl). Each point: 16 participants, 400 strides, the
periodic-exo protocol (30 s baseline, then impulses, initial phases uniform), last 100 strides.
entrained_mean: participants whose mean stride period is within 0.5% of the impulse period and
whose impulse phase is locked (|mean of exp(2 pi i phase)| > 0.9); phase: median over
participants of the circular mean phase; R: median concentration.
"""
import jax; jax.config.update("jax_enable_x64", True)
import numpy as np, time, sys, json
from locad_jax.workflows import protocols as pr
from locad_jax.workflows import runner
from locad_jax.workflows.experiments import Experiment
P = 16; T0 = 3.68
prot = pr.Protocol([pr.Phase(30, -0.35, -0.35, "baseline", None), pr.Phase(2600, -0.35, -0.35, "adaptation", None)], 3.0)
def case(mag, off, gain, lr, lead=0.0, unit=None, N=400):
    s = {'exo_periodic.magnitude': mag, 'exo_periodic.period': round(T0*(1+off), 4), 'exo_periodic.phase_gain': [gain, 0.0],
         'exo_periodic.start_time': 30/0.3112, 'exo_periodic.nominal_lead': round(0.92 + lead*T0*(1+off), 4)}
    if unit is not None: s['exo_periodic.lead_unit'] = unit
    if lr == 0: s.update(learning_rate=0.0, memory_rate=0.0, memory_formation_rate=0.0)
    e = Experiment("t", "", "", "", prot, N, s, varied={"exo_periodic.phase": (0, 1)}, records=("impulse_phase",),
                   config={"devices": ("exo_periodic" if unit is None else "exo_periodic_learned",)})
    r = runner.run(e, P, 0, N); df = r.table(prot)
    T = s['exo_periodic.period']*0.31120
    sp = df.pivot(index="stride", columns="participant", values="stride_period").to_numpy()
    ph = df.pivot(index="stride", columns="participant", values="impulse_phase").to_numpy()
    w = slice(N-100, N)
    err = np.abs(np.nanmedian(sp[w], axis=0)/T - 1); errm = np.abs(np.nanmean(sp[w], axis=0)/T - 1)
    z = np.nanmean(np.exp(2j*np.pi*ph[w]), axis=0)
    en = df.pivot(index="stride", columns="participant", values="energy_rate").to_numpy()
    return dict(mag=mag, off=off, gain=gain, lr=lr, lead=lead, unit=unit, N=N, energy=float(np.nanmedian(np.nanmean(en[w], axis=0))),
                near_hs=int((np.abs(np.angle(z)/(2*np.pi)) < 0.1).sum()), entrained=int(((err < 0.005) & (np.abs(z) > 0.9)).sum()), P=P,
                med_err=float(np.median(err)), entrained_mean=int(((errm < 0.005) & (np.abs(z) > 0.9)).sum()), max_err_mean=float(errm.max()), phase=float(np.median(np.angle(z)/(2*np.pi))),
                R=float(np.median(np.abs(z))), fallen=int(np.asarray(r.fallen).sum()))
cases = []
if sys.argv[1:] == ["learned"]:   # locking range, the phase in the learner (1000 strides)
    cases = [(0.01, off, g, lr, 0.0, unit, 1000) for unit in (1.0, 100.0) for lr in (1.2e-4, 0)
             for off in (-0.08, -0.04, 0.04, 0.08) for g in (0.0, 0.25, 0.5, 1.0)]
elif sys.argv[1:] == ["learned-lead"]:   # from leads off heel strike (2000 strides)
    cases = [(0.01, off, 0.5, 1.2e-4, lead, unit, 2000) for unit in (1.0, 10.0, 100.0)
             for off in (-0.04, 0.04) for lead in (-0.2, -0.1, 0.0, 0.1, 0.2)]
elif sys.argv[1:] == ["lead-energy"]:   # the energy over the locked phase, controller only
    P = 8
    cases = [(0.01, off, 0.5, 0, round(lead, 2)) for off in (-0.04, 0.04)
             for lead in np.arange(-0.2, 0.31, 0.05)]
elif sys.argv[1:] == ["lead"]:   # the nominal lead moved off heel strike (fraction of the period)
    cases = [(0.01, off, 0.5, lr, lead) for lr in (1.2e-4, 0) for off in (-0.04, 0.04)
             for lead in (-0.2, -0.1, 0.1, 0.2)]
for lr in (1.2e-4, 0) if not cases else ():
    for off in (-0.04, 0.04):
        for mag in (0.005, 0.01, 0.02, 0.04):
            cases.append((mag, off, 0.5, lr))
        for g in (0.0, 0.25, 1.0):
            cases.append((0.01, off, g, lr))
    for off in (-0.08, -0.06, -0.02, 0.02, 0.06, 0.08):
        cases.append((0.01, off, 0.5, lr))
for c in cases:
    t = time.time(); r = case(*c); r["wall"] = round(time.time()-t, 1)
    print(json.dumps(r)); sys.stdout.flush()
