"""``jaxflock policy train SPEC.toml --out DIR``: evolution-strategy training of a ``param``,
``mlp`` or ``mwaypoint`` policy (``learned.TRAINABLE``: m-waypoint's theta is 6 log-multipliers
on its calibrated floats, policies/mwaypoint.py) on the batch simulator, checkpointed every generation, resumable after a kill.

One generation: the ES draws a population of P thetas (``es.ask``); the scenarios of the
generation (``per_generation`` of them, drawn from the training distribution with
``numpy.random.default_rng([seed, g, 1])``: a flock base -- preset, n, flock seed -- a start
distance and a lateral offset) are rolled out for every member and for the current mean, all in
one compiled program (vmap over population x scenarios; the same herding key per scenario for
every member: common random numbers); fitness = mean over scenarios of
strict success (the world's ``success`` and the pursuer never inside the PZ) +
``progress_weight`` * lateral progress (1 - final lateral distance to the x_div line /
initial, clipped to [0, 1], at the end of the run, which stops when a bird enters the PZ; 0 if the
flock fragmented or the pursuer entered the PZ) -- the shaping where success is rare. The ES takes one step (``es.tell``); the checkpoint ``DIR/ckpt.npz`` (ES
state, best mean so far, the history) is written atomically; ``DIR/policy.json`` holds the best
mean theta so far (by its own fitness on that generation's scenarios), or with ``es.select =
"final"`` the ES mean after the latest generation (``best_fitness`` is still the best mean's).

Resume: a rerun with the same spec loads the checkpoint and continues at the next generation.
Every generation is a pure function of (ES state, g), so the result equals the uninterrupted
run's bit for bit (tests/test_optimise.py kills a run with SIGKILL and compares). A run holds
DIR's lock (``DIR/.lock``, as the sweep's ``--out``): a second train on DIR exits 2 naming the
holder; the OS lets go of it when the holder ends, killed or not.

Spec (TOML)::

    [policy]   name = "param" | "mlp" | "mwaypoint"; init_seed = 0
    [es]       population = 16; generations = 20; sigma = 0.3; lr = 0.1; seed = 0;
               ties = "index" | "average" (es.centered_ranks: "average" gives a generation
               whose members tie, e.g. all succeed, no step; "index", the default, is the rule
               the shipped param-fig17 was trained with); select = "best" | "final"
               (policy.json: "best", the default, the ES mean with the highest fitness on its
               own generation's scenarios -- which differ every generation, so this favours
               the generation whose scenarios were easy; "final": the ES mean after the last
               generation so far)
    [scenarios] preset = "paper-fig17"; n = [8, 16]; flock_seeds = [100, 101];
               per_generation = 8; start_distance = [80.0, 180.0]; lateral_offset = [-20.0, 20.0];
               t_max = 60.0
    [fitness]  progress_weight = 0.3
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from jaxflock.errors import ParameterError
from jaxflock.fsio import atomic_write_bytes, atomic_write_text, write_json
from jaxflock.optimise import es
from jaxflock.herding.policies.store import POLICY_FILE

__all__ = ["load_spec", "train", "DEFAULTS", "TRACE_COUNT"]

#: times the training program was traced (tests: a run compiles once, not per generation)
TRACE_COUNT = {"train": 0}

DEFAULTS = {
    "policy": {"name": "param", "init_seed": 0},
    "es": {"population": 16, "generations": 20, "sigma": 0.3, "lr": 0.1, "seed": 0,
           "ties": "index", "select": "best"},
    "scenarios": {"preset": "paper-fig17", "n": [16], "flock_seeds": [100, 101],
                  "per_generation": 8, "start_distance": [80.0, 180.0],
                  "lateral_offset": [-20.0, 20.0], "t_max": 60.0},
    "fitness": {"progress_weight": 0.3},
}

#: keys a spec may add (merged into the spec only when given, so the specs and checkpoints
#: written before they existed keep their hash): the ES method and a training distribution
#: wider than one flock generator and eq. (5)
OPTIONAL = {
    "es": {"method": "openai"},
    "scenarios": {"generators": ["hex"], "responses": ["paper"], "obs_sigma": [0.0, 0.0],
                  "belief_spread": 0.0, "random_heading": False},
}
#: generator -> (shape, graph) of the training flocks (the protocols' generators)
_GENERATORS = {"hex": ("dense", "undirected"), "sparse": ("dense", "sknn:3"),
               "line": ("linear", "undirected")}


def load_spec(path) -> dict:
    """The spec file merged over DEFAULTS, checked (ParameterError on a bad key or value)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    from jaxflock.validate import read_text

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(2, "no such file", str(path))
    text = read_text(p, "training spec")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"cannot parse spec {path}: {exc}") from None
    try:
        return check_spec(data)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc.args[0]}") from None


