"""The pulsed pursuer (``fly_path = outside``) and the summary fields that test Theorem 2's premise
and eqs. (11)-(12)'s purpose.

* the per-period accumulators (least inter-bird distance, longest nearest-neighbour link, "a bird
  under eq. 5") against plain NumPy;
* the switch: a name or 0/1 wherever a value enters, ``inside`` the default;
* herding runs (float64, short start distances): with ``outside`` no bird is under eq. (5)
  during FLY (``fly_push_fraction`` <= 0.01) on the three presets, with ``inside`` most of FLY
  pushes (> 0.5 on paper-fig17); the summary's spacing and link fields equal a NumPy pass over
  the run's recorded flock where the record is taken at every period's end;
* finite gradients of the new distances at zero distance.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, presets
from jaxflock.herding import MotionParams, herd_jit, pursuer
from jaxflock.herding import world as hw
from jaxflock.herding.scenario import switch_code
from jaxflock.params import ParameterError

FIELDS = ("fly_push_fraction", "tau_e_s", "tau_f_s", "nodes_per_refresh_mean",
          "min_bird_spacing_m", "max_link_m")


def test_pairs_against_numpy():
    rng = np.random.default_rng(0)
    for n in (2, 3, 5, 8, 16, 17):
        x = rng.normal(size=(n, 3)) * 3.0
        mask = np.ones(n, bool)
        if n > 3:
            mask[-1] = False
        sp2, nn2 = hw._pairs(jnp.asarray(x.T), jnp.asarray(mask))
        xm = x[mask]
        D = np.linalg.norm(xm[:, None] - xm[None], axis=-1)
        np.fill_diagonal(D, np.inf)
        np.testing.assert_allclose(np.sqrt(float(sp2)), D.min(), rtol=1e-12)
        np.testing.assert_allclose(np.sqrt(float(nn2)), D.min(1).max(), rtol=1e-12)
    sp2, nn2 = hw._pairs(jnp.zeros((3, 1)), jnp.ones(1, bool))
    assert np.isinf(float(sp2)) and float(nn2) == 0.0


def test_pushing_against_numpy():
    rng = np.random.default_rng(1)
    R_fear = 10.0
    for _ in range(50):
        x = rng.normal(size=(6, 3)) * 8.0
        v = rng.normal(size=(6, 3))
        x_p = rng.normal(size=(2, 3)) * 8.0
        v_p = rng.normal(size=(2, 3))
        mask = rng.random(6) < 0.8
        want = False
        for k in range(2):
            r = x - x_p[k]
            on = (np.sum(r * r, 1) < R_fear**2) & (np.sum(r * (v - v_p[k]), 1) < 0) & mask
            want |= bool(on.any())
        got = hw._pushing(jnp.asarray(x.T), jnp.asarray(v.T), jnp.asarray(x_p),
                          jnp.asarray(v_p), jnp.asarray(mask), R_fear)
        assert bool(got) == want


def test_switch_names_and_default():
    assert MotionParams.calibrated().fly_path == 0.0
    assert switch_code("fly_path", "outside") == 1.0
    assert switch_code("fly_path", "inside") == 0.0
    sc, _, info = presets.build("paper-fig17", dict(fly_path="outside", fly_fear_margin=2.0,
                                                    stride=0))
    assert float(sc.motion.fly_path) == 1.0 and float(sc.motion.fly_fear_margin) == 2.0
    assert info["fly_path"] == "outside"
    with pytest.raises(ParameterError, match="fly_path"):
        MotionParams.calibrated(fly_path="around")
    with pytest.raises(ParameterError, match="fly_fear_margin"):
        MotionParams.calibrated(fly_fear_margin=-1.0)


def test_gradients_finite_at_zero_distance():
    mp = MotionParams.calibrated(fly_path="outside")
    x = jnp.asarray([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    mask = jnp.ones(2, bool)

    def f(q):
        d_p, gate = pursuer.outside_gate(q, q, x, mask, 10.0, mp)
        return d_p + gate

    g = jax.grad(f)(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(g)))
    g2 = jax.grad(lambda a: hw._sqrt0(a))(jnp.asarray(0.0))
    assert np.isfinite(float(g2))


def _run(name, fly_path, start, seed=0, **over):
    sc, cfg, _ = presets.build(name, dict(seed=seed, start_distance=start, fly_path=fly_path,
                                          stride=0, **over))
    s, _ = herd_jit(jax.random.PRNGKey(seed), sc, cfg)
    return {k: float(v) for k, v in jax.device_get(s).items()}


@pytest.mark.parametrize("name,start,t_max", [("paper-fig16", 900.0, 150.0),
                                              ("paper-fig17", 200.0, None),
                                              ("paper-fig18", 150.0, None)])
def test_outside_does_not_push_while_flying(name, start, t_max):
    # (Fig. 16's 8 m bound admits waypoints only from about 800 m: 150 s of herding from 900 m)
    s = _run(name, "outside", start, **({} if t_max is None else dict(t_max=t_max)))
    for k in FIELDS:
        assert np.isfinite(s[k]), k
    assert s["fly_push_fraction"] <= 0.01
    assert s["n_engagements"] >= 1
    assert 0.0 <= s["nodes_per_refresh_mean"] <= 5.0
    assert s["approach_violation_m"] == 0.0


def test_inside_pushes_while_flying():
    s = _run("paper-fig17", "inside", 200.0)
    assert s["fly_push_fraction"] > 0.5


def test_spacing_fields_against_the_record():
    """With a record at every control period's end (stride = control period) the summary's
    least spacing and longest nearest-neighbour link are those of the recorded flock."""
    sc, cfg, _ = presets.build("paper-fig18", dict(seed=0, start_distance=60.0, stride=4,
                                                   block=4, fly_path="outside"))
    s, traj = herd_jit(jax.random.PRNGKey(0), sc, cfg)
    x = np.asarray(traj["x"])[np.asarray(traj["valid"])][:, np.asarray(sc.mask, bool)]
    D = np.linalg.norm(x[:, :, None] - x[:, None, :], axis=-1)
    idx = np.arange(D.shape[1])
    D[:, idx, idx] = np.inf
    # the record stops at the end of a chunk; the summary may see up to its end: <= / >=
    assert float(s["min_bird_spacing_m"]) <= D.min() + 1e-9
    assert float(s["max_link_m"]) >= D.min(2).max(1).max() - 1e-9
    np.testing.assert_allclose(float(s["min_bird_spacing_m"]), D.min(), rtol=0.05)


def test_dpmin_json_reports_theorem2_and_eq18(capsys):
    """``dpmin --json`` carries eq. (20)'s inputs and eq. (18) with rho_F; eq. (18) is
    R_div cot(theta_max), sin(theta_max) = rho_F / (k_g ||v_d||), rho_F over X_p of the
    initial flock."""
    import json
    import math

    from jaxflock.cli import main
    from jaxflock.herding.geometry import push_bound

    rc = main(["dpmin", "--preset", "paper-fig18", "--set", "fly_path=outside", "--lo", "100",
               "--hi", "300", "--candidates", "2", "--tol", "200", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("dpmin_m", "dpmin_theorem2_m", "dpmin_eq18_m", "theta_rad", "tau_e_s", "tau_f_s",
              "fly_push_fraction", "nodes_per_refresh_mean"):
        assert k in out, k
    sc, _, _ = presets.build("paper-fig18", dict(stride=0))
    x0 = np.asarray(sc.x0)[np.asarray(sc.mask)]
    rho_F, _ = push_bound(x0, None, float(sc.flock.k_p), float(sc.flock.R_fear),
                          float(sc.herd.R_min))
    th = math.asin(min(1.0, rho_F / float(sc.flock.k_g)))  # ||v_d|| = 1 m/s
    assert out["dpmin_eq18_m"] == pytest.approx(30.0 / math.tan(th), rel=1e-9)
    if out["dpmin_status"] == "ok":
        assert out["fly_push_fraction"] <= 0.01
