"""The three nodes over real DDS at ship rates: 200 Hz attitude, 1 kHz theodolite, 2 x 20 Hz GPS.

Both ways a ship runs them — ``theodolite-comp node all`` and one ``theodolite-comp
node X`` per node — are started as commands, with a calibration in force in
their database, and fed a simulated pre-mission scenario in real time. In the
middle of the stream the operator starts a calibration (warm-up 0): it observes,
regresses and stores while the measurements keep coming. Counted: every input
at every node (none lost), every output by status (one per measurement, all
COMPENSATED: the attitude stream is complete), the switch of the outputs from
the stored calibration to the new one, and the values against the offline path.
Once more beside four busy processes (judged by the same counts: a starved node
answers late, never wrongly, never not at all).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from theodolite_comp.method.angles import ARCSEC, angle_difference
from theodolite_comp.method.compensation import COMPENSATED, INVALID, UNCOMPENSATED
from theodolite_comp.nodes.messages import result_in_force
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.series import AttitudeSeries, TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.busy_load import busy_processes
from theodolite_comp.simulation.load_run import (
    LoadRun,
    calibration_in_force,
    load_scenario,
    node_commands,
)

STATUSES = {COMPENSATED: "compensated", UNCOMPENSATED: "uncompensated", INVALID: "invalid"}
FEED_S = 16.0
#: Busy processes beside the nodes in the loaded case (a ship's computer running other
#: programs; the feeder and probe rise above the nodes' priority), and its longer feed.
BUSY = 4
BUSY_EXTRA_S = 8.0


@pytest.mark.parametrize(
    ("deployment", "extrapolation_s", "busy"),
    [("node-all", 0.0, 0), ("separate", 0.01, 0), ("separate", 0.0, BUSY)],
    ids=["node-all", "separate-0.01", f"separate-beside-{BUSY}-busy"],
)
def test_nodes_keep_up_at_ship_rates(
    tmp_path: Path, deployment: str, extrapolation_s: float, busy: int
) -> None:
    # All six targets within 6 s. Extrapolating, the sensors' noise is off: the values are
    # then checked to 1″ (with 1-2″ of attitude noise, extrapolating 10 ms multiplies it by
    # up to 3.6, which test_attitude_extrapolation covers).
    # Beside busy processes the regression takes longer: a longer feed sees its result.
    scenario = load_scenario(
        FEED_S + (BUSY_EXTRA_S if busy else 0.0), dwell_s=1.0, noise=not extrapolation_s
    )
    parameters = (
        [f"compensation_node:max_extrapolation_s:={extrapolation_s}"] if extrapolation_s else []
    )
    # The values are checked against the offline path with the calibration's terms: the feed
    # is shorter than the in-mission estimate's first windows (test_compensation_node and
    # test_in_mission_* cover that path).
    parameters = [*parameters, "in_mission:=false"]
    with (
        busy_processes(busy),
        LoadRun(scenario, tmp_path, node_commands(deployment), parameters=parameters) as run,
    ):
        timeline = run.feed(calibrate_at_s=1.0, calibration=(0.0, 6.0, 1))
        result = run.calibration_result(60.0)
        inputs = run.inputs()
        status = dict(run.probe.nodes["compensation_node"].values)
        codes = run.stop()
    probe, publisher = run.probe, run.publisher

    # Every input taken by every node: nothing lost at 1 kHz, nor during the regression.
    lost = [c for c in inputs if c.dropped]
    assert not lost, f"inputs lost: {lost}"
    assert {c.published for c in inputs if c.input == "theodolite"} == {len(scenario.theodolite)}

    # One output per measurement, each stamp answered once, and all COMPENSATED.
    out = probe.outputs["theodolite/compensated"]
    sent = publisher.stamps_ns("theodolite/angles")
    # Short, the node's own count tells whose loss it is (the node's or the probe's).
    assert len(out) == sent.size and out.duplicates() == 0, (
        f"{len(out)} outputs came for {sent.size} measurements "
        f"(the node counts {status.get('outputs compensated')} compensated, "
        f"{status.get('pending measurements')} pending)"
    )
    assert np.array_equal(np.sort(np.array(out.stamp_ns)), sent)
    counts = out.status_counts(STATUSES)
    why = {k: v for k, v in status.items() if k.startswith(("invalid: ", "not used: "))}
    assert counts == {"compensated": sent.size, "uncompensated": 0, "invalid": 0}, (counts, why)
    assert int(status["outputs compensated"]) == sent.size  # the node's own count agrees
    extrapolated = int(status["outputs extrapolated"])
    waited_out = int(status["outputs after waiting max_wait_s"])
    if extrapolation_s:
        # How many are answered past the latest sample depends on whether the next attitude
        # sample came before the node ran (the machine's speed: 3 948 of 16 001 in a CI
        # run), so the count only shows the mode in use; which measurement the rule answers
        # at once is tested without DDS (test_compensation_node).
        assert 0 < extrapolated <= sent.size, f"{extrapolated} answered past the attitude"
        assert waited_out == 0, f"{waited_out} waited out max_wait_s though extrapolating"
    else:
        assert extrapolated == 0

    # The calibration started mid-stream: accepted, in force for the later outputs.
    assert timeline.calibration_response is not None and timeline.calibration_response.accepted
    assert result is not None and result.decision == "accepted", result
    ids = list(out.calibration_id)
    assert set(ids) <= {run.in_force_id, result.calibration_id}
    switch = ids.index(result.calibration_id) if result.calibration_id in ids else len(ids)
    assert switch < len(ids), "no output under the new calibration before the stream ended"
    assert set(ids[:switch]) == {run.in_force_id} and set(ids[switch:]) == {result.calibration_id}

    # The values: those of the offline path on the same measurements and attitude.
    shift = publisher.stamp_shift_ns
    theo = TheodoliteSeries(
        scenario.theodolite.stamp_ns + shift,
        np.asarray(scenario.theodolite.target_id),
        np.asarray(scenario.theodolite.azimuth),
        np.asarray(scenario.theodolite.elevation),
        np.full(sent.size, "deck"),
    )
    attitude = AttitudeSeries(
        scenario.attitude.stamp_ns + shift,
        np.asarray(scenario.attitude.roll),
        np.asarray(scenario.attitude.pitch),
        np.asarray(scenario.attitude.heading),
        "attitude",
    )
    order = np.argsort(np.array(out.stamp_ns))  # outputs in the measurements' order
    live_ids = np.array(ids)[order]
    azimuth, elevation = np.array(out.azimuth)[order], np.array(out.elevation)[order]
    new = result_in_force(result)
    assert new is not None
    tolerance = 1.0 * ARCSEC if extrapolation_s else 0.01 * ARCSEC
    for calibration in (calibration_in_force(run.in_force_id), new):
        mine = live_ids == calibration.calibration_id
        # Extrapolating, the node may answer past the last attitude sample (the epoch is the
        # stamp plus the calibration's clock offset): offline extrapolates there too.
        offline = compensate_measurements(
            theo,
            attitude,
            calibration,
            # The node's default rate filter: a one-sided fit up to the measurement's bracket.
            CompensationOptions(
                deck_frame_id="deck", max_extrapolation_s=extrapolation_s, rate_filter="causal"
            ),
        )
        diff_a = np.abs(angle_difference(azimuth, offline.result.azimuth))[mine]
        diff_e = np.abs(elevation - offline.result.elevation)[mine]
        assert max(diff_a.max(), diff_e.max()) < tolerance, (diff_a.max(), diff_e.max())
    assert codes == [0] * len(codes), f"exit statuses on SIGINT: {codes}"
