import sys, time, itertools, json
import numpy as np
from jaxflock.optimise.train import check_spec, _Problem
d = float(sys.argv[1]); preset = sys.argv[2] if len(sys.argv) > 2 else "paper-fig16"
tmax = float(sys.argv[3]) if len(sys.argv) > 3 else 200.0
spec = check_spec({"policy": {"name": "param"},
                   "scenarios": {"preset": preset, "n": [16], "flock_seeds": list(range(100, 106)),
                                 "per_generation": 12, "start_distance": [d, d],
                                 "lateral_offset": [-10.0, 10.0], "t_max": tmax}})
prob = _Problem(spec)
A = [-40, -20, -10, 0, 10, 20, 40]
C = [-3.0, 0.0, 2.0]
G = [-3.0, 0.0, 3.0]
th = []
for a, c, g in itertools.product(A, C, G):
    th.append([np.arctanh(a / 90.0), 0.0, c, g])
th = np.asarray(th)
keys, batch, lat0 = prob.scenarios(0, 0, 12, spec["scenarios"])
t0 = time.time()
f, s = prob.fitness(keys, batch, lat0, th)
print("wall", time.time() - t0, file=sys.stderr)
for (a, c, g), fi, si in zip(itertools.product(A, C, G), f, s):
    print(f"a'={a:4d} c={c:5.1f} g={g:5.1f}  fit={fi:.3f} succ={si:.2f}")
