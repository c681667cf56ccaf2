"""The pre-mission state machine on simulated data, through the real regression and database."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from theodolite_comp.config import Settings, load_settings
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import EstimationError
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.method.angles import ARCSEC, to_arcsec
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.procedure.calibration import paired_gps_epochs
from theodolite_comp.procedure.observations import observe_targets, station_track
from theodolite_comp.procedure.pre_mission import (
    Observation,
    PreMission,
    PreMissionClock,
    PreMissionConfig,
    PreMissionWork,
    Start,
    State,
    Tick,
)
from theodolite_comp.procedure.pre_mission_batches import (
    BatchRegressor,
    ObservationBatch,
    rescore_batches,
    sea_state_of_batches,
)
from theodolite_comp.simulation.bag_output import read_truth, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate


def test_premission_accepts_simulated_observations(tmp_path: Path) -> None:
    scenario = simulate(kind="pre_mission", sea_state=2, duration_s=600.0, seed=11)
    bag = tmp_path / "pre"
    write_scenario_bag(scenario, bag)
    truth, _ = read_truth(bag)
    settings = load_settings(bag / "simulation" / "theodolite_comp.yaml")
    data = read_bag_data(bag, need_gps=True)
    track = station_track(data.gps1, data.gps2, data.attitude, settings)
    # Three observation windows of 200 s, as they would arrive on board.
    edges = data.theodolite.stamp_ns[0] + np.arange(4) * 200 * 10**9
    batches = []
    for lo, hi in itertools.pairwise(edges):
        sel = (data.theodolite.stamp_ns >= lo) & (data.theodolite.stamp_ns < hi)
        window = replace(
            data.theodolite,
            **{
                f: getattr(data.theodolite, f)[sel]
                for f in ("stamp_ns", "target_id", "azimuth", "elevation", "frame_id")
            },
        )
        obs = observe_targets(window, data.attitude, track, settings)
        batches.append(
            ObservationBatch(
                obs, data.attitude, paired_gps_epochs(data.gps1, data.gps2, data.attitude)
            )
        )

    now = [0.0]
    with RegressionDatabase(f"sqlite:///{tmp_path / 'r.db'}") as db:

        def extrapolate(ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
            return db.extrapolate(ks, power_on_s).at(ks)

        machine = PreMission(
            PreMissionConfig(
                tolerance_roll=6 * ARCSEC,
                tolerance_pitch=6 * ARCSEC,
                tolerance_heading=6 * ARCSEC,
                warm_up_s=60.0,
                min_samples=500,
            ),
            PreMissionWork(
                regress=BatchRegressor(settings),
                sea_state=sea_state_of_batches,
                extrapolate=extrapolate,
                store=db.store,
                rescore=rescore_batches,
            ),
            PreMissionClock(lambda: now[0], power_on_at=0.0),
        )
        machine.handle(Start())
        for _ in range(100):
            now[0] += 10.0
            if machine.wants_observations and batches:
                machine.handle(Observation(batches.pop(0)))
            else:
                machine.handle(Tick())
            if machine.state in (State.ACCEPTED, State.BLENDED, State.FAILED):
                break
        assert machine.state == State.ACCEPTED, machine.message
        outcome = machine.outcome
        assert outcome is not None
        stored = db.get(outcome.calibration_id)
    # Fewer than three Ks stored: accepted unchecked, and the message says so.
    assert "unchecked" in outcome.message or "no extrapolation" in outcome.message.lower()
    # The mean attitude error over the data (constant bias + settling) is what
    # constant offsets can recover; the periodic part and noise average out.
    injected = np.array(truth["truth"]["mean_error_arcsec"])
    got = to_arcsec([stored.err_roll, stored.err_pitch, stored.err_heading])
    assert np.all(np.abs(got - injected) < 1.0), (got, injected)
    assert stored.samples >= 500 and math.isfinite(stored.rms_azimuth_after)


def test_regressor_names_an_empty_batch_set() -> None:
    settings = Settings((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (), "sqlite://")
    with pytest.raises(EstimationError, match="no usable target observation"):
        BatchRegressor(settings)([])
