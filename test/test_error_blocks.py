"""The standard errors' blocks: a window shorter than the blocks a fit needs never states
± 0 (a 26 s window with 30 s blocks stated "ErrR +16.06″ ± 0.00″")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scenario_series import scenario_inputs

from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.method.estimator_choice import UndeterminedError
from theodolite_comp.procedure.calibration import MIN_ERROR_BLOCKS, regress
from theodolite_comp.simulation.scenario import simulate


def _stddevs_arcsec(outcome: object) -> np.ndarray:
    stddev = outcome.result.stddev  # type: ignore[attr-defined]
    return np.array([float(to_arcsec(v)) for v in stddev])


def test_a_window_shorter_than_two_blocks_states_real_standard_errors() -> None:
    pre = scenario_inputs(simulate(kind="pre_mission", duration_s=26.0, sea_state=3, seed=4))
    settings = dataclasses.replace(pre.settings, error_block_s=30.0, motion_terms="none")
    # With its real standard errors the short window does not determine ErrR: refused,
    # where "± 0.00″" let it through.
    with pytest.raises(UndeterminedError, match="do not determine ErrR"):
        regress(pre.observations(), settings, pre.gps_epochs())
    settings = dataclasses.replace(settings, max_estimate_sigma_arcsec=3600.0)
    outcome = regress(pre.observations(), settings, pre.gps_epochs())
    sigma = _stddevs_arcsec(outcome)
    least = MIN_ERROR_BLOCKS + settings.motion_max_terms
    assert f"standard errors over {least} blocks of" in outcome.message, outcome.message
    assert np.all(np.isfinite(sigma)) and np.all(sigma > 0.05), sigma
    # Independently: the same data with 1 s blocks (26 of them, the rule not needed) give
    # standard errors of the same size, where one 30 s block gave about 0.
    fine = regress(pre.observations(), dataclasses.replace(settings, error_block_s=1.0), None)
    assert "standard errors over" not in fine.message
    ratio = sigma / _stddevs_arcsec(fine)
    assert np.all((ratio > 0.33) & (ratio < 3.0)), ratio


def test_a_window_of_enough_blocks_keeps_error_block_s() -> None:
    pre = scenario_inputs(simulate(kind="pre_mission", duration_s=600.0, sea_state=3, seed=4))
    settings = dataclasses.replace(pre.settings, error_block_s=30.0, motion_terms="none")
    outcome = regress(pre.observations(), settings, pre.gps_epochs())
    assert "standard errors over" not in outcome.message, outcome.message
