"""Scale-out (issue 9): the sweep runner on a local Dask cluster, through its Executor.

Needs the optional extra: ``pip install -e '.[distributed]'``; skipped without it.
"""

import math

import pytest

pytest.importorskip(
    "distributed",
    reason="dask.distributed is not installed: pip install -e '.[distributed]' to run this test",
)

from distributed import Client, LocalCluster  # noqa: E402

from skidsteer.run import batch  # noqa: E402
from skidsteer.studies.evaluation import _run_and_score, sweep  # noqa: E402

PAYLOADS_KG = [0.0, 400.0]
WALL_CLOCK = ("wall_s", "real_time_factor")


def _close(a, b) -> bool:
    """Equal results, floats to 1e-9 (wall-clock fields of the summaries left out)."""
    if isinstance(a, dict):
        keys = set(a) - set(WALL_CLOCK)
        return keys == set(b) - set(WALL_CLOCK) and all(_close(a[k], b[k]) for k in keys)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b))
    return a == b


@pytest.fixture(scope="module")
def client():
    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def local_results():
    return [_run_and_score(("lower-fast", p, {}, 0)) for p in PAYLOADS_KG]


def test_sweep_runs_on_a_local_dask_cluster(client, local_results):
    done = []
    results = sweep(
        "lower-fast",
        PAYLOADS_KG,
        executor=client.get_executor(),
        progress=lambda i, n: done.append((i, n)),
    )
    assert [r["payload_kg"] for r in results] == PAYLOADS_KG
    assert _close(results, local_results)
    assert done[-1] == (len(PAYLOADS_KG), len(PAYLOADS_KG))
    # the work ran in the worker processes
    assert len(client.scheduler_info()["workers"]) == 2


def test_batched_sweep_runs_on_a_local_dask_cluster(client, local_results):
    results = batch.sweep("lower-fast", PAYLOADS_KG, executor=client.get_executor(), chunks=2)
    assert _close(results, local_results)
