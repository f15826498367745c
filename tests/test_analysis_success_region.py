"""analysis/success_region.py: success rates per cell, the push threshold k_p / R_agg^2 and the
herding-distance law are recovered from synthetic sweep results with known answers; bad input
exits 2 with one line."""
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaxflock.analysis import region as sr

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "analysis", "success_region.py")

KP = [2.5, 5.0, 10.0, 20.0, 40.0]
RA = [2.0, 3.0, 4.0, 6.0, 8.0]


def _results(threshold=0.3, seeds=4, band_cell=None, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for kp in KP:
        for ra in RA:
            for s in range(seeds):
                push = kp / ra**2
                ok = push > threshold
                if band_cell == (kp, ra):
                    ok = s % 2 == 0
                d = 50.0 * ra**2 / kp * np.exp(0.05 * rng.standard_normal())
                rows.append(dict(k_p=kp, R_agg=ra, seed=s, success=ok, entered_pz=not ok,
                                 fragmented=False, herding_distance_m=d if ok else np.nan))
    return pd.DataFrame(rows)


def test_clean_threshold_and_law():
    out = sr.success_region(_results())
    pushes = sorted({kp / ra**2 for kp in KP for ra in RA})
    t = out["threshold"]
    assert t["push_all_fail_max"] == pytest.approx(max(p for p in pushes if p <= 0.3))
    assert t["push_all_ok_min"] == pytest.approx(min(p for p in pushes if p > 0.3))
    assert t["band"] == []
    cell = {(c["x"], c["y"]): c for c in out["cells"]}
    assert cell[(40.0, 2.0)]["success_rate"] == 1.0 and cell[(2.5, 8.0)]["success_rate"] == 0.0
    assert cell[(2.5, 8.0)]["entered_pz_rate"] == 1.0
    assert cell[(10.0, 4.0)]["herding_median_m"] == pytest.approx(50 * 16 / 10, rel=0.1)
    f = out["fit"]
    assert f["exponent_x"] == pytest.approx(-1.0, abs=0.05)
    assert f["exponent_y"] == pytest.approx(2.0, abs=0.05)
    assert out["runs"] == len(KP) * len(RA) * 4


def test_cell_off_the_threshold_lands_in_the_band():
    # (5, 2) has push 1.25, well above 0.3, but half its runs fail
    out = sr.success_region(_results(band_cell=(5.0, 2.0)))
    band = out["threshold"]["band"]
    assert any(c["x"] == 5.0 and c["y"] == 2.0 and c["success_rate"] == 0.5 for c in band)
    assert out["threshold"]["push_all_ok_min"] > 1.25


def test_plot_and_cli(tmp_path):
    path = tmp_path / "r.parquet"
    _results().to_parquet(path)
    png = tmp_path / "r.png"
    proc = subprocess.run([sys.executable, _PATH, str(path), "--plot", str(png), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 0
    assert '"push_all_ok_min"' in proc.stdout


@pytest.mark.parametrize("make, needle", [
    (lambda p: None, "file not found"),
    (lambda p: pd.DataFrame(dict(k_p=[1.0], success=[True])).to_parquet(p), "lack column"),
])
def test_bad_input_exits_2(tmp_path, make, needle):
    path = tmp_path / "bad.parquet"
    make(path)
    proc = subprocess.run([sys.executable, _PATH, str(path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
