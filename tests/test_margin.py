"""margin_per_sigma: a herder that knows its tracker's noise widens its own bound (the safety
filter's and the policy's R_min + margin_per_sigma * obs.sigma) while the run is scored against
R_min."""
import jax
import numpy as np

from jaxflock import presets
from jaxflock.herding import herd_jit

KW = dict(n=5, start_distance=200.0, t_max=120.0, stride=0)


def _run(**sets):
    scen, cfg, _ = presets.build("paper-fig17", dict(KW, **sets))
    return {k: float(v) for k, v in herd_jit(jax.random.PRNGKey(0), scen, cfg)[0].items()}


def test_no_noise_no_margin_change():
    """Without tracker noise the margin adds nothing: the run equals the plain one bit for bit."""
    a, b = _run(), _run(margin_per_sigma=4.0)
    for k in a:
        assert (a[k] == b[k]) or (np.isnan(a[k]) and np.isnan(b[k])), k


def test_the_margin_keeps_the_true_bound_under_noise():
    """At 0.5 m of tracker noise the bound-hugging herder breaks the true 5 m bound (the filter
    acts on the noisy report); with 4 sigma of margin it keeps it, by about the margin."""
    plain = _run(**{"obs.sigma": 0.5})
    wide = _run(**{"obs.sigma": 0.5, "margin_per_sigma": 4.0})
    assert plain["approach_violation_m"] > 0.05
    assert wide["approach_violation_m"] == 0.0
    assert wide["min_pursuer_distance_m"] > 5.0 + 1.0  # scored against R_min = 5 m
