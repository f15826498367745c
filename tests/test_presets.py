"""Section VIII (Figs. 16-18): the three presets herd their flocks as the paper reports, and
without the pursuer every one of them flies into the PZ (so the presets prove something).

One batched run of the six scenarios (padded to 16 birds), float64, seed 0. The bands are
regression bands, +-10 % around the measured values of the chosen defaults (Alg. 1-2 as printed,
docs/interpretations.md; seed 0, float64: 854.9 m, 259.8 m and 164.0 m) and +-15 % around their
ratios (3.29 and 1.58), so a change in the headline numbers fails here; the paper's 700, 270 and
150 m are quoted in docs/parameters.md with the reasons for the differences.
"""
import jax
import numpy as np
import pytest

from jaxflock import presets
from jaxflock.herding import herd_batch, stack_scenarios
from jaxflock.params import ParameterError

NAMES = ("paper-fig16", "paper-fig17", "paper-fig18")


@pytest.fixture(scope="module")
def results():
    scs, cfg = [], None
    for on in (True, False):
        for name in NAMES:
            sc, c, _ = presets.build(name, dict(n_max=16, steps=24000, stride=0), pursuer_on=on)
            scs.append(sc)
            cfg = c
    keys = jax.numpy.stack([jax.random.PRNGKey(0)] * len(scs))
    s, _ = herd_batch(keys, stack_scenarios(scs), cfg)
    s = jax.tree_util.tree_map(np.asarray, s)
    return {(name, on): {k: v[i] for k, v in s.items()}
            for i, (on, name) in enumerate([(o, n) for o in (True, False) for n in NAMES])}


def test_presets_meet_the_herding_objectives(results):
    for name, R_min in zip(NAMES, (8.0, 5.0, 5.0)):
        s = results[(name, True)]
        assert s["success"], name
        assert not s["entered_pz"] and not s["fragmented"], name
        # eq. (13) is a hard constraint: the safety filter keeps it within 1 cm at every step
        assert s["min_pursuer_distance_m"] >= R_min - 0.01, name
        assert s["approach_violation_m"] <= 0.01, name
        # started far enough out, the pursuer stays out of the PZ too
        assert not s["pursuer_entered_pz"] and s["min_pursuer_pz_clearance_m"] > 50.0, name
    assert np.isnan(results[("paper-fig16", False)]["min_pursuer_pz_clearance_m"])


def test_pursuer_may_enter_the_pz_when_herding_starts_late():
    """Section VIII on Fig. 16: "while the flock is successfully steered away from PZ, the
    pursuer itself may end up intruding into PZ"; the cure is to start herding farther out."""
    # (with the printed Alg. 1-2 the Fig. 16 herding takes 850-930 m: from 830 m the flock
    # crosses the line beside the PZ and the pursuer, on its far side, enters it; from 920 m not)
    lab = [(start, seed) for start in (830.0, 920.0) for seed in (0, 1, 2)]
    scs, cfg = [], None
    for start, seed in lab:
        sc, cfg, _ = presets.build("paper-fig16", dict(n_max=16, steps=24000, stride=0,
                                                       seed=seed, start_distance=start))
        scs.append(sc)
    keys = jax.numpy.stack([jax.random.PRNGKey(seed) for _, seed in lab])
    s, _ = herd_batch(keys, stack_scenarios(scs), cfg)
    s = jax.tree_util.tree_map(np.asarray, s)
    late = [i for i, (start, _) in enumerate(lab) if start == 830.0]
    early = [i for i, (start, _) in enumerate(lab) if start == 920.0]
    for i in late + early:  # the flock is diverted either way, no bird inside the PZ
        assert s["success"][i] and not s["entered_pz"][i], lab[i]
    assert sum(bool(s["pursuer_entered_pz"][i]) for i in late) >= 2
    assert all(s["min_pursuer_pz_clearance_m"][i] < 0 for i in late if s["pursuer_entered_pz"][i])
    assert not any(s["pursuer_entered_pz"][i] for i in early)


def test_herding_distances_order_and_bands(results):
    d16, d17, d18 = (float(results[(n, True)]["herding_distance_m"]) for n in NAMES)
    assert d16 > d17 > d18
    assert 0.9 * 854.9 < d16 < 1.1 * 854.9  # paper 700
    assert 0.9 * 259.8 < d17 < 1.1 * 259.8  # paper 270
    assert 0.9 * 164.0 < d18 < 1.1 * 164.0  # paper 150
    assert 0.85 * 1.584 < d17 / d18 < 1.15 * 1.584  # paper 1.8
    assert 0.85 * 3.291 < d16 / d17 < 1.15 * 3.291  # paper 2.6 (ours is larger: docs)


def test_radius_behaviour(results):
    for name in NAMES[:2]:  # bounded, no growth (Figs. 16-17)
        s = results[(name, True)]
        assert s["max_radius_m"] <= 1.05 * s["initial_radius_m"]
        assert s["final_radius_m"] <= s["initial_radius_m"]
    s = results[("paper-fig18", True)]  # the almost linear 5 birds close up (Fig. 18)
    assert s["initial_radius_m"] > 12.0 and s["final_radius_m"] < 0.4 * s["initial_radius_m"]


def test_no_pursuer_enters_the_pz(results):
    for name in NAMES:
        s = results[(name, False)]
        assert s["entered_pz"] and not s["success"], name


def test_preset_errors():
    with pytest.raises(ParameterError, match="unknown preset"):
        presets.build("paper-fig99")
    with pytest.raises(ParameterError, match="unknown parameter"):
        presets.build("paper-fig17", {"R_minn": 3})
    with pytest.raises(ParameterError, match="R_min"):
        presets.build("paper-fig17", {"R_min": -1.0})
    with pytest.raises(ParameterError, match="start_distance"):
        presets.build("paper-fig17", {"start_distance": 0})
    with pytest.raises(ParameterError, match="n="):
        presets.build("paper-fig17", {"n": 20, "n_max": 16})


@pytest.mark.slow
def test_presets_over_seeds():
    """Seeds 1-3: every preset still succeeds, keeps the approach bound and the ordering."""
    scs, lab, cfg = [], [], None
    for seed in (1, 2, 3):
        for name in NAMES:
            sc, cfg, _ = presets.build(name, dict(n_max=16, steps=24000, stride=0, seed=seed))
            scs.append(sc)
            lab.append((name, seed))
    keys = jax.numpy.stack([jax.random.PRNGKey(seed) for _, seed in lab])
    s, _ = herd_batch(keys, stack_scenarios(scs), cfg)
    s = jax.tree_util.tree_map(np.asarray, s)
    d = {}
    for i, (name, seed) in enumerate(lab):
        assert s["success"][i] and not s["entered_pz"][i], (name, seed)
        R_min = 8.0 if name == "paper-fig16" else 5.0
        assert s["min_pursuer_distance_m"][i] >= R_min - 0.01, (name, seed)
        d[(name, seed)] = float(s["herding_distance_m"][i])
    for seed in (1, 2, 3):
        assert d[("paper-fig16", seed)] > d[("paper-fig17", seed)] > d[("paper-fig18", seed)]
