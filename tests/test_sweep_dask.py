"""Dask scale-out: a 2-process LocalCluster gives exactly the in-process results."""
import pandas as pd
import pytest

pytest.importorskip("dask.distributed")

from jaxflock.sweep.engine import run_sweep  # noqa: E402
from jaxflock.sweep.spec import parse_spec  # noqa: E402

SPEC = {
    "sweep": {"kind": "flock", "repeats": 2, "buckets": [8], "chunk_size": 2, "lanes": 2},
    "config": {"t": 1.0, "dt": 0.05},
    "grid": {"n": [3, 7], "k_a": [0.2, 0.4]},
    "base": {"sigma_v": 0.2},
}


@pytest.mark.timeout(300)
def test_local_cluster_of_two_processes_equals_in_process(tmp_path):
    spec = parse_spec(SPEC)
    a = run_sweep(spec, str(tmp_path / "local"), progress=False)
    b = run_sweep(spec, str(tmp_path / "dask"), scheduler="local:2", progress=False)
    assert a["completed"] == b["completed"] == 8
    da, db = pd.read_parquet(a["results"]), pd.read_parquet(b["results"])
    assert db["scenario_id"].tolist() == list(range(8))
    pd.testing.assert_frame_equal(da, db, check_exact=True)
    assert da["final_radius_m"].nunique() == 8  # distinct scenarios, distinct numbers


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_joining_a_running_scheduler_by_tcp_address(tmp_path):
    from dask.distributed import LocalCluster

    spec = parse_spec(SPEC)
    a = run_sweep(spec, str(tmp_path / "local"), progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        b = run_sweep(spec, str(tmp_path / "tcp"), scheduler=cluster.scheduler_address,
                      progress=False)
    pd.testing.assert_frame_equal(pd.read_parquet(a["results"]), pd.read_parquet(b["results"]),
                                  check_exact=True)
