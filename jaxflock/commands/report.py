"""``jaxflock report --out DIR [--quick]``: one Markdown page (DIR/index.md with PNGs) that
reproduces the paper: Table I, eqs. (11)-(12), Figs. 16-18, the D_p,min(n) law and Remark 1,
Theorem 2, the stability spectrum and the identification of Section VII-A (jaxflock.report).

Prints ``figures`` and ``tables`` (paths), ``index``, ``sections`` (status of each) with --json.
A section whose piece is missing or fails is reported on the page; the exit code is 1 when a
section failed (the page is still written), 2 for bad input.
"""
from __future__ import annotations

import os
import sys

from jaxflock.commands._shared import UsageError, emit
from jaxflock.report.page import SECTIONS


def register(sub, parents):
    p = sub.add_parser(
        "report", parents=parents, help="write a page that reproduces the paper",
        description="Build DIR/index.md (figures in DIR/fig, tables in DIR/tables, sweeps in "
                    "DIR/sweeps, everything in DIR/report.json): Table I, eqs. (11)-(12), "
                    "Figs. 16-18, D_p,min(n) with the fitted law and Remark 1, Theorem 2, the "
                    "stability spectrum, the egret step-response identification. --quick: tiny "
                    "sweeps (about 2-3 minutes on 2 cores); the full run about 10-15 minutes. "
                    "Rerunning into the same DIR resumes its sweeps.")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quick", action="store_true",
                   help="tiny D_p,min sweep (4 sizes x 2 seeds, tol 25 m); Theorem 2 from its rows")
    p.add_argument("--dpmin-results", default=None, metavar="PARQUET",
                   help="analyse these dpmin-sweep results instead of running the D_p,min sweep")
    p.add_argument("--theorem2-results", default=None, metavar="PARQUET",
                   help="analyse these results for Theorem 2 instead of running its sweep")
    p.add_argument("--robustness-results", default=None, metavar="DIR",
                   help="the robustness study's sweep outputs (DIR/NAME/results.parquet; "
                        "docs/results.md, result 15) for its section")
    p.add_argument("--robustness-dpmin", default=None, metavar="DIR",
                   help="the robustness study's D_p,min sweep outputs (sweeps/robustness_dpmin/"
                        "*.toml): each policy's start multiple and D_p,min shift per point")
    p.add_argument("--only", default=None, metavar="A,B",
                   help=f"build only these sections (of {','.join(SECTIONS)})")
    p.add_argument("--bootstrap", type=int, default=None,
                   help="bootstrap resamples of the intervals (default 400 quick, 2000 full)")
    p.add_argument("--no-progress", action="store_true", help="no sweep progress bars")
    p.set_defaults(func=run)


def run(args):
    if args.sets:
        raise UsageError("report takes no --set (it reproduces the paper's settings)")
    only = None
    if args.only is not None:
        only = [s.strip() for s in args.only.split(",") if s.strip()]
        if not only:
            raise UsageError(f"--only {args.only!r} names no section; choose from "
                             f"{', '.join(SECTIONS)}")
        bad = [s for s in only if s not in SECTIONS]
        if bad:
            raise UsageError(f"unknown section(s) {', '.join(bad)} in --only; choose from "
                             f"{', '.join(SECTIONS)}")
    for name in ("dpmin_results", "theorem2_results"):
        path = getattr(args, name)
        if path is not None and not os.path.isfile(path):
            raise FileNotFoundError(2, "no such file", path)
    for path in (args.robustness_results, args.robustness_dpmin):
        if path is not None and not os.path.isdir(path):
            raise FileNotFoundError(2, "no such folder", path)
    if args.bootstrap is not None and args.bootstrap < 0:
        raise UsageError(f"--bootstrap must be >= 0, got {args.bootstrap}")
    from jaxflock.validate import check_out_dir

    check_out_dir(args.out)
    from jaxflock.report import build_report

    cmd = "jaxflock report --out " + args.out + (" --quick" if args.quick else "")
    res = build_report(args.out, quick=args.quick, dpmin_results=args.dpmin_results,
                       theorem2_results=args.theorem2_results, only=only,
                       bootstrap=args.bootstrap, progress=not args.no_progress, command=cmd,
                       robustness_results=args.robustness_results,
                       robustness_dpmin=args.robustness_dpmin)
    failed = [k for k, v in res["sections"].items() if v == "failed"]
    missing = [k for k, v in res["sections"].items() if v == "missing"]
    print(f"jaxflock report: wrote {res['index']} in {res['seconds']:.0f} s"
          + (f"; failed: {', '.join(failed)}" if failed else "")
          + (f"; missing: {', '.join(missing)}" if missing else ""), file=sys.stderr)
    emit(res, args)
    return 1 if failed else 0
