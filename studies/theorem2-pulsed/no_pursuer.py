"""The no-pursuer baseline of sweeps/spacing_bounds.toml: the same flocks (paper-fig17,
paper-fig18, seeds 0-7, the presets' start distances and run lengths) with eq. (5) switched off
(``pursuer_on=False``, as ``jaxflock simulate --no-pursuer``). Prints a CSV of seed, preset,
min_bird_spacing_m, max_link_m, fragmented.

    JAX_ENABLE_X64=1 python studies/theorem2-pulsed/no_pursuer.py > no_pursuer.csv
"""
import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import presets
from jaxflock.herding import herd_batch, stack_scenarios

print("preset,seed,min_bird_spacing_m,max_link_m,fragmented,sim_time_s")
for name in ("paper-fig17", "paper-fig18"):
    scs, cfg = [], None
    for sd in range(8):
        sc, cfg, _ = presets.build(name, dict(seed=sd, stride=0), pursuer_on=False)
        scs.append(sc)
    keys = jnp.stack([jax.random.PRNGKey(sd) for sd in range(8)])
    s, _ = herd_batch(keys, stack_scenarios(scs), cfg)
    s = jax.device_get(s)
    for sd in range(8):
        print(f"{name},{sd},{float(s['min_bird_spacing_m'][sd]):.6g},"
              f"{float(s['max_link_m'][sd]):.6g},{bool(s['fragmented'][sd])},"
              f"{float(s['sim_time_s'][sd]):.6g}")
