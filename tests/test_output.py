"""What a user sees: --precision, human and JSON output, help texts, analyse summary and
jaxflock.load, figures from Python, the trajectory Parquet columns, --seeds."""
import argparse
import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
import warnings

import jax
import numpy as np
import pandas as pd
import pytest

import jaxflock
from jaxflock.cli import build_parser, main
from jaxflock.commands._shared import human_lines, seed_list, seeds_arg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cli(argv):
    """(rc, stdout, stderr) of ``jaxflock ARGV`` in-process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def _subprocess(argv, **env):
    e = dict(os.environ)
    e.pop("JAX_ENABLE_X64", None)
    e.update(env)
    return subprocess.run([sys.executable, "-m", "jaxflock", *argv], capture_output=True,
                          text=True, cwd=ROOT, timeout=600, env=e)


def _one_line_exit_2(rc, err, needle):
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err


# ---------------------------------------------------------------- precision


def test_precision_float64_is_the_x64_run_of_fig17():
    a = _subprocess(["simulate", "--preset", "paper-fig17", "--precision", "float64", "--json"])
    b = _subprocess(["simulate", "--preset", "paper-fig17", "--json"], JAX_ENABLE_X64="1")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ra, rb = json.loads(a.stdout), json.loads(b.stdout)
    assert ra == rb
    # the float64 number of the README's table (float32 gives 263.1 m)
    assert ra["herding_distance_m"] == pytest.approx(259.84, abs=0.05)
    assert ra["success"] is True


def test_human_output_rounds_to_4_significant_digits(capsys):
    rc, out, _ = _cli(["simulate", "--preset", "paper-fig17", "--precision", "float64"])
    assert rc == 0
    rc, js, _ = _cli(["simulate", "--preset", "paper-fig17", "--precision", "float64", "--json"])
    full = json.loads(js)
    assert "herding_distance_m" in out and "259.8" in out
    for tok in re.findall(r"-?\d[\d.]*(?:e[-+]?\d+)?", out):
        if "." in tok or "e" in tok:  # floats; integers are counts (steps, seeds)
            mant = tok.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
            assert len(mant) <= 4, tok
    assert "None" not in out and "nan" not in out
    # a field that does not apply (one pursuer: no separation between pursuers) is hidden
    assert full["min_pursuer_separation_m"] is None
    assert "min_pursuer_separation_m" not in out
    assert full["herding_distance_m"] != round(full["herding_distance_m"], 1)  # JSON: full


def test_precision_option_restores_the_callers_setting():
    before = bool(jax.config.read("jax_enable_x64"))
    rc, out, err = _cli(["theory", "--preset", "paper", "--precision", "float32", "--json"])
    assert rc == 0, err
    assert bool(jax.config.read("jax_enable_x64")) == before


def test_precision_refuses_other_values():
    rc, _, err = _cli(["simulate", "--preset", "paper-fig17", "--precision", "float16"])
    _one_line_exit_2(rc, err, "--precision")


def test_human_lines():
    lines = human_lines(dict(a=499.9999694824219, b=None, c=[133.7718028572151, 160.4257],
                             ratio_ci=[1.23456, 2.34567], ok=True, n=16,
                             files=["out/a/trajectory.parquet", "out/a/fig.png"],
                             table=dict(x=1.0e-7, y="s")))
    text = "\n".join(lines)
    assert "a         500" in text or re.search(r"^a\s+500$", text, re.M)
    assert "b " not in text and "None" not in text
    assert re.search(r"^c\s+133\.8, 160\.4$", text, re.M)
    assert re.search(r"^ratio_ci\s+\[1\.235, 2\.346\]$", text, re.M)
    assert re.search(r"^ok\s+true$", text, re.M) and re.search(r"^n\s+16$", text, re.M)
    assert re.search(r"^files\s+out/a/trajectory\.parquet\n\s+out/a/fig\.png$", text, re.M)
    assert re.search(r"^table\n  x  1e-07\n  y  s$", text, re.M)


# ---------------------------------------------------------------- help and names


def _walk(parser, name="jaxflock"):
    yield name, parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                yield from _walk(p, f"{name} {sub}")


def test_every_option_has_help_and_defaults_are_shown():
    missing = []
    for name, p in _walk(build_parser()):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                continue
            if not a.help or a.help == argparse.SUPPRESS:
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, missing
    rc, out, _ = _cli(["dpmin", "--help"])
    out = "".join(out.split())  # help is wrapped to the terminal's width
    assert rc == 0 and "(default:25.0)" in out and "(default:paper-fig17)" in out


def test_did_you_mean_for_a_misspelt_command():
    rc, _, err = _cli(["simulat", "--preset", "paper-fig17"])
    _one_line_exit_2(rc, err, "did you mean 'simulate'?")
    rc, _, err = _cli(["analyse", "sumary", "x"])
    _one_line_exit_2(rc, err, "did you mean 'summary'?")


def test_library_warnings_stay_off_stderr_unless_debug():
    from jaxflock.cli import _quiet

    for debug, shown in ((False, 0), (True, 1)):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            with _quiet(debug):
                warnings.warn("a library's warning", UserWarning)
        assert len(seen) == shown


def test_flock_takes_the_herding_preset_names():
    rc, a, err = _cli(["flock", "--preset", "paper-fig17", "--t", "5", "--json"])
    assert rc == 0, err
    rc, b, _ = _cli(["flock", "--preset", "dense16", "--t", "5", "--json"])
    assert json.loads(a) == json.loads(b)  # dense16 is the Fig. 17 flock
    rc, c, _ = _cli(["flock", "--preset", "paper-fig18", "--t", "5", "--json"])
    res = json.loads(c)
    assert rc == 0 and res["n"] == 5 and res["initial_radius_m"] > 15  # 5 birds, 8 m apart


def test_seeds_is_a_count_or_a_list():
    assert seeds_arg("8") == 8 and seed_list(8) == list(range(8))
    assert seed_list(seeds_arg("3"), 1000) == [1000, 1001, 1002]
    assert seeds_arg("3,7,11") == [3, 7, 11] and seed_list([3, 7, 11], 1000) == [3, 7, 11]
    assert seeds_arg("5,") == [5]
    for bad in ("0", "-2", "a", "3,3", "1.5"):
        with pytest.raises(argparse.ArgumentTypeError):
            seeds_arg(bad)
    from jaxflock.sweep.spec import SpecError, parse_spec

    base = {"sweep": {"kind": "flock", "buckets": [4], "chunk_size": 2, "lanes": 2},
            "config": {"t": 1.0}, "grid": {"n": [3]}}
    assert parse_spec(dict(base, sweep=dict(base["sweep"], seeds=3))).seeds == (0, 1, 2)
    assert parse_spec(dict(base, sweep=dict(base["sweep"], seeds=[3, 7]))).seeds == (3, 7)
    with pytest.raises(SpecError):
        parse_spec(dict(base, sweep=dict(base["sweep"], seeds=0)))


# ---------------------------------------------------------------- analyse summary, load

TINY = """
[sweep]
name = "tiny"
kind = "herding"
mode = "simulate"
seed = 0
seeds = 2
buckets = [4]
chunk_size = 4
lanes = 4