def _int_list(key, v, lo):
    from jaxflock.validate import check_int

    if not (isinstance(v, list) and v):
        raise ParameterError(f"{key} must be a non-empty list of integers >= {lo}, got {v!r}")
    return [check_int(key, i, lo) for i in v]


def _range(key, v):
    from jaxflock.validate import check_number

    if not (isinstance(v, list) and len(v) == 2):
        raise ParameterError(f"{key} must be [lo, hi], got {v!r}")
    lo, hi = (check_number(key, x) for x in v)
    if not lo <= hi:
        raise ParameterError(f"{key} must be [lo, hi] with lo <= hi, got {v!r}")
    return lo, hi


def check_spec(data: dict) -> dict:
    """``data`` (a parsed spec) merged over DEFAULTS; every value checked: finite numbers,
    integers where counts are due, the counts under their caps (``validate.CAPS``), the
    scenarios' steps, memory and time step under the limits in force."""
    from jaxflock import validate
    from jaxflock.validate import check_int, check_number

    spec = {k: dict(v) for k, v in DEFAULTS.items()}
    for table, vals in data.items():
        if table not in DEFAULTS or not isinstance(vals, dict):
            raise ParameterError(f"unknown spec table [{table}] (known: {', '.join(DEFAULTS)})")
        for k, v in vals.items():
            if k not in DEFAULTS[table] and k not in OPTIONAL.get(table, {}):
                known = list(DEFAULTS[table]) + list(OPTIONAL.get(table, {}))
                raise ParameterError(f"unknown key {table}.{k} (known: {', '.join(known)})")
            spec[table][k] = v
    from jaxflock.herding.policies.learned import TRAINABLE, param_dim
    from jaxflock import presets

    if not isinstance(spec["policy"]["name"], str):
        raise ParameterError(f"policy.name must be one of {', '.join(TRAINABLE)}, got "
                             f"{spec['policy']['name']!r}")
    param_dim(spec["policy"]["name"])
    check_int("policy.init_seed", spec["policy"]["init_seed"], 0)
    if not isinstance(spec["scenarios"]["preset"], str):
        raise ParameterError(f"scenarios.preset must be a name, got "
                             f"{spec['scenarios']['preset']!r}")
    presets.get(spec["scenarios"]["preset"])
    e = spec["es"]
    method = e.get("method", "openai")
    if method not in ("openai", "cma"):
        raise ParameterError(f"es.method must be 'openai' or 'cma', got {method!r}")
    if not (isinstance(e["population"], int) and not isinstance(e["population"], bool)
            and e["population"] >= 2 and (e["population"] % 2 == 0 or method == "cma")):
        raise ParameterError(f"es.population must be an even integer >= 2 (any integer >= 2 "
                             f"with es.method = 'cma'), got {e['population']!r}")
    check_int("es.generations", e["generations"], 1)
    check_int("es.seed", e["seed"], 0)
    if e["seed"] >= 2**31:
        raise ParameterError(f"es.seed must be in [0, 2^31), got {e['seed']}")
    if e["select"] not in ("best", "final"):
        raise ParameterError(f"es.select must be 'best' or 'final', got {e['select']!r}")
    if e["ties"] not in ("index", "average"):
        raise ParameterError(f"es.ties must be 'index' or 'average', got {e['ties']!r}")
    for k in ("sigma", "lr"):
        check_number(f"es.{k}", e[k], lo=0, lo_open=True)
    s = spec["scenarios"]
    _int_list("scenarios.n", s["n"], 2)
    _int_list("scenarios.flock_seeds", s["flock_seeds"], 0)
    if max(s["flock_seeds"]) >= 2**31:
        raise ParameterError("scenarios.flock_seeds must be in [0, 2^31)")
    from jaxflock.optimise.protocol import SEED_BASE, SEED_SPAN

    held = [f for f in s["flock_seeds"] if SEED_BASE <= int(f) < SEED_BASE + SEED_SPAN]
    if held:
        raise ParameterError(f"scenarios.flock_seeds {held[0]} lies in [{SEED_BASE}, "
                             f"{SEED_BASE + SEED_SPAN}), the evaluation protocols' flocks: a "
                             "policy never trains on the flocks it is judged on")
    lo, _ = _range("scenarios.start_distance", s["start_distance"])
    if lo <= 0:
        raise ParameterError("scenarios.start_distance must be > 0 m")
    _range("scenarios.lateral_offset", s["lateral_offset"])
    check_int("scenarios.per_generation", s["per_generation"], 1)
    _check_distribution(s)
    t_max = check_number("scenarios.t_max", s["t_max"], lo=0, lo_open=True)
    check_number("fitness.progress_weight", spec["fitness"]["progress_weight"], lo=0)
    # sizes, before anything is compiled: counts, steps, memory, the time step
    validate.check_cap("population", e["population"], "es.population")
    validate.check_cap("generations", e["generations"], "es.generations")
    validate.check_cap("scenarios_per_generation", s["per_generation"],
                       "scenarios.per_generation")
    base = presets.get(s["preset"])
    dt = float(base.get("dt", 0.05))
    n_max = max(s["n"])
    validate.check_run("training spec", steps=t_max / dt, bytes_=validate.estimate_run_bytes(
        n_max, lanes=(int(e["population"]) + 1) * int(s["per_generation"]),
        scenarios=len(s["n"]) * len(s["flock_seeds"])))
    from jaxflock.params import FlockParams

    flock = FlockParams.paper(**{k: base[k] for k in ("k_s", "k_a", "k_g", "k_p", "R_safe",
                                                      "R_com", "R_fear", "R_agg") if k in base})
    for n in sorted(set(s["n"])):
        validate.check_step(f"training spec, n = {n}", dt, n=n, k_s=float(flock.k_s),
                            k_a=float(flock.k_a), k_g=float(flock.k_g),
                            R_safe=float(flock.R_safe), R_com=float(flock.R_com),
                            k_p=float(flock.k_p), R_min=float(base.get("R_min", flock.R_agg)))
    return spec


