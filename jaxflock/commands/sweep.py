"""``jaxflock sweep SPEC.toml --out DIR``: run (or resume) a batched scenario sweep."""
from __future__ import annotations

from jaxflock import settings
from jaxflock.commands._shared import UsageError, emit, parse_sets
from jaxflock.validate import check_out_dir


def register(sub, parents):
    p = sub.add_parser(
        "sweep", parents=parents, help="run a batched, resumable scenario sweep (TOML spec)",
        description="Expand SPEC.toml to a scenario table, run it in fixed-size chunks through one "
                    "compiled, vmapped rollout per flock-size bucket, and write DIR/results.parquet "
                    "chunk by chunk. Rerunning the same command resumes. --set KEY=VALUE fixes a "
                    "parameter in [base] (config.KEY=VALUE: in [config]; response.KEY, wind.KEY, "
                    "policy.KEY: in [base]). See docs/sweeps.md.")
    p.add_argument("spec", help="sweep spec (TOML), e.g. sweeps/smoke.toml")
    p.add_argument("--out", required=True, help="output folder (manifest, parts, results.parquet)")
    p.add_argument("--chunk-size", type=int, default=None,
                   help="scenarios per compiled call (default: the spec's chunk_size)")
    p.add_argument("--devices", type=int, default=1,
                   help="shard each chunk over D local JAX devices (CPU: D host devices)")
    p.add_argument("--scheduler", default=None,
                   help="Dask: local:W (LocalCluster of W processes), slurm:JOBS[,key=value...] "
                        "(JOBS Slurm worker jobs, docs/cluster.md) or tcp://host:port")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


#: spec sections a ``--set SECTION.KEY=VALUE`` names by its first dot; every other key is a
#: parameter key of the key table, placed by it (``settings.split``): static keys in [config],
#: the rest in [base] (``config.dt`` and ``dt`` alike)
SET_SECTIONS = ("sweep", "dpmin")


def apply_sets(data: dict, sets: dict) -> dict:
    """--set KEY=VALUE into the spec: sweep.KEY / dpmin.KEY into those sections, a parameter
    key where the key table puts it ([config] for a static key, else [base])."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    placed = []
    params = {}
    for key, value in sets.items():
        head, _, rest = key.partition(".")
        if head in SET_SECTIONS and rest:
            placed.append((head, rest, value))
        else:
            params[key] = value
    rows, config = settings.split(params)
    placed += [("base", k, v) for k, v in rows.items()]
    placed += [("config", k, v) for k, v in config.items()]
    for section, name, value in placed:
        table = data.setdefault(section, {})
        if not isinstance(table, dict):
            raise UsageError(f"--set {section}.{name}: [{section}] must be a table")
        table[name] = value
    return data


def load_with_sets(path: str, sets: list[str]):
    from jaxflock.sweep.spec import load_spec

    overrides = parse_sets(sets)
    return load_spec(path, edit=lambda data: apply_sets(data, overrides))


def run(args):
    from jaxflock.sweep.cluster import check_scheduler, ensure_cpu_devices
    from jaxflock.sweep.engine import run_sweep

    if args.devices < 1:
        raise UsageError(f"--devices must be >= 1, got {args.devices}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise UsageError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.devices > 1 and args.scheduler:
        raise UsageError("--devices and --scheduler cannot be combined (a worker uses one device)")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # local:, slurm: or tcp://: before anything is written
    check_out_dir(args.out)
    ensure_cpu_devices(args.devices)  # before JAX starts its backend

    spec = load_with_sets(args.spec, args.sets)
    result = run_sweep(spec, args.out, chunk_size=args.chunk_size, devices=args.devices,
                       scheduler=args.scheduler, progress=not args.no_progress)
    emit(result, args)
    return 0
