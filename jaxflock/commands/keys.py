"""``jaxflock keys [GROUP]``: the table of every parameter key (``jaxflock.settings``)."""
from __future__ import annotations

import sys

from jaxflock.commands._shared import UsageError, emit


def register(sub, parents):
    from jaxflock.settings import GROUPS

    p = sub.add_parser(
        "keys", parents=parents, help="the table of parameter keys (what --set takes)",
        description="Every key that --set, a TOML config, a preset or a sweep spec may set: "
                    "its group, type, unit, default, whether it is static (changing it "
                    "recompiles) or traced (a sweep axis without recompiling), where it lands, "
                    "and what it does. Groups: " + "; ".join(f"{g}: {d}"
                                                             for g, d in GROUPS.items()) + ".")
    p.add_argument("group", nargs="?", default=None,
                   help="show one group only (" + ", ".join(GROUPS) + ")")
    p.add_argument("--markdown", action="store_true",
                   help="print the table as Markdown (the manual's key reference)")
    p.set_defaults(func=run)


def _cell(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    return str(v)


def markdown(rows: list[dict]) -> str:
    """The key table as Markdown, one section per group."""
    from jaxflock.settings import GROUPS

    out = []
    for g, what in GROUPS.items():
        sel = [r for r in rows if r["group"] == g]
        if not sel:
            continue
        out += [f"## {g}", "", what[0].upper() + what[1:] + ".", "",
                "| key | type | unit | default | static | lands in | what it does |",
                "|---|---|---|---|---|---|---|"]
        for r in sel:
            cells = [f"`{r['key']}`", r["type"], r["unit"] or "—", _cell(r["default"]),
                     "static" if r["static"] else "traced", f"`{r['target']}`", r["doc"]]
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        out.append("")
    return "\n".join(out)


def run(args):
    from jaxflock import settings
    from jaxflock.errors import ParameterError

    try:
        rows = settings.describe(args.group)
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        emit({"keys": rows}, args)
        return 0
    if args.markdown:
        sys.stdout.write(markdown(rows) + "\n")
        return 0
    width = max(len(r["key"]) for r in rows)
    group = None
    for r in rows:
        if r["group"] != group:
            group = r["group"]
            sys.stdout.write(f"\n{group}: {settings.GROUPS[group]}\n")
        unit = f" [{r['unit']}]" if r["unit"] else ""
        kind = "static" if r["static"] else "traced"
        sys.stdout.write(f"  {r['key']:<{width}}  {r['type']}{unit}, default "
                         f"{_cell(r['default'])}, {kind}: {r['doc']}\n")
    return 0