def _opt(s: dict, k: str):
    return s.get(k, OPTIONAL["scenarios"][k])


def _check_distribution(s: dict) -> None:
    """The optional training-distribution keys of [scenarios]."""
    from jaxflock.response import KINDS
    from jaxflock.validate import check_number

    for key, known in (("generators", _GENERATORS), ("responses", KINDS)):
        v = _opt(s, key)
        if not (isinstance(v, list) and v and all(isinstance(x, str) and x in known for x in v)
                and len(set(v)) == len(v)):
            raise ParameterError(f"scenarios.{key} must be a list of distinct names from "
                                 f"{', '.join(known)}, got {v!r}")
    lo, hi = _range("scenarios.obs_sigma", _opt(s, "obs_sigma"))
    if lo < 0:
        raise ParameterError("scenarios.obs_sigma must be >= 0 m")
    check_number("scenarios.belief_spread", _opt(s, "belief_spread"), lo=0)
    if not isinstance(_opt(s, "random_heading"), bool):
        raise ParameterError("scenarios.random_heading must be true or false")
    programs = len({_GENERATORS[g][1] for g in _opt(s, "generators")}) * len(_opt(s, "responses"))
    if int(s["per_generation"]) % programs:
        raise ParameterError(f"scenarios.per_generation ({s['per_generation']}) must be a "
                             f"multiple of the {programs} (neighbour graph x response) programs")


