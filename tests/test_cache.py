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

    monkeypatch.setattr(H, "herd_jit", fake)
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
