"""Scheme x thrust_floor x trigger sweep of docs/DEPARTURES.md: python schemes_sweep.py PART H (PART 0 or 1)."""
import sys; import pathlib; sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent)); sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from sweep_loop import run
import warnings, json, time, numpy as np; warnings.simplefilter('ignore')
part=int(sys.argv[1]); h=float(sys.argv[2])
cases=[(s,f,tr) for f in (0.0, 0.1) for tr in ('event','time') for s in ('FTCFB','CFB','DSC')]
for j,(sch,fl,tr) in enumerate(cases):
    if j%2!=part: continue
    t0=time.time()
    r,E,U,X,TT=run(h=h, plant_kw=dict(form='channel'), ctrl_kw=dict(scheme=sch, thrust_floor=fl, trigger=tr))
    iae = (np.abs(E).sum(axis=0)*h).round(3).tolist()
    print(json.dumps(dict(scheme=sch,floor=fl,trigger=tr,h=h,**r,iae=iae,maxabs_angle=float(np.abs(X[:,:2]).max().round(3)),wall=round(time.time()-t0,1))), flush=True)