def spec_hash(spec: dict) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


_COMPILED: dict = {}


def _compiled(cfg):
    """One jit program per HerdConfig: vmap over the population of vmap over scenarios."""
    if cfg not in _COMPILED:
        import jax

        from jaxflock.herding import world

        def one(key, scenario, theta):
            summ, _ = world.herd(key, scenario, cfg, _with_theta(scenario.policy_params, theta))
            return summ

        inner = jax.vmap(one, in_axes=(0, 0, None))
        outer = jax.vmap(inner, in_axes=(None, None, 0))

        def program(keys, scenarios, thetas):
            TRACE_COUNT["train"] += 1
            return outer(keys, scenarios, thetas)

        _COMPILED[cfg] = jax.jit(program)
    return _COMPILED[cfg]


def _with_theta(params, theta):
    """The scenario's policy parameters with ``theta`` in place of its own (param / mlp: the
    dict {"theta": ...}; m-waypoint: MWaypointParams.theta)."""
    if isinstance(params, dict) or params == ():
        return dict(params or {}, theta=theta)
    return params.replace(theta=theta)


class _Problem:
    """The compiled fitness of a population on a generation's scenarios: one program per
    (neighbour graph, response) of the training distribution (one for the plain specs)."""

    def __init__(self, spec: dict):
        from jaxflock.sweep.registry import KINDS

        kind = KINDS["herding"]
        s = spec["scenarios"]
        self.name = spec["policy"]["name"]
        self.n_max = max(s["n"])
        self.weight = float(spec["fitness"]["progress_weight"])
        # a spec without the distribution keys runs the one program it always ran
        self.wide = any(k in s for k in OPTIONAL["scenarios"])
        gens, resps = _opt(s, "generators"), _opt(s, "responses")
        self.programs = []
        for graph in dict.fromkeys(_GENERATORS[g][1] for g in gens):
            for resp in resps:
                conf = {"policy": self.name, "t_max": float(s["t_max"])}
                if self.wide:
                    conf.update(graph=graph, response=resp)
                cfg = kind.make_config(conf, self.n_max)
                bases = []
                for gi, g in enumerate(gens):
                    if _GENERATORS[g][1] != graph:
                        continue
                    for n in s["n"]:
                        for fs in s["flock_seeds"]:
                            row = {"preset": s["preset"], "n": int(n), "seed": int(fs),
                                   "policy": self.name}
                            if self.wide:
                                row.update(self._wide_row(s, g, gi, int(n), int(fs)))
                            row = kind.resolve_row(row)
                            bases.append(kind.build(dict(row, start_distance=100.0), cfg))
                self.programs.append((cfg, _compiled(cfg), bases))
        self.R_div = kind.R_div(row)

    @staticmethod
    def _wide_row(s: dict, g: str, gi: int, n: int, fs: int) -> dict:
        """The keys of a flock base of the wide distribution: its generator's shape, a heading
        (random_heading) and a line angle drawn from the flock seed, a tracker and a belief
        (both set, so every base has the same structure; each scenario draws its values)."""
        from jaxflock import presets

        rng = np.random.default_rng([fs, n, gi, 11])
        h = math.radians(float(rng.uniform(0.0, 360.0))) if _opt(s, "random_heading") else 0.0
        base = presets.get(s["preset"])
        row = {"shape": _GENERATORS[g][0], "v_d": [math.cos(h), math.sin(h), 0.0],
               "obs.sigma": 0.0,
               "belief.k_p": float(base.get("k_p", 10.0)),
               "belief.R_fear": float(base.get("R_fear", 10.0))}
        if g == "line":
            row["linear_angle_deg"] = float(rng.uniform(0.0, 180.0))
        return row

    def scenarios(self, seed: int, gen: int, count: int, s: dict):
        """The generation's scenarios: per program, (keys, stacked scenarios, initial lateral
        distances)."""
        import jax
        import jax.numpy as jnp

        out = []
        per = count // len(self.programs)
        for pi, (_, _, bases) in enumerate(self.programs):
            rng = np.random.default_rng([int(seed), int(gen), 1] + ([pi] if self.wide else []))
            idx = rng.integers(0, len(bases), per)
            d = rng.uniform(*map(float, s["start_distance"]), per)
            lat = rng.uniform(*map(float, s["lateral_offset"]), per)
            if self.wide:
                sig = rng.uniform(*map(float, _opt(s, "obs_sigma")), per)
                mult = np.exp(float(_opt(s, "belief_spread")) * rng.standard_normal((per, 2)))
            scs, lat0 = [], []
            for j, (i, di, li) in enumerate(zip(idx, d, lat)):
                sc = bases[int(i)]
                if self.wide:
                    sc = sc.replace(obs=sc.obs.replace(sigma=sig[j]),
                                    belief=sc.belief.replace(k_p=sc.belief.k_p * mult[j, 0],
                                                             R_fear=sc.belief.R_fear * mult[j, 1]))
                v_d = np.asarray(sc.flock.v_d, dtype=np.float64)
                vh = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
                vp = np.cross([0.0, 0.0, 1.0], vh)
                shift = (100.0 - di) * vh + li * vp
                mask = np.asarray(sc.mask, bool)
                x0 = np.where(mask[:, None], sc.x0 + shift[None, :], 0.0)
                scs.append(sc.replace(x0=x0, x_p0=sc.x_p0 + shift))
                cg = x0[mask].mean(axis=0)
                side = 1.0 if np.dot(cg, vp) >= 0 else -1.0
                lat0.append(side * (side * self.R_div - np.dot(cg, vp)))
            batch = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]),
                                           *scs)
            keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(int(seed)), i))(
                jnp.asarray(gen * 100003 + pi * per + np.arange(per), jnp.uint32))
            out.append((keys, batch, np.asarray(lat0)))
        return out

    def fitness(self, draws, thetas):
        """(P,) fitness, (P,) success rate of each theta on the generation's scenarios (the
        programs' scenarios weigh alike: each holds the same count)."""
        import jax.numpy as jnp

        fs, ss = [], []
        for (_, run, _), (keys, batch, lat0) in zip(self.programs, draws):
            summ = run(keys, batch, jnp.asarray(thetas))
            # strict success: the world's (Section II-C) and the pursuer never inside the PZ
            succ = np.asarray(summ["success"], bool) & ~np.asarray(summ["pursuer_entered_pz"],
                                                                   bool)
            final = np.asarray(summ["final_lateral_m"], np.float64)
            prog = np.clip(1.0 - final / np.maximum(lat0[None, :], 1e-6), 0.0, 1.0)
            prog = np.where(np.asarray(summ["fragmented"], bool)
                            | np.asarray(summ["pursuer_entered_pz"], bool), 0.0, prog)
            fs.append(succ.mean(axis=1) + self.weight * np.where(succ, 1.0, prog).mean(axis=1))
            ss.append(succ.mean(axis=1))
        return np.mean(fs, axis=0), np.mean(ss, axis=0)


