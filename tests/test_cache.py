"""The command line's on-disk cache: where it lives, how it is turned off, that it is written,
and that a run without a progress bar compiles no host callback (JAX would not keep it)."""
import os
import subprocess
import sys

import pytest

from jaxflock import cache

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_cache_dir_rules(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path))
    assert cache.cache_dir() == str(tmp_path)
    assert cache.cache_dir(no_cache=True) is None
    monkeypatch.setenv(cache.ENV_DIR, "")
    assert cache.cache_dir() is None  # an empty folder name turns it off
    monkeypatch.delenv(cache.ENV_DIR)
    import platformdirs

    assert cache.cache_dir() == platformdirs.user_cache_dir("jaxflock", appauthor=False)
    for off in ("1", "true", "yes"):
        monkeypatch.setenv(cache.ENV_OFF, off)
        assert cache.cache_dir() is None
    monkeypatch.setenv(cache.ENV_OFF, "0")
    assert cache.cache_dir() is not None


def _flock_run(tmp_path, *extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    env.update(PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env[cache.ENV_DIR] = str(tmp_path / "c")
    env.pop(cache.ENV_OFF, None)
    proc = subprocess.run([sys.executable, "-m", "jaxflock", *extra, "flock", "--t", "2",
                           "--json"], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_command_writes_compiled_programs_to_the_cache_and_no_cache_writes_nothing(tmp_path):
    _flock_run(tmp_path, "--no-cache")
    assert not (tmp_path / "c").exists()
    _flock_run(tmp_path)
    jit = tmp_path / "c" / "jit"
    assert jit.is_dir() and any(jit.iterdir())


def test_simulate_without_a_terminal_compiles_no_progress_callback(monkeypatch, capsys):
    import jaxflock.herding as H
    from jaxflock.cli import main

    seen = {}

    class Stop(Exception):
        pass

    def fake(key, scen, cfg):
        seen["progress"] = cfg.progress
        raise Stop

    def fake_compiled(name, fn, args, static):
        seen["progress"] = "progress=False" not in static
        raise Stop

    monkeypatch.setattr(H, "herd_jit", fake)
    monkeypatch.setattr(cache, "compiled_call", fake_compiled)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    with pytest.raises(Stop):
        main(["--debug", "simulate", "--preset", "paper-fig18", "--json"])
    assert seen == {"progress": False}


def test_progress_flag_alone_puts_a_host_callback_in_the_program():
    import jax

    from jaxflock import presets
    from jaxflock.herding import herd_jit

    scen, cfg, _ = presets.build("paper-fig18", {"stride": 0, "t_max": 5.0})
    key = jax.random.PRNGKey(0)
    text = herd_jit.lower(key, scen, cfg).as_text()
    assert "callback" not in text
    text = herd_jit.lower(key, scen, cfg.replace(progress=True)).as_text()
    assert "callback" in text


def test_start_flock_is_cached_bit_for_bit_and_keyed_on_its_inputs(monkeypatch, tmp_path):
    import numpy as np

    from jaxflock import flocks, presets

    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path))
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    fresh, _, _ = presets.build("paper-fig17", {"stride": 0})  # cache off: library use
    assert cache.active_dir() is None
    with cache.configured():
        first, _, _ = presets.build("paper-fig17", {"stride": 0})
        assert len(list((tmp_path / "flocks").iterdir())) == 2  # relaxed and placed flocks
        # another start distance is another start flock (the same relaxed one, moved)
        other, _, _ = presets.build("paper-fig17", {"stride": 0, "start_distance": 400.0})
        assert len(list((tmp_path / "flocks").iterdir())) == 3

        def no_relax(*a, **k):
            raise AssertionError("relaxed again")

        monkeypatch.setattr(flocks, "relax", no_relax)
        second, _, _ = presets.build("paper-fig17", {"stride": 0})
    for s in (first, second):
        assert np.asarray(s.x0).tobytes() == np.asarray(fresh.x0).tobytes()
    assert cache.active_dir() is None  # the block ends, the cache is off again
    shift = np.asarray(other.x0)[fresh.mask] - np.asarray(fresh.x0)[fresh.mask]
    assert np.allclose(shift, shift[0]) and abs(shift[0, 0] - 100.0) < 1e-9


def test_compile_notes_name_each_first_compile_once(capsys):
    import dataclasses

    import numpy as np

    from jaxflock.sweep import batch

    @dataclasses.dataclass(frozen=True)
    class Cfg:
        n_max: int = 8

    class Toy:
        name = "toy"

        @staticmethod
        def run(key, x, cfg):
            return {"y": 2.0 * x}

    inputs = [np.float64(i) for i in range(6)]
    with batch.compile_notes(total=1):
        out = batch.evaluate(Toy, Cfg(), inputs, list(range(6)), 0, chunk_size=4, lanes=2)
        again = batch.evaluate(Toy, Cfg(), inputs, list(range(6)), 0, chunk_size=4, lanes=2)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln]
    assert len(lines) == 1, err
    assert lines[0].startswith("compiling toy, bucket 8 (1 of 1) ... ") and lines[0].endswith(" s")
    assert np.array_equal(out["y"], 2.0 * np.arange(6)) and np.array_equal(again["y"], out["y"])
    batch.evaluate(Toy, Cfg(n_max=16), inputs, list(range(6)), 0, chunk_size=4, lanes=2)
    assert capsys.readouterr().err == ""  # outside the block: silent


