"""Fuzzy membership sensitivity of docs/REPRODUCTION.md: python fuzzy_sweep.py PART (0 or 1)."""
import sys; import pathlib; sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent)); sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from sweep_loop import run
import warnings, json, time, numpy as np; warnings.simplefilter('ignore')
part=int(sys.argv[1])
cases=[dict(fuzzy_width=0.5), dict(fuzzy_width=2.0), dict(fuzzy_centers=(-4.0,-2.0,0.0,2.0,4.0), fuzzy_width=2.0), dict(fuzzy_centers=(-1.0,0.0,1.0), fuzzy_width=1.0)]
for j,kw in enumerate(cases):
    if j%2!=part: continue
    t0=time.time()
    r,E,U,X,TT=run(h=0.001, plant_kw=dict(form='channel'), ctrl_kw=kw)
    print(json.dumps(dict(**{k:(list(v) if isinstance(v,tuple) else v) for k,v in kw.items()},h=0.001,**r,wall=round(time.time()-t0,1))), flush=True)