def _x64() -> bool:
    import jax

    return bool(jax.config.read("jax_enable_x64"))


def _save_ckpt(out: Path, state: es.ESState, gen: int, best_theta, best_f, hist, h,
               told=None):
    buf = io.BytesIO()
    extra = {} if told is None else {"cma_told": np.asarray(told, np.float64)}
    np.savez(buf, mean=state.mean, m=state.m, v=state.v, step=np.int64(state.step),
             gen=np.int64(gen), best_theta=best_theta, best_f=np.float64(best_f),
             hist=np.asarray(hist, np.float64).reshape(-1, 6), spec_hash=np.asarray(h),
             x64=np.bool_(_x64()), **extra)
    atomic_write_bytes(out / "ckpt.npz", buf.getvalue())


def _load_ckpt(out: Path, h: str):
    """The checkpoint of ``out`` (None if there is none); ParameterError naming the file if it
    is damaged, of another spec or of another precision."""
    f = out / "ckpt.npz"
    if not f.exists():
        return None
    try:
        with np.load(f, allow_pickle=False) as z:
            got = {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 - any unreadable checkpoint is damaged (below)
        got = {}
    if "spec_hash" in got and str(got["spec_hash"]) != h:  # another spec's, whole or not
        raise ParameterError(f"{out} holds a checkpoint of a different spec; use another --out")
    try:
        if not got:
            with np.load(f, allow_pickle=False) as z:
                got = {k: z[k] for k in z.files}
        state = es.ESState(got["mean"], got["m"], got["v"], int(got["step"]))
        loaded = (state, int(got["gen"]), got["best_theta"], float(got["best_f"]),
                  [list(r) for r in got["hist"]],
                  [np.asarray(r) for r in got["cma_told"]] if "cma_told" in got else [])
        ck_hash = str(got["spec_hash"])
        ck_x64 = bool(got["x64"]) if "x64" in got else None
    except ParameterError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unreadable checkpoint is damaged
        why = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise ParameterError(f"checkpoint {f} is damaged ({why}); move it aside to start "
                             "again, or use another --out") from None
    if ck_hash != h:
        raise ParameterError(f"{out} holds a checkpoint of a different spec; use another --out")
    if ck_x64 is not None and ck_x64 != _x64():
        raise ParameterError(
            f"checkpoint {f} was written in {'float64' if ck_x64 else 'float32'}, this run is "
            f"{'float64' if _x64() else 'float32'}; resume with the same precision or use "
            "another --out")
    return loaded


def check_folder(spec: dict, out) -> None:
    """What ``out`` may hold before a training starts or resumes there (nothing is written):
    a checkpoint of this spec and precision, or no trained policy at all. A finished policy
    without a checkpoint, or a folder trained from another spec, is refused."""
    from jaxflock.validate import check_out_dir

    out = Path(check_out_dir(out))
    if not out.is_dir():
        return
    if (out / "manifest.json").exists() or (out / "parts").is_dir():
        raise ParameterError(f"{out} holds a sweep's results (manifest.json, parts/); use "
                             "another --out")
    if _load_ckpt(out, spec_hash(spec)) is not None:
        return
    if (out / POLICY_FILE).exists():
        raise ParameterError(f"{out} holds a trained policy ({POLICY_FILE}) and no checkpoint "
                             "to resume; training there would overwrite it: use another --out")
    sj = out / "spec.json"
    if sj.exists():
        try:
            old = json.loads(sj.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            old = None
        if old != json.loads(json.dumps(spec)):
            raise ParameterError(f"{out} was started from another spec ({sj} differs); use "
                                 "another --out")


def _write_policy(out: Path, spec, theta, best_f, gen, hist):
    rec = dict(policy=spec["policy"]["name"], theta=[float(t) for t in theta],
               best_fitness=float(best_f), generations=int(gen), select=spec["es"]["select"],
               spec=spec)
    write_json(out / POLICY_FILE, rec, indent=1)  # strict JSON: never a bare NaN
    lines = ["generation,best_member_fitness,mean_member_fitness,mean_theta_fitness,"
             "mean_theta_success,wall_s"]
    lines += [",".join(f"{v:.6g}" if j else str(int(v)) for j, v in enumerate(r)) for r in hist]
    atomic_write_text(out / "log.csv", "\n".join(lines) + "\n")


def _figure(out: Path, hist):
    import matplotlib.pyplot as plt

    h = np.asarray(hist)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(h[:, 0], h[:, 1], label="best member")
    ax.plot(h[:, 0], h[:, 2], label="population mean")
    ax.plot(h[:, 0], h[:, 3], label="ES mean theta")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness")
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(out / "fitness.png", buf.getvalue())


def train(spec: dict, out, progress: bool = True, stop_after: int | None = None) -> dict:
    """Run (or resume) the training of ``spec`` into folder ``out``, holding its lock
    (``sweep.store.lock_folder``: a second train on ``out`` raises FolderLocked naming the
    holder, before anything is read or written). ``stop_after``: return after that many
    generations of this call (tests). Returns the --json result."""
    from jaxflock.sweep.store import lock_folder

    check_folder(spec, out)  # before the folder is created or touched
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(str(out))
    try:
        check_folder(spec, out)  # again, now that this run holds the folder
        return _train(spec, out, progress, stop_after)
    finally:
        lock.close()


def _train(spec: dict, out: Path, progress: bool, stop_after: int | None) -> dict:
    from jaxflock.herding.policies.learned import init_theta

    h = spec_hash(spec)
    e, s = spec["es"], spec["scenarios"]
    method = e.get("method", "openai")
    theta0 = init_theta(spec["policy"]["name"], int(spec["policy"]["init_seed"]))
    loaded = _load_ckpt(out, h)
    if loaded is None:
        state = es.init(theta0)
        gen0, best_theta, best_f, hist, told = 0, state.mean.copy(), -np.inf, [], []
        write_json(out / "spec.json", spec, indent=1, sort_keys=True)
    else:
        state, gen0, best_theta, best_f, hist, told = loaded
    prob = _Problem(spec)
    P, G = int(e["population"]), int(e["generations"])
    opt = None
    if method == "cma":  # the strategy rebuilt by replaying the recorded generations
        from jaxflock.optimise.cmaes import CMA

        opt = CMA.replay(theta0, float(e["sigma"]), P, int(e["seed"]), told)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=G, initial=gen0, desc="policy train", file=sys.stderr)
    done = 0
    rollouts, t_roll = 0, 0.0
    for g in range(gen0, G):
        if stop_after is not None and done >= stop_after:
            break
        t0 = time.perf_counter()
        if opt is None:
            eps, pop = es.ask(state, int(e["seed"]), g, P, float(e["sigma"]))
            mean = state.mean
        else:
            mean, pop = opt.mean, opt.ask()
        draws = prob.scenarios(int(e["seed"]), g, int(s["per_generation"]), s)
        f, succ = prob.fitness(draws, np.concatenate([pop, mean[None]]))
        dt = time.perf_counter() - t0
        rollouts += (P + 1) * int(s["per_generation"])
        t_roll += dt
        fm = float(f[-1])
        if fm > best_f:
            best_f, best_theta = fm, mean.copy()
        hist.append([g, float(f[:P].max()), float(f[:P].mean()), fm, float(succ[-1]),
                     (hist[-1][5] if hist else 0.0) + dt])
        if opt is None:
            state = es.tell(state, eps, f[:P], float(e["sigma"]), float(e["lr"]),
                            ties=e["ties"])
        else:
            opt.tell(f[:P])
            state = es.ESState(opt.mean, np.zeros_like(mean), np.zeros_like(mean), g + 1)
        if e["select"] == "final":
            best_theta = state.mean.copy()
        _write_policy(out, spec, best_theta, best_f, g + 1, hist)
        _save_ckpt(out, state, g + 1, best_theta, best_f, hist, h,
                   None if opt is None else opt.told)
        done += 1
        if bar is not None:
            bar.set_postfix(best=f"{f[:P].max():.3f}", mean=f"{f[:P].mean():.3f}")
            bar.update(1)
    if bar is not None:
        bar.close()
    if hist:
        _figure(out, hist)
    gens = int(hist[-1][0]) + 1 if hist else 0
    return dict(generations=gens, best_fitness=float(best_f), policy=str(out / POLICY_FILE),
                policy_name=spec["policy"]["name"], rollouts_this_call=rollouts,
                rollouts_per_s=rollouts / t_roll if t_roll > 0 else float("nan"),
                wall_s_total=float(hist[-1][5]) if hist else 0.0)
