import numpy as np
from jaxflock.analysis import behaviour as b
r = b.run(["policies/param-fig16"], "paper-fig17", 190.0, seeds=1, stride=4, sets={"block": 4})
s = r["policies/param-fig16"]["series"]
m = r["policies/param-fig16"]["median"]
print({k: round(v, 3) for k, v in m.items() if isinstance(v, float)})
t, p, on = s["t"], s["push"], s["on"]
sel = (t > 40) & (t < 60)
for ti, pi, oi in zip(t[sel], p[sel], on[sel]):
    print(f"{ti:6.1f} {pi*1000:7.1f} {int(oi)}")
