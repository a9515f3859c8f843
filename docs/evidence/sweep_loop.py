"""Sweep loop used for docs/DEPARTURES.md (in-process cores, before the _initialize fix of phi_d/theta_d)."""
import sys, math, time
sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parents[2]))
import numpy as np
from plant_fmu.parameters import PlantParameters
from plant_fmu.dynamics import Plant
from controller_fmu.parameters import ControllerParameters
from controller_fmu.core import Controller

def ref(t):
    w = math.pi/9
    return (0.0, t/8, math.sin(w*t), math.cos(w*t)), (0.0, 1/8, w*math.cos(w*t), -w*math.sin(w*t))

def run(h=0.005, T=20.0, plant_kw={}, ctrl_kw={}, verbose=False):
    pp = PlantParameters(**plant_kw); cp = ControllerParameters(**ctrl_kw)
    pl = Plant(pp); c = Controller(cp)
    N = int(round(T/h))
    E = np.zeros((N, 6)); X = np.zeros((N+1, 12)); X[0] = pl.x
    U = np.zeros((N, 6)); TT = np.zeros(N)
    status = 'ok'
    for k in range(N):
        t = k*h
        x = pl.x
        r, rd = ref(t)
        out = c.step(t, h, x[:6], x[6:], r, rd)
        E[k] = out.v1; U[k] = out.u_a; TT[k] = out.tau_T
        if cp.attitude_reference and pp.form == 'channel':
            pl.step(t, h, out.tau_T, out.u_a[:3], out.u_a[3:])
        else:
            pl.step(t, h, out.tau_T, out.u_a[:3])
        X[k+1] = pl.x
        if not np.all(np.isfinite(pl.x)) or np.max(np.abs(pl.x[:6])) > 1e3:
            status = f'diverged at t={t:.3f}'
            E = E[:k+1]; U=U[:k+1]; break
    tt = np.arange(len(E))*h
    m = tt >= 12
    res = dict(status=status, tx=c.transmissions.tolist())
    if m.any():
        res['maxerr_12_20'] = np.abs(E[m]).max(axis=0).round(4).tolist()
    return res, E, U, X, TT

if __name__ == '__main__':
    for form in ['channel', 'rigid_body']:
        for h in [0.005, 0.001]:
            t0=time.time()
            r = run(h=h, plant_kw=dict(form=form))[0]
            print(form, h, r, f'{time.time()-t0:.1f}s', flush=True)
