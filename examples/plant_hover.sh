#!/usr/bin/env bash
# The plant FMU alone, with fmpy's command-line tool: hovering at its trim thrust, and the same
# thrust with the Table 1 disturbances on. Run from anywhere, with the venv active (fmpy and
# python on PATH); writes OUTPUT_DIR/plant_hover.csv and OUTPUT_DIR/plant_drift.csv.
#
#   examples/plant_hover.sh [OUTPUT_DIR]        # default results/examples
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results/examples}
mkdir -p "$out"

# fmus/ is build output: (re)build it when missing or stale
python -c "from orchestration.fmi.build import build; build()"

# Trim: tau_T = m*g = 19.6 N (eq. (3) applies rho_4 to tau_T*cos(phi)*cos(theta) - m*g, so the
# trim does not depend on the loss of effectiveness); disturbances off; bias faults never start.
fmpy simulate fmus/QuadrotorPlant.fmu \
    --start-values tau_T 19.6 d_scale 0 \
        b_onset_1 1e9 b_onset_2 1e9 b_onset_3 1e9 b_onset_4 1e9 b_onset_5 1e9 b_onset_6 1e9 \
    --stop-time 5 --output-interval 0.001 --output-file "$out/plant_hover.csv"

# Same thrust, default parameters: the disturbances act from t = 0 (the bias faults from 8 s).
fmpy simulate fmus/QuadrotorPlant.fmu \
    --start-values tau_T 19.6 \
    --stop-time 5 --output-interval 0.001 --output-file "$out/plant_drift.csv"

python - "$out" <<'EOF'
import sys
import numpy as np
from fmpy.util import read_csv

out = sys.argv[1]
start = {"phi": 0.0, "theta": 0.0, "psi": np.pi / 4, "z": 1.0, "x": 1.0, "y": 0.0}
for name in ("plant_hover", "plant_drift"):
    r = read_csv(f"{out}/{name}.csv")
    dev = max(np.max(np.abs(r[n] - s)) for n, s in start.items())
    print(f"{name}: {len(r)} rows to t = {r['time'][-1]:g} s; z(end) = {r['z'][-1]:.6g} m, "
          f"theta(end) = {r['theta'][-1]:.6g} rad; largest deviation from the start pose {dev:.3g}")
EOF
