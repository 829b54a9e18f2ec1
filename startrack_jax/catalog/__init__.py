"""Star catalogues: readers into ``StarTable`` and catalogue preparation (thesis ch. 4, app. D)."""

from .aberration import aberrate as aberrate
from .gaia_bundle import load_gaia_bundle as load_gaia_bundle
from .hipparcos2 import load_hipparcos2 as load_hipparcos2
from .hipparcos_main import load_hipparcos_main as load_hipparcos_main
from .hp_to_v import v_from_hp as v_from_hp
from .prepare import MergeStatistics as MergeStatistics
from .prepare import merge_close_stars as merge_close_stars
from .prepare import prepare_catalog as prepare_catalog
from .readcat import INSTRUMENTAL_BAND as INSTRUMENTAL_BAND
from .readcat import instrumental_magnitude as instrumental_magnitude
from .readcat import propagate_proper_motion as propagate_proper_motion
from .readcat import read_catalog as read_catalog
from .registry import catalog_chunks as catalog_chunks
from .star_counts import star_count_fit as star_count_fit
from .star_counts import table_3_1 as table_3_1
from .storage import WorkingCatalog as WorkingCatalog
from .storage import read_storage_catalog as read_storage_catalog
from .storage import working_catalog as working_catalog
from .storage import write_storage_catalog as write_storage_catalog
from .table import StarTable as StarTable
from .table import concatenate as concatenate
from .twomass import iter_2mass as iter_2mass
from .twomass import load_2mass as load_2mass
from .tycho2 import iter_tycho2 as iter_tycho2
from .tycho2 import load_tycho2 as load_tycho2
