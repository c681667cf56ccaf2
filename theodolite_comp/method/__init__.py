"""The method: the paper's equations as plain numpy/scipy/pymap3d functions.

Frames and angles (Eq. 1-3), partials and the error model (Eq. 4-6),
residuals, the segmented dual regression (Eq. 7-9), fusion weights from two
antennas (Eq. 10-12), sea state (Eq. 13), extrapolation (Eq. 14),
compensation (Eq. 6, 16), target sectors, and the joint regressions beside
the paper's. Nothing here imports ROS, bags or the database (checked by
import-linter, ``.importlinter``).

The front door (docs/python_api.md): fit and apply the model without ROS::

    from theodolite_comp.method import AttitudeErrorModel, Observations

    obs = Observations.from_targets(A, E, R, P, H, ca_true=..., ce_true=...)
    model = AttitudeErrorModel.fit(obs)
    result = model.apply(A2, E2, R2, P2, H2, derivatives=AttitudeDerivatives.of((dR, dP, dH)))

The names below are loaded on first use, so that importing a submodule
(``theodolite_comp.method.angles``) does not pay for the estimators
(scipy among them).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from theodolite_comp.errors import (
        EstimationError,
        InputError,
        SegmentShortfallError,
        TheodoliteCompError,
    )
    from theodolite_comp.method.attitude import AttitudeDerivatives
    from theodolite_comp.method.attitude_error import AttitudeErrorModel
    from theodolite_comp.method.attitude_errors import AttitudeErrors
    from theodolite_comp.method.compensation import CompensationResult, MeasurementNoise
    from theodolite_comp.method.covariance import ParameterCovariance
    from theodolite_comp.method.estimator_choice import (
        AttitudeEstimate,
        DeterminationRule,
        TimeOffsetError,
        TimeOffsetOptions,
        UndeterminedError,
        estimate_attitude_errors,
    )
    from theodolite_comp.method.motion_selection import SelectionOptions
    from theodolite_comp.method.motion_terms import CANDIDATES, MotionModel
    from theodolite_comp.method.residuals import Observations, time_blocks
    from theodolite_comp.method.segmented_regression import SegmentOptions
    from theodolite_comp.parameters import ESTIMATORS

#: Where each public name lives (module, relative to ``theodolite_comp``).
_HOMES: dict[str, str] = {
    "AttitudeErrorModel": "method.attitude_error",
    "AttitudeErrors": "method.attitude_errors",
    "AttitudeDerivatives": "method.attitude",
    "Observations": "method.residuals",
    "time_blocks": "method.residuals",
    "estimate_attitude_errors": "method.estimator_choice",
    "AttitudeEstimate": "method.estimator_choice",
    "ESTIMATORS": "parameters",
    "TimeOffsetOptions": "method.estimator_choice",
    "DeterminationRule": "method.estimator_choice",
    "SelectionOptions": "method.motion_selection",
    "SegmentOptions": "method.segmented_regression",
    "CANDIDATES": "method.motion_terms",
    "MotionModel": "method.motion_terms",
    "ParameterCovariance": "method.covariance",
    "MeasurementNoise": "method.compensation",
    "CompensationResult": "method.compensation",
    "TheodoliteCompError": "errors",
    "InputError": "errors",
    "EstimationError": "errors",
    "SegmentShortfallError": "errors",
    "UndeterminedError": "method.estimator_choice",
    "TimeOffsetError": "method.estimator_choice",
}

__all__ = [
    "CANDIDATES",
    "ESTIMATORS",
    "AttitudeDerivatives",
    "AttitudeErrorModel",
    "AttitudeErrors",
    "AttitudeEstimate",
    "CompensationResult",
    "DeterminationRule",
    "EstimationError",
    "InputError",
    "MeasurementNoise",
    "MotionModel",
    "Observations",
    "ParameterCovariance",
    "SegmentOptions",
    "SegmentShortfallError",
    "SelectionOptions",
    "TheodoliteCompError",
    "TimeOffsetError",
    "TimeOffsetOptions",
    "UndeterminedError",
    "estimate_attitude_errors",
    "time_blocks",
]


def __getattr__(name: str) -> Any:
    """The public name from its module, imported on first use (PEP 562)."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"theodolite_comp.{home}"), name)
    globals()[name] = value  # found once: later lookups do not come here
    return value


def __dir__() -> list[str]:
    """The module's names with the public ones not yet loaded."""
    return sorted({*globals(), *__all__})
