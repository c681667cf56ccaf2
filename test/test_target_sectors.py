"""Target-sector planner (METHOD.md §7a)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.method.partials import attitude_partials
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.segmented_regression import SegmentOptions, fit_segments
from theodolite_comp.method.target_sectors import plan_target_sectors

D = math.radians


def test_level_deck_elevation_partials_closed_form() -> None:
    """Level deck: dER = -sin A, so |dER| <= 0.02 within asin(0.02) = 1.146° of 0° and 180°."""
    plan = plan_target_sectors(0.0, 0.0, elevations=(D(10.0),), azimuth_step=D(0.25))
    sectors = plan.for_partial("dER")
    assert len(sectors) == 2
    bow = next(s for s in sectors if s.contains(0.0))
    stern = next(s for s in sectors if s.contains(math.pi))
    assert bow.azimuth_end < bow.azimuth_start  # wraps through the bow line
    assert math.isclose(math.degrees(bow.azimuth_start), 359.0)
    assert math.isclose(math.degrees(bow.azimuth_end), 1.0)
    assert math.isclose(math.degrees(stern.width), 2.0)
    assert math.isclose(bow.leverage, 1.0, abs_tol=1e-3)  # |dEP| = |cos A| ≈ 1 there


def test_horizon_is_a_full_circle_for_azimuth_partials() -> None:
    plan = plan_target_sectors(0.0, 0.0, elevations=(0.0,))
    (s,) = plan.for_partial("dAR")
    assert s.full_circle
    assert s.leverage < 1e-12  # but useless: dAP vanishes there too


def test_sector_edges_match_the_partials() -> None:
    plan = plan_target_sectors(D(3.0), D(-3.0))
    step = plan.azimuth_step
    for s in plan.sectors:
        if s.full_circle:
            continue
        name = {"dAR": "dar", "dAP": "dap", "dER": "der", "dEP": "dep"}[s.partial]
        eps = plan.eps_roll if s.partial in ("dAR", "dER") else plan.eps_pitch
        inside = attitude_partials(
            np.array([s.azimuth_start, s.azimuth_end]), s.elevation, plan.roll, plan.pitch
        )
        outside = attitude_partials(
            np.array([s.azimuth_start - step, s.azimuth_end + step]) % (2 * math.pi),
            s.elevation,
            plan.roll,
            plan.pitch,
        )
        assert np.all(np.abs(getattr(inside, name)) <= eps)
        assert np.all(np.abs(getattr(outside, name)) > eps)


def test_planned_sectors_fill_the_segments() -> None:
    """Targets placed in the planned sectors give every segment of Eq. 8 its samples."""
    R, P = D(1.0), D(-1.0)
    plan = plan_target_sectors(R, P)
    A, E = [], []
    for s in plan.sectors:
        if s.leverage > 0.2 and not s.full_circle:
            mid = (s.azimuth_start + 0.5 * s.width) % (2 * math.pi)
            A += [mid] * 3
            E += [s.elevation] * 3
    n = len(A)
    obs = Observations(
        A=np.array(A), E=np.array(E), R=R, P=P, H=0.0, err_a=np.zeros(n), err_e=np.zeros(n)
    )
    seg = fit_segments(obs, SegmentOptions(min_samples=5))
    assert min(f.n_samples for f in (seg.pitch_a, seg.roll_a, seg.pitch_e, seg.roll_e)) >= 5


def test_describe_is_readable() -> None:
    text = plan_target_sectors(0.0, 0.0).describe("dEP")
    assert text.startswith("|dEP| <= 0.02 (fills ErrR_E): E=-5.0°: A 89.0°-91.0°")


def test_bad_planner_input() -> None:
    with pytest.raises(InputError, match="eps_pitch"):
        plan_target_sectors(0.0, 0.0, eps_pitch=0.0)
    with pytest.raises(InputError, match="roll"):
        plan_target_sectors(3.0, 0.0)
