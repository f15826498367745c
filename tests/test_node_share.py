"""node_share: the share of control periods in which a pursuer holds a node of Alg. 2's set (the
nodes each pursuer actually receives; nodes_per_refresh_mean also counts the empty refreshes a
pursuer without a node requests every period)."""
import jax
import numpy as np

from jaxflock import presets
from jaxflock.herding import herd_jit


def _run(**sets):
    scen, cfg, _ = presets.build("paper-fig17", dict(dict(n=5, start_distance=120.0,
                                                          t_max=80.0, stride=0), **sets))
    return {k: float(v) for k, v in herd_jit(jax.random.PRNGKey(0), scen, cfg)[0].items()}


def test_node_share_counts_periods_with_a_node():
    one = _run()
    assert 0.9 < one["node_share"] <= 1.0
    # two pursuers share one Alg. 2 set near D_p,min of Fig. 17's flock (78 m, seed 0): one of
    # them is often without a node (0.79 measured), and each period without one requests a
    # refresh, so refreshes far outnumber the nodes handed out
    two = _run(n=16, start_distance=82.0, t_max=100.0, n_pursuers=2)
    assert 0.5 < two["node_share"] < 0.95
    assert two["n_refreshes"] > 100 and two["nodes_per_refresh_mean"] < 0.2
    assert np.isnan(_run(policy="hold")["node_share"])  # no waypoint sets: no share
