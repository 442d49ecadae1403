"""Generating the table file's datasets on a Dask cluster (more valences, more machines).

The generator's unit of work is one valence (:func:`generator.build_tables.valence_datasets`:
the eigen part of both schemes and, for n = 5 and n >= 7, the shape charts). Valences are
independent, so :func:`build_datasets_distributed` maps them over the workers of a Dask
cluster (a running one, ``scheduler="tcp://host:8786"``, or a local one of ``workers``
processes) and assembles the results exactly as :func:`generator.build_tables.build_datasets`
does: in valence order, with the same root attributes. The datasets, and so the file's
content digest, are those of a local run.

The workers need ``bclss[generator,distributed]`` with the same versions of sympy,
mpmath, numpy, scipy and h5py as this process (the numbers depend on them); this is
checked before any work. A worker lost mid-valence costs a re-run of that valence on
another worker (the scheduler re-runs the tasks of a lost worker).
"""

import uuid

from bclss_runtime.errors import UsageError

from .build_tables import assemble_datasets, valence_datasets

__all__ = ["map_valences", "build_datasets_distributed"]



def _worker_versions():
    """On a worker: the versions of the libraries that shape the numbers."""
    from .table_writer import library_versions

    return library_versions()


def _check_workers(client):
    from .table_writer import library_versions

    try:
        theirs = client.run(_worker_versions)
    except ImportError as exc:
        raise UsageError(f"the Dask workers cannot import the generator ({exc}); install "
                         "bclss[generator,distributed] where they run") from None
    ours = library_versions()
    for address, versions in sorted(theirs.items()):
        if versions != ours:
            diff = ", ".join(f"{k} {versions.get(k)} (here {v})" for k, v in ours.items() if versions.get(k) != v)
            raise UsageError(f"Dask worker {address} has other library versions: {diff}; the tables would differ")


def map_valences(client, valences, charts=True, progress=False):
    """Run :func:`~generator.build_tables.valence_datasets` for each valence on a cluster.

    Parameters
    ----------
    client : distributed.Client
    valences : list of int
    charts : bool
        Also the chart part (valences 5 and >= 7).
    progress : bool
        A progress bar on stderr (tqdm), counting valences as they finish.

    Yields
    ------
    result : (dict, dict)
        ``(datasets, evidence)`` of each valence, in the order of ``valences``.
    """
    from distributed import as_completed

    run = uuid.uuid4().hex[:12]
    futures = client.map(valence_datasets, valences, [charts] * len(valences),
                         key=[f"bclss-tables-{run}-{n}" for n in valences], pure=False)
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(futures), desc="valences", unit="valence")
        except ImportError:
            pass
    try:
        if bar is not None:
            for _ in as_completed(futures):
                bar.update()
        for fut in futures:
            yield fut.result()
            fut.release()
    finally:
        if bar is not None:
            bar.close()
        client.cancel(futures)


def build_datasets_distributed(valences, charts=True, progress=False, scheduler=None, workers=None):
    """All datasets for ``valences``, computed on a Dask cluster.

    Parameters
    ----------
    valences : list of int
    charts : bool
        Also the chart part (``bclss-tables generate --no-charts`` is ``charts=False``).
    progress : bool
    scheduler : str or distributed.Client, optional
        Address of a running scheduler (``dask scheduler``; start workers with
        ``dask worker ADDRESS --nthreads 1``), or a client.
    workers : int, optional
        Without ``scheduler``: processes of a local cluster (default: one per core).

    Returns
    -------
    datasets, extra_attrs
        As :func:`generator.build_tables.build_datasets` returns them; written with
        :func:`generator.table_writer.write_tables` they give the same content digest.

    Raises
    ------
    UsageError
        No scheduler at the address, or workers without the generator or with other
        library versions.
    OptionalDependencyError
        Dask's ``distributed`` is not installed.
    """
    from bclss_runtime.batch import dask_client

    valences = [int(n) for n in valences]
    with dask_client(scheduler, workers) as client:
        _check_workers(client)
        return assemble_datasets(map_valences(client, valences, charts, progress), valences, charts)
