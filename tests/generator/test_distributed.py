"""Table generation on a Dask cluster gives the local run's datasets and content digest."""

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("sympy")

from bclss_runtime.table_file import contents_index, load_tables  # noqa: E402
from generator.build_tables import build_datasets  # noqa: E402
from generator.distributed import build_datasets_distributed  # noqa: E402
from generator.table_writer import write_tables  # noqa: E402


def _same(local, remote):
    (d1, x1), (d2, x2) = local, remote
    assert list(d1) == list(d2)  # same datasets, inserted in the same order
    for name in d1:
        (a1, at1), (a2, at2) = d1[name], d2[name]
        a1, a2 = np.asarray(a1), np.asarray(a2)
        assert a1.dtype == a2.dtype and a1.shape == a2.shape and a1.tobytes() == a2.tobytes(), name
        assert at1.keys() == at2.keys() and all(np.array_equal(at1[k], at2[k]) for k in at1), name
    assert x1.keys() == x2.keys() and all(np.array_equal(x1[k], x2[k]) for k in x1)


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c, \
            Client(c) as cl:
        yield cl


@pytest.mark.slow
def test_no_charts_digest_matches_the_local_run(client, tmp_path):
    valences = [3, 4, 5, 7, 8, 13]
    local = build_datasets(valences, charts=False, workers=2)
    remote = build_datasets_distributed(valences, charts=False, scheduler=client)
    _same(local, remote)
    arrays = lambda d: {k: np.asarray(a) for k, (a, _) in d.items()}
    assert contents_index(arrays(local[0]))[1] == contents_index(arrays(remote[0]))[1]
    # and the files: the digest write_tables returns, and the one the reader checks
    digests = [write_tables(tmp_path / f"{name}.h5", d, "bclss-tables generate --no-charts", extra_attrs=x)
               for name, (d, x) in (("local", local), ("remote", remote))]
    assert digests[0] == digests[1]
    assert load_tables(tmp_path / "remote.h5").attrs["content_digest"] == digests[0]
    assert load_tables(tmp_path / "remote.h5").valences("bclss") == valences


@pytest.mark.slow
def test_charts_digest_matches_the_local_run(client):
    # valence 5 alone: its chart part, the box-spline basis and the convergence maxima
    local = build_datasets([5], charts=True, workers=1)
    remote = build_datasets_distributed([5], charts=True, scheduler=client)
    _same(local, remote)
    assert "max_r_min_convergence" in remote[1] and any(k.endswith("/chart") for k in remote[0])


def test_workers_must_have_the_generator_libraries(client, monkeypatch):
    from bclss_runtime.errors import UsageError
    from generator import distributed, table_writer

    real = table_writer.library_versions
    monkeypatch.setattr(table_writer, "library_versions", lambda: {**real(), "sympy": "0.0"})
    with pytest.raises(UsageError, match="sympy .* \\(here 0.0\\)"):
        distributed.build_datasets_distributed([3], charts=False, scheduler=client)


@pytest.mark.slow
def test_map_valences_yields_each_valence_in_order(client):
    """The cluster's datasets of valences 7 and 5 (in that order) are the local ones, bit for bit."""
    from generator.build_tables import valence_datasets
    from generator.distributed import map_valences

    got = list(map_valences(client, [7, 5], charts=False))
    assert len(got) == 2
    for n, remote in zip((7, 5), got):
        _same(valence_datasets(n, charts=False), remote)
