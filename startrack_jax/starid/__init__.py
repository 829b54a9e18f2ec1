"""Star identification (thesis ch. 5): the pair database and k-vector, the PS/EPS kernel
generators and their metrics, the sequential reference Pyramid and the batched JAX one.

    db = build_database(catalog, fov_deg=25.457)         # pairs within the FOV diagonal
    result = identify(db, scenes, PyramidConfig.v03())   # jit-compiled, batched
"""

from .config import PyramidConfig, Status
from .kernels import expected_time_to_discovery, kernel_sequence, worst_case_failure_count_sum
from .kvector import KVector, build_kvector, kvector_query, kvector_window
from .pairs import PairDatabase, build_database, fov_diagonal_deg
from .pyramid import DeviceDatabase, Identification, identify, prepare_database
from .reference import identify_reference, identify_scene

__all__ = [
    "DeviceDatabase",
    "Identification",
    "KVector",
    "PairDatabase",
    "PyramidConfig",
    "Status",
    "build_database",
    "build_kvector",
    "expected_time_to_discovery",
    "fov_diagonal_deg",
    "identify",
    "identify_reference",
    "identify_scene",
    "kernel_sequence",
    "kvector_query",
    "kvector_window",
    "prepare_database",
    "worst_case_failure_count_sum",
]
