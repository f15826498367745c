"""``jaxflock analyse behaviour`` (issue 13: what a policy does): eq. (5) on recorded states
against a hand computation, the episode split, and one short CLI run."""
import json

import numpy as np
import pytest

from jaxflock.analysis import behaviour


def test_push_series_is_eq5_on_the_records():
    # two birds, one record step of 1 s; the pursuer flies at +1 m/s along x
    t = np.array([0.0, 1.0])
    x_p = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    # bird 0: 5 m ahead of the pursuer along +y, still (the pursuer passes it: r . rdot = -r_x);
    # bird 1: 30 m away (beyond R_fear = 20 m)
    x = np.array([[[1.0, 5.0, 0.0], [0.0, 30.0, 0.0]],
                  [[1.0, 5.0, 0.0], [0.0, 30.0, 0.0]]])
    v = np.zeros_like(x)
    mask = np.array([True, True])
    lat = np.array([0.0, 1.0, 0.0])
    push, on, nact, near = behaviour.push_series(t, x, v, mask, x_p, 10.0, 20.0, lat)
    # record 0: r = (1, 5, 0), rdot = -(1, 0, 0): r . rdot = -1 < 0, on; H_y = 5 / 26^1.5
    # record 1: r = (0, 5, 0), r . rdot = 0: off
    assert on.tolist() == [True, False] and nact.tolist() == [1, 0]
    assert push[0] == pytest.approx(10.0 * 5.0 / 26.0 ** 1.5 / 2.0, rel=1e-12)
    assert push[1] == 0.0
    assert near == pytest.approx([np.sqrt(26.0), 5.0])
    # a padded bird changes nothing
    x3 = np.concatenate([x, np.zeros((2, 1, 3))], axis=1)
    p3, *_ = behaviour.push_series(t, x3, np.zeros_like(x3), np.array([True, True, False]), x_p,
                                   10.0, 20.0, lat)
    assert p3 == pytest.approx(push)


def test_episodes_count_pushes_and_the_gaps_between_them():
    on, off = behaviour.episodes([False, True, True, False, False, True, False], 2.0)
    assert on.tolist() == [4.0, 2.0] and off.tolist() == [4.0]
    on, off = behaviour.episodes([True] * 5, 0.5)
    assert on.tolist() == [2.5] and off.size == 0
    on, off = behaviour.episodes([], 1.0)
    assert on.size == 0 and off.size == 0


def test_analyse_behaviour_cli(tmp_path, capsys):
    from jaxflock.cli import main

    out = tmp_path / "beh"
    rc = main(["analyse", "behaviour", "hold", "--preset", "paper-fig18", "--start", "150",
               "--seeds", "1", "--out", str(out), "--json"])
    assert rc == 0
    body = json.loads(capsys.readouterr().out)
    m = body["policies"]["hold"]["median"]
    assert m["runs"] == 1 and 0.0 < m["pushing_share"] <= 1.0
    # hold pushes from the far side, towards the locus, at the approach bound (5 m) or beyond
    assert m["station_lateral_m"] < 0 and m["mean_lateral_push"] > 0
    assert m["nearest_while_pushing_m"] >= 5.0 - 0.01
    for f in ("behaviour.json", "behaviour.md", "behaviour.png"):
        assert (out / f).stat().st_size > 0


@pytest.mark.parametrize("argv", [["--start", "-1"], ["--start", "100", "--set", "seed=3"],
                                  ["--start", "100", "--preset", "nope"]])
def test_analyse_behaviour_bad_input_is_one_line(argv, capsys):
    from jaxflock.cli import main

    assert main(["analyse", "behaviour", "hold"] + argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