[base]
preset = "paper-fig17"
n = 3

[grid]
start_distance = [150.0, 300.0]
"""


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    (d / "tiny.toml").write_text(TINY)
    rc, _, err = _cli(["sweep", d / "tiny.toml", "--out", d / "out", "--no-progress", "--json"])
    assert rc == 0, err
    return d / "out"


def test_load_returns_the_sweeps_dataframe(tiny_sweep):
    df = jaxflock.load(tiny_sweep)
    assert isinstance(df, pd.DataFrame) and len(df) == 4
    assert {"scenario_id", "seed", "n", "start_distance", "success",
            "herding_distance_m"} <= set(df.columns)
    assert sorted(df["start_distance"].unique()) == [150.0, 300.0]
    assert (df["preset"] == "paper-fig17").all()  # a fixed setting of the spec as a column
    assert df.attrs["swept"] == ["start_distance"] and df.attrs["mode"] == "simulate"
    same = jaxflock.load(tiny_sweep / "results.parquet")
    assert same[list(same.columns)].equals(df[list(same.columns)])


def test_analyse_summary(tiny_sweep, tmp_path):
    rc, out, err = _cli(["analyse", "summary", tiny_sweep, "--json"])
    assert rc == 0, err
    res = json.loads(out)
    assert res["by"] == ["start_distance"] and res["metrics"] == ["herding_distance_m"]
    assert [g["runs"] for g in res["groups"]] == [2, 2]
    for g in res["groups"]:
        lo, hi = g["success_ci"]
        assert lo <= g["success_rate"] <= hi
        if g["herding_distance_m_runs"] > 1:
            lo, hi = g["herding_distance_m_ci"]
            assert lo <= g["herding_distance_m_median"] <= hi
    rc, out, err = _cli(["analyse", "summary", tiny_sweep, "--by", "", "--metric",
                         "herding_distance_m,sim_time_s", "--out", tmp_path / "s"])
    assert rc == 0, err
    assert out.startswith("| runs | successes | success_rate | success_ci |")
    for f in ("summary.md", "summary.csv", "summary.json", "summary.png"):
        assert (tmp_path / "s" / f).stat().st_size > 0
    csv = pd.read_csv(tmp_path / "s" / "summary.csv")
    assert csv["runs"].tolist() == [4] and "success_lo" in csv.columns
    rc, out, _ = _cli(["analyse", "summary", tiny_sweep, "--format", "csv", "--by", "seed"])
    assert rc == 0 and out.splitlines()[0].startswith("seed,runs,successes")


@pytest.mark.parametrize("argv, needle", [
    (["--by", "nope"], "no column 'nope'"),
    (["--by", "start_distanc"], "did you mean 'start_distance'"),
    (["--metric", "success"], "not numeric"),
    (["--metric", "preset"], "not numeric"),
    (["--by", "n", "--metric", "n"], "both grouped by and summarised"),
    (["--level", "1.5"], "--level"),
    (["--bootstrap", "-1"], "--bootstrap"),
])
def test_analyse_summary_refuses_a_column_it_cannot_use(tiny_sweep, argv, needle):
    rc, out, err = _cli(["analyse", "summary", tiny_sweep, *argv])
    _one_line_exit_2(rc, err, needle)


def test_wilson_interval():
    from jaxflock.analysis.summary import wilson_ci

    assert wilson_ci(0, 2) == pytest.approx([0.0, 0.6576], abs=1e-4)
    assert wilson_ci(5, 10) == pytest.approx([0.2366, 0.7634], abs=1e-4)
    assert wilson_ci(0, 0) is None


def test_region_and_law_on_any_columns(tiny_sweep, tmp_path):
    # a seed of 0 cannot enter the log-log fit: no fit, a note, no LinAlgError
    rc, out, err = _cli(["analyse", "region", tiny_sweep, "--x", "start_distance", "--y", "seed"])
    assert rc == 0, err
    assert "no log-log fit" in err
    for argv, needle in ((["--x", "n", "--y", "preset"], "preset"),
                         (["--x", "n", "--y", "success"], "not a numeric column"),
                         (["--x", "n", "--y", "n"], "same column")):
        rc, _, err = _cli(["analyse", "region", tiny_sweep, *argv])
        _one_line_exit_2(rc, err, needle)
    # law on a column other than D_p,min: labelled after it, and it runs to the end
    rng = np.random.default_rng(0)
    n = np.repeat([2, 4, 8, 16, 32], 3)
    d = 150 + 5 * n + rng.normal(0, 3, n.size)
    d[[1, 7]] = np.nan  # failed runs have no herding distance: left out, with a note
    table = pd.DataFrame(dict(n=n, herding_distance_m=d))
    path = tmp_path / "t.csv"
    table.to_csv(path, index=False)
    rc, out, err = _cli(["analyse", "law", path, "--y", "herding_distance_m", "--bootstrap", "20",
                         "--out", tmp_path / "law"])
    assert rc == 0, err
    assert "2 rows with no herding_distance_m" in err and "paper: c0 = 150 m" not in out
    assert (tmp_path / "law" / "law_herding_distance_m.png").stat().st_size > 0
    from jaxflock.analysis import law

    ok = np.isfinite(d)
    fits = {"hinge": law.fit_law(n[ok].astype(float), d[ok])}
    fig = law.plot_law(n[ok], d[ok], fits, x="n", y="herding_distance_m")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "herding distance (m)" and "D_p,min" not in ax.get_title()
    assert not any("paper" in t.get_text() for t in ax.get_legend().get_texts())
    rc, _, err = _cli(["analyse", "law", path, "--y", "nope"])
    _one_line_exit_2(rc, err, "nope")


# ---------------------------------------------------------------- figures, Parquet


@pytest.fixture(scope="module")
def fig18_run():
    from jaxflock import presets
    from jaxflock.herding import herd_jit

    scen, cfg, info = presets.build("paper-fig18", dict(start_distance=220.0, t_max=240.0))
    summary, traj = herd_jit(jax.random.PRNGKey(0), scen, cfg)
    return scen, summary, traj


def test_figures_from_python(fig18_run, tmp_path, monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from jaxflock import plot

    def no_switch(*a, **k):
        raise AssertionError("a plotting function changed the matplotlib backend")

    monkeypatch.setattr(matplotlib, "use", no_switch)
    scen, summary, traj = fig18_run
    fig = plot.herding_figure(traj, scen, summary=summary)
    assert isinstance(fig, Figure) and "herding distance" in fig.axes[0].get_title()
    fig2, ax = plt.subplots()
    assert plot.herding_figure(traj, scen, summary=summary, ax=ax) is fig2
    path = tmp_path / "f.png"
    assert isinstance(plot.herding_figure(traj, scen, path, summary=summary), Figure)
    assert path.stat().st_size > 1000
    plt.close("all")
    gif = plot.herding_animation(traj, scen, tmp_path / "a.gif", summary=summary, frames=6)
    from PIL import Image

    assert Image.open(gif).n_frames == 6
    anim = plot.herding_animation(traj, scen, summary=summary, frames=6)
    ax = anim._fig.axes[0]
    assert {"PZ", "x_div locus", "CG track", "birds", "pursuer"} <= {
        t.get_text() for t in ax.get_legend().get_texts()}
    assert ax.get_title()
    track = next(ln for ln in ax.get_lines() if ln.get_label() == "CG track")
    anim._func(0)
    assert len(track.get_xdata()) == 1  # the CG track only up to the frame shown
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 <= -20 and x1 >= 20 and y0 <= -20 and y1 >= 20  # the PZ is in view
    anim._draw_was_started = True  # drawn by hand above: no "deleted without rendering"
    plt.close("all")
    from jaxflock.integrate import Trajectory

    t = np.arange(3.0)
    x = np.zeros((3, 2, 3))
    x[:, 1, 1] = 5.0
    fig = plot.flock_figure(Trajectory(t=t, x=x, v=x, x_p=x[:, 0]))
    assert isinstance(fig, Figure)
    plt.close("all")


def test_tracks_read_north_east_up_and_x_y_z():
    from jaxflock.identify.tracks import birds_from_frame, point_from_frame

    t = np.repeat(np.arange(8.0), 2)
    ids = np.tile([0, 1], 8)
    north, east, up = t * 1.0, ids * 5.0, np.zeros_like(t)
    new = pd.DataFrame(dict(t=t, id=ids, north=north, east=east, up=up))
    old = pd.DataFrame(dict(t=t, id=ids, x=north, y=east, z=up))
    a, b = birds_from_frame(new), birds_from_frame(old)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.x[3, 1, 1] == 5.0 and a.x[3, 0, 0] == 3.0
    p = point_from_frame(pd.DataFrame(dict(t=np.arange(8.0), north=np.arange(8.0),
                                           east=np.zeros(8), up=np.zeros(8))))
    assert p.x[5, 0] == 5.0
