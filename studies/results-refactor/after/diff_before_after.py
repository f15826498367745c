"""Before/after diff of the issue-11 refactor's recorded outputs (numbers must be identical)."""
import json, math, sys
import pandas as pd

B, A = "/work/wt/b/before", "/work/wt/b/after"
VOLATILE = {"seconds", "date", "index", "json", "results", "figures", "tables", "figure", "files",
            "spec_source", "sim_time_wall_s"}

def walk(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in VOLATILE:
                continue
            if k not in a: out.append(f"{path}.{k}: only after ({json.dumps(b[k])[:80]})"); continue
            if k not in b: out.append(f"{path}.{k}: only before ({json.dumps(a[k])[:80]})"); continue
            walk(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b): out.append(f"{path}: length {len(a)} -> {len(b)}"); return
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out)
    else:
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
            return
        if a != b:
            out.append(f"{path}: {json.dumps(a)[:100]} -> {json.dumps(b)[:100]}")

def load(p):
    with open(p) as fh:
        txt = fh.read()
    return json.loads(txt.strip().splitlines()[-1]) if not txt.lstrip().startswith("{\n") else json.loads(txt)

total = 0
for name, strip in [("dpmin_fig17.json", ()), ("report_quick.json", ()), ("report_quick_full.json", ("meta",)),
                    ("dpmin_quick_law.json", ())]:
    a, b = load(f"{B}/{name}"), load(f"{A}/{name}")
    for k in strip:
        a.pop(k, None); b.pop(k, None)
    out = []
    walk(a, b, name, out)
    total += len(out)
    print(f"== {name}: {len(out)} difference(s)")
    for line in out:
        print("  " + line)
for label, pa, pb in [("dpmin_quick results.parquet", "/tmp/b_before_out/dpmin_quick/results.parquet", "/tmp/b_after_out/dpmin_quick/results.parquet"),
                      ("report quick sweep results.parquet", "/tmp/b_before_report/sweeps/report_quick_dpmin/results.parquet", "/tmp/b_after_report/sweeps/report_quick_dpmin/results.parquet")]:
    da = pd.read_parquet(pa).sort_values("scenario_id").reset_index(drop=True)
    db = pd.read_parquet(pb).sort_values("scenario_id").reset_index(drop=True)
    try:
        pd.testing.assert_frame_equal(da, db, check_exact=True)
        print(f"== {label}: identical ({len(da)} rows x {da.shape[1]} columns, exact)")
    except AssertionError as e:
        total += 1
        print(f"== {label}: DIFFERENT: {str(e)[:400]}")
print(f"TOTAL differences: {total}")
