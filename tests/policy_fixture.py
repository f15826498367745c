"""The scenarios of the m-waypoint bit-identity fixture (tests/data/mwaypoint_summaries.json).

``python tests/policy_fixture.py`` records the float64 summaries of ``SCENARIOS`` with the code it
runs against; the fixture in the repository was recorded from main at 9b32422 (issue 11 merged),
before the herding rollout was split into world + policy (issue 12), and re-recorded (same rows,
same keys) when the control period's dynamics scan was rolled (studies/benchmarks/RESULTS-herding.md:
137 of 528 values moved, by at most 7.7e-12 relative, no integer or boolean). test_policies.py
replays them through ``herd`` (the world with the ``mwaypoint`` policy), bit for bit.
"""
from __future__ import annotations

import json
import math
import pathlib
import sys

PATH = pathlib.Path(__file__).parent / "data" / "mwaypoint_summaries.json"

#: (preset, overrides): the three presets at seeds 0-5, shortened start distances so the fixture
#: runs in a few minutes on two cores, plus sknn:3 and knn:4 rows
SCENARIOS = (
    [("paper-fig16", dict(seed=s, start_distance=250.0)) for s in range(6)]
    + [("paper-fig17", dict(seed=s, start_distance=200.0)) for s in range(6)]
    + [("paper-fig18", dict(seed=s, start_distance=150.0)) for s in range(6)]
    + [("paper-fig17", dict(seed=s, start_distance=200.0, graph="sknn:3")) for s in (0, 1, 2)]
    + [("paper-fig16", dict(seed=s, start_distance=250.0, graph="knn:4")) for s in (0, 1)]
    + [("paper-fig17", dict(seed=0, start_distance=120.0, node_advance="latched",
                            selection="greedy"))]
)
#: the rows the default suite replays (all of them: ``-m slow``)
FAST = (6, 23)


def run(i):
    import jax

    from jaxflock import presets
    from jaxflock.herding import herd_jit

    name, ov = SCENARIOS[i]
    sc, cfg, _ = presets.build(name, dict(ov, stride=0))
    s, _ = herd_jit(jax.random.PRNGKey(int(ov["seed"])), sc, cfg)
    return {k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in ((k, jax.device_get(a).item()) for k, a in s.items())}


def main():
    import jax

    jax.config.update("jax_enable_x64", True)
    rows = []
    for i, (name, ov) in enumerate(SCENARIOS):
        rows.append(dict(preset=name, overrides=ov, summary=run(i)))
        print(i, name, ov, rows[-1]["summary"]["success"], rows[-1]["summary"]["sim_time_s"],
              file=sys.stderr)
    PATH.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
