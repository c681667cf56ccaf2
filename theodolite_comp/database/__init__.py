"""The regression database (METHOD.md §6): every calibration result and its conditions.

`RegressionDatabase` is the entry point; `migrations` holds the versioned
schema, `models` the ORM classes, `exchange` the JSON/CSV formats.
"""

from theodolite_comp.database.core import (
    DEFAULT_URL,
    ImportSummary,
    RegressionDatabase,
    WeightedRecord,
    mask_url,
)
from theodolite_comp.database.exchange import StoredResult
from theodolite_comp.database.migrations import SCHEMA_VERSION

__all__ = [
    "DEFAULT_URL",
    "SCHEMA_VERSION",
    "ImportSummary",
    "RegressionDatabase",
    "StoredResult",
    "WeightedRecord",
    "mask_url",
]
