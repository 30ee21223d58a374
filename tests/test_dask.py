"""cvib.sweeps on a Dask cluster: the same DataFrame as in this process, seeds and all."""

import importlib
import warnings

import numpy as np
import pandas as pd
import pytest

from cvib.book import protocol
from cvib.sweeps import grid, sweep

distributed = pytest.importorskip("distributed")

#: Small protocol runs (3 s at 200 Hz, about 0.1 s each): the workers do real identification
#: work, and the rig's aliasing warnings travel back in the ``warnings`` column.
SETTINGS = grid(
    excitation=["noise", "prbs"], fs=[200.0], duration=[3.0], validation_duration=[1.5]
)
SEEDS = [0, 3]


def draw(n, rng):
    """Module-level (picklable) run function: a few random draws."""
    x = rng.standard_normal(n)
    return {"first": float(x[0]), "mean": float(x.mean())}


def test_dask_without_a_client_says_how_to_start_one():
    try:
        distributed.get_client()
    except ValueError:
        pass
    else:  # pragma: no cover - only if another test left a client behind
        pytest.skip("a dask Client is running in this process")
    with pytest.raises(
        ValueError, match=r'backend="dask" needs a running dask.distributed Client'
    ):
        sweep(draw, [{"n": 3}], progress=False, backend="dask")
    with pytest.raises(ValueError, match=r'Client\("tcp://scheduler:8786"\)'):
        sweep(draw, [{"n": 3}], progress=False, backend="dask")


def test_unknown_backend_lists_the_registered_ones():
    with pytest.raises(ValueError, match=r"registered joblib backends \(.*'dask'.*'loky'.*\)"):
        sweep(draw, [{"n": 3}], progress=False, backend="ray-cluster")


@pytest.fixture(scope="module")
def client():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # distributed's start-up notes (ports, memory)
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = distributed.Client(cluster)
    client.run(importlib.import_module, "cvib.book.protocol")  # each worker imports cvib once
    yield client
    client.close()
    cluster.close()


def test_dask_sweep_equals_the_in_process_sweep(client):
    assert len(client.scheduler_info()["workers"]) == 2
    local = sweep(protocol.identification_metrics, SETTINGS, SEEDS, progress=False)
    remote = sweep(
        protocol.identification_metrics, SETTINGS, SEEDS, progress=False, backend="dask"
    )
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    assert list(remote["seed"]) == [0, 3, 0, 3]
    assert all("aliases" in " ".join(w) for w in remote["warnings"])  # 205 Hz at fs = 200 Hz
    assert remote["f1_hz"].between(32.0, 34.0).all()


def test_dask_runs_on_the_workers_not_here(client):
    import os

    def pid(n, rng):
        return {"pid": os.getpid(), "u": float(rng.uniform())}

    frame = sweep(pid, grid(n=range(6)), progress=False, backend="dask")
    assert os.getpid() not in set(frame["pid"])
    # seeds as in this process
    here = sweep(pid, grid(n=range(6)), progress=False)
    np.testing.assert_array_equal(frame["u"], here["u"])
