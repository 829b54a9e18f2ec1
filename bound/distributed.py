"""Fisher accumulation on Dask, for catalogues that outgrow one machine (Gaia DR3: 1.8e9 sources).

Each partition of the catalogue (a file, a group of files, a sky tile: anything ``load`` can read)
is streamed into its own ``FisherAccumulator`` on a worker, one chunk in memory at a time; the
per-partition accumulators are then merged in a tree reduction. An accumulator holds only sums
(star counts and Σ C T⁵ (I − r rᵀ) per magnitude bin), and ``merge`` adds them, so the result
equals the single-machine ``bound.accumulate`` over the same stars to float rounding (only the
order of the additions changes); only accumulators (≈ 0.4 MB each with the default bins) travel
between workers, never stars.

On a ``dask.distributed`` cluster (``pip install "dask[distributed]"``)::

    from dask.distributed import Client
    client = Client("tcp://scheduler:8786")  # or Client() for a local cluster
    acc = accumulate_distributed(paths, lambda p: iter_2mass([p]), StarModel("J", ("J", "H")))

Creating the ``Client`` makes it Dask's default scheduler; ``scheduler=client.get`` names it
explicitly. Every worker must be able to read the partitions (shared or object storage) and
import this package. Without a cluster, ``scheduler="threads"``, ``"processes"`` or
``"synchronous"`` run on the local machine.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from startrack_jax.catalog import StarTable

from .catalogs import FisherAccumulator, StarModel, accumulate


def _new_accumulator(
    edges: np.ndarray | None, photon_cut: tuple[float, float]
) -> FisherAccumulator:
    if edges is None:
        return FisherAccumulator(photon_cut=photon_cut)
    return FisherAccumulator(np.asarray(edges, dtype=float), photon_cut)


def _partition_accumulator(
    partition: Any,
    load: Callable[[Any], Iterable[StarTable]],
    model: StarModel,
    edges: np.ndarray | None,
    photon_cut: tuple[float, float],
) -> FisherAccumulator:
    """Stream one partition into a fresh accumulator (runs on a worker)."""
    return accumulate(load(partition), model, _new_accumulator(edges, photon_cut))


def _merge(a: FisherAccumulator, b: FisherAccumulator) -> FisherAccumulator:
    return a.merge(b)


def accumulate_distributed(
    partitions: Sequence[Any],
    load: Callable[[Any], Iterable[StarTable]],
    model: StarModel = StarModel(),
    edges: np.ndarray | None = None,
    photon_cut: tuple[float, float] = (0.1, 0.01),
    scheduler: Any = None,
) -> FisherAccumulator:
    """``bound.accumulate`` over a partitioned catalogue, one Dask task per partition.

    Args:
        partitions: partition descriptions (e.g. file paths), each read by one task.
        load: ``load(partition)`` yields the partition's ``StarTable`` chunks, e.g.
            ``lambda p: iter_2mass([p])``; it runs on the workers (Dask pickles it with
            cloudpickle, so lambdas and closures work).
        model: photometry → black bodies (``StarModel``).
        edges: magnitude bin edges; None: ``FisherAccumulator``'s default.
        photon_cut: (D [m], t [s]) of the ι ≥ 1 cut.
        scheduler: passed to ``compute``: None (Dask's default, or the active
            ``distributed.Client``), "threads", "processes", "synchronous", or ``client.get``.

    Returns:
        The merged accumulator; with no partitions, an empty one.
    """
    import dask.bag as db  # lazily: ``bound`` imports without dask

    partitions = list(partitions)
    if not partitions:
        return _new_accumulator(edges, photon_cut)
    bag = db.from_sequence(partitions, npartitions=len(partitions))
    accs = bag.map(
        _partition_accumulator, load=load, model=model, edges=edges, photon_cut=photon_cut
    )
    total = accs.fold(_merge, _merge)
    return total.compute(scheduler=scheduler)
