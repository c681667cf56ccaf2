"""The regression database (METHOD.md §6): every calibration result and its conditions.

`RegressionDatabase` (`core`) is the entry point; `migrations` holds the
versioned schema, `models` the ORM classes, `rows` the mapping of rows to
records and the result query, `engines` the URLs and engines, `exchange` the
JSON/CSV formats.
"""

from theodolite_comp.database.core import (
    DEFAULT_URL,
    ImportSummary,
    RegressionDatabase,
)
from theodolite_comp.database.engines import mask_url
from theodolite_comp.database.exchange import StoredResult
from theodolite_comp.database.migrations import SCHEMA_VERSION
from theodolite_comp.database.rows import UnreadableRow
from theodolite_comp.procedure.regression_history import WeightedRecord

__all__ = [
    "DEFAULT_URL",
    "SCHEMA_VERSION",
    "ImportSummary",
    "RegressionDatabase",
    "StoredResult",
    "UnreadableRow",
    "WeightedRecord",
    "mask_url",
]