def test_unusable_cache_folder_is_one_line_and_no_cache(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(cache.ENV_DIR, str(blocker))
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    with cache.configured() as folder:
        assert folder is None and cache.active_dir() is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot use the cache folder" in err[0]


def _traced_program(counter):
    import jax.numpy as jnp

    def fn(x, p):
        counter["traces"] += 1
        return {"y": jnp.sin(x) * p["k"], "none": None}
    return fn


def test_compiled_program_is_loaded_without_tracing(monkeypatch, tmp_path):
    """The second call with the same key loads the compiled program (no trace of fn) and
    gives the same numbers; a new static configuration or new shapes are a new program."""
    import numpy as np

    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path))
    counter = {"traces": 0}
    fn = _traced_program(counter)
    x, p = np.linspace(0.0, 1.0, 5), {"k": np.float64(3.0)}
    with cache.configured():
        before = dict(cache.EXPORT_STATS)
        a = cache.compiled_call("t", fn, (x, p), static="k")
        assert counter["traces"] == 1 and cache.EXPORT_STATS["miss"] == before["miss"] + 1
        assert len(list((tmp_path / "programs").iterdir())) == 1
        b = cache.compiled_call("t", fn, (x, p), static="k")
        assert counter["traces"] == 1 and cache.EXPORT_STATS["hit"] == before["hit"] + 1
        np.testing.assert_array_equal(np.asarray(a["y"]), np.asarray(b["y"]))
        assert b["none"] is None
        cache.compiled_call("t", fn, (x, p), static="k2")
        cache.compiled_call("t", fn, (x[:3], p), static="k")
        assert len(list((tmp_path / "programs").iterdir())) == 3


def test_compiled_program_is_keyed_on_the_package_source(monkeypatch, tmp_path):
    """A changed source file of the package is a new key: a stale program is never read."""
    import numpy as np

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    d0 = cache.package_digest(str(pkg))
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    cache.package_digest.cache_clear()
    d1 = cache.package_digest(str(pkg))
    assert d0 != d1
    args = (np.zeros(3), {"k": np.float64(1.0)})
    k0 = cache.program_key("t", "k", args)
    monkeypatch.setattr(cache, "package_digest", lambda root=None: "other source")
    assert cache.program_key("t", "k", args) != k0


def test_simulate_reads_its_program_back_with_the_same_numbers(tmp_path):
    """jaxflock simulate: the first run keeps the compiled herding program, the second loads it
    (no trace of the herding program), and both print the numbers of an uncached run."""
    import json
    import subprocess

    env = dict(os.environ, JAXFLOCK_CACHE_DIR=str(tmp_path / "c"))
    probe = ("import sys, json; from jaxflock import cache; cache.configure(); "
             "from jaxflock.herding import world; from jaxflock.cli import main; "
             "rc = main(sys.argv[1:]); "
             "sys.stderr.write('PROBE ' + json.dumps(dict(cache.EXPORT_STATS, "
             "traces=world.TRACE_COUNT['herd'])) + '\\n'); sys.exit(rc)")
    argv = ["simulate", "--preset", "paper-fig18", "--json", "--set", "t_max=60"]
    outs, stats = [], []
    for extra in ([], [], ["--no-cache"]):
        r = subprocess.run([sys.executable, "-c", probe, *extra, *argv], env=env,
                           capture_output=True, text=True, check=True)
        outs.append(json.loads(r.stdout))
        stats.append(json.loads(r.stderr.split("PROBE ")[-1]))
    assert outs[0] == outs[1] == outs[2]
    assert stats[0] == {"hit": 0, "miss": 1, "traces": 1}
    assert stats[1] == {"hit": 1, "miss": 0, "traces": 0}
    assert len(list((tmp_path / "c" / "programs").iterdir())) == 1
