"""Run logging for the ground station: tlogs (both directions) and the SQLite run catalog.

MAVLink and these files are the ground station's whole contract: nothing here imports
``onboard`` or ``sim_bridge``.
"""

from ground.runlog.catalog import (
    INCOMPLETE,
    OUTCOMES,
    RUNNING,
    Run,
    RunCatalog,
    default_catalog_path,
    default_data_dir,
)
from ground.runlog.errors import (
    AmbiguousRunError,
    CatalogVersionError,
    RunLogError,
    RunNotFoundError,
)
from ground.runlog.tlog import SENT_LINK, TlogReader, TlogRecord, TlogWriter, packet_length

__all__ = [
    "INCOMPLETE", "OUTCOMES", "RUNNING", "SENT_LINK", "AmbiguousRunError", "CatalogVersionError",
    "Run", "RunCatalog", "RunLogError", "RunNotFoundError", "TlogReader", "TlogRecord",
    "TlogWriter", "default_catalog_path", "default_data_dir", "packet_length",
]
