"""Fusion weights from two GPS antennas (Eq. 10-12): recovery, uncertainty, fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.frames import attitude_matrix
from theodolite_comp.method.fusion_weights import FallbackRule, estimate_fusion_weights
from theodolite_comp.method.geodesy import (
    Geodetic,
    ecef_to_geodetic,
    enu_to_ecef_rotation,
    geodetic_to_ecef,
)
from theodolite_comp.method.segmented_regression import SegmentEstimates, SegmentFit
from theodolite_comp.method.validation import FloatArray

D = math.radians
C1 = np.array([12.0, 4.0, -1.5])  # CONTRACT example lever arms
C2 = np.array([-18.0, 4.5, 2.0])


def segments(
    p_a: float,
    r_a: float,
    p_e: float,
    r_e: float,
    mean_dap: float = 0.0,
    mean_dar: float = 0.0,
    mean_err_a: float = 0.0,
) -> SegmentEstimates:
    def fit(name: str, v: float) -> SegmentFit:
        return SegmentFit(name, "", "", v, 0.1 * ARCSEC, 100, 0.5, 5 * ARCSEC)

    return SegmentEstimates(
        pitch_a=fit("ErrP_A", p_a),
        roll_a=fit("ErrR_A", r_a),
        pitch_e=fit("ErrP_E", p_e),
        roll_e=fit("ErrR_E", r_e),
        err_heading_initial=mean_err_a,
        heading_estimator="mean",
        eps_roll=0.02,
        eps_pitch=0.02,
        n_samples=1000,
        mean_err_a=mean_err_a,
        mean_dap=mean_dap,
        mean_dar=mean_dar,
        cov_terms=(0.0,) * 9,
    )


def scenario(
    n: int,
    errors: tuple[float, float, float],
    gps_noise: float,
    seed: int,
    roll_amp: float = 5.0,
) -> tuple[Geodetic, Geodetic, Attitude]:
    """Antennas placed so that Eq. 11 with the *true* attitude gives one T (plus noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.2
    R = D(roll_amp) * np.sin(2 * np.pi * t / 9)
    P = D(3.0) * np.sin(2 * np.pi * t / 7 + 1)
    H = D(198.0) + D(1.0) * np.sin(2 * np.pi * t / 30)
    T = geodetic_to_ecef(Geodetic(np.full(n, D(30.0)), D(122.0) + 1e-7 * t, np.full(n, 5.0)))
    m = attitude_matrix(R, P, H)

    def antenna(c: FloatArray) -> Geodetic:
        g = ecef_to_geodetic(T)
        for _ in range(3):  # the local frame is the antenna's own: fixed-point iteration
            enu = (m @ c)[:, [2, 0, 1]]
            G = T - enu_to_ecef_rotation(enu, np.asarray(g.lat), np.asarray(g.lon))
            g = ecef_to_geodetic(G)
        return ecef_to_geodetic(G + rng.normal(0.0, gps_noise, G.shape))

    er, ep, eh = errors
    return antenna(C1), antenna(C2), Attitude(R + er, P + ep, H + eh)


P_A, P_E, R_A, R_E = 10 * ARCSEC, -30 * ARCSEC, -40 * ARCSEC, 60 * ARCSEC
WP, WR = 0.3, 0.7
TRUE = (WR * R_A + (1 - WR) * R_E, WP * P_A + (1 - WP) * P_E, 40 * ARCSEC)


def test_recovers_weights_within_three_sigma() -> None:
    g1, g2, att = scenario(1500, TRUE, 0.001, seed=1, roll_amp=8.0)
    fw = estimate_fusion_weights(
        g1,
        g2,
        att,
        segments(P_A, R_A, P_E, R_E, mean_err_a=TRUE[2]),
        lever_arm_1=C1,
        lever_arm_2=C2,
    )
    assert not fw.fallback, fw.reason
    assert abs(fw.fusion_pitch - WP) < 3 * fw.fusion_pitch_stddev
    assert abs(fw.fusion_roll - WR) < 3 * fw.fusion_roll_stddev
    assert fw.fusion_pitch_stddev < 0.05
    assert fw.rms_disagreement_after < fw.rms_disagreement_before
    assert fw.heading_source == "eq9"
    # The fused errors are Eq. 9 with the estimated weights.
    assert math.isclose(fw.errors.pitch, fw.fusion_pitch * P_A + (1 - fw.fusion_pitch) * P_E)


def test_fixed_heading_is_used() -> None:
    g1, g2, att = scenario(1500, TRUE, 0.001, seed=2, roll_amp=8.0)
    fw = estimate_fusion_weights(
        g1,
        g2,
        att,
        segments(P_A, R_A, P_E, R_E),
        lever_arm_1=C1,
        lever_arm_2=C2,
        err_heading=TRUE[2],
    )
    assert fw.heading_source == "given"
    assert fw.errors.heading == TRUE[2]
    assert not fw.fallback, fw.reason
    assert abs(fw.fusion_pitch - WP) < 3 * fw.fusion_pitch_stddev
    assert abs(fw.fusion_roll - WR) < 3 * fw.fusion_roll_stddev


def test_undetermined_weight_falls_back_with_reason() -> None:
    # ErrP_A = ErrP_E: the pitch weight does not enter Eq. 12 at all.
    g1, g2, att = scenario(300, TRUE, 0.001, seed=3)
    fw = estimate_fusion_weights(
        g1,
        g2,
        att,
        segments(P_A, R_A, P_A, R_E, mean_err_a=TRUE[2]),
        lever_arm_1=C1,
        lever_arm_2=C2,
    )
    assert fw.pitch_fallback
    assert fw.fusion_pitch == 0.5
    assert fw.fusion_pitch_stddev == math.inf
    assert "fusion_pitch: the GPS disagreement does not depend on it" in fw.reason


def test_noisy_gps_falls_back_on_standard_error() -> None:
    # 5 cm GPS over 100 epochs cannot resolve millimetre effects (METHOD.md §5).
    g1, g2, att = scenario(100, TRUE, 0.05, seed=4)
    fw = estimate_fusion_weights(
        g1,
        g2,
        att,
        segments(P_A, R_A, P_E, R_E, mean_err_a=TRUE[2]),
        lever_arm_1=C1,
        lever_arm_2=C2,
        fallback=FallbackRule(max_stddev=0.2),
    )
    assert fw.pitch_fallback
    assert fw.roll_fallback
    assert (fw.fusion_pitch, fw.fusion_roll) == (0.5, 0.5)
    assert "standard error" in fw.reason
    assert "> 0.2" in fw.reason
    assert fw.fusion_pitch_stddev > 0.2


def test_missing_lever_arm_and_bad_input() -> None:
    g1, g2, att = scenario(20, TRUE, 0.001, seed=5)
    seg = segments(P_A, R_A, P_E, R_E)
    with pytest.raises(InputError, match="lever_arm_2: lever arm missing"):
        estimate_fusion_weights(g1, g2, att, seg, lever_arm_1=C1, lever_arm_2=None)
    short = Geodetic(np.asarray(g2.lat)[:10], np.asarray(g2.lon)[:10], np.asarray(g2.h)[:10])
    with pytest.raises(InputError, match="mismatched array shapes"):
        estimate_fusion_weights(g1, short, att, seg, lever_arm_1=C1, lever_arm_2=C2)
    two = Geodetic(np.asarray(g1.lat)[:2], np.asarray(g1.lon)[:2], np.asarray(g1.h)[:2])
    with pytest.raises(InputError, match="at least 3 samples"):
        estimate_fusion_weights(
            two, two, Attitude(0.0, 0.0, 0.0), seg, lever_arm_1=C1, lever_arm_2=C2
        )
    with pytest.raises(InputError, match="fallback"):
        estimate_fusion_weights(
            g1, g2, att, seg, lever_arm_1=C1, lever_arm_2=C2, fallback=FallbackRule(weight=2.0)
        )


@pytest.mark.parametrize("noise_m", [0.001, 0.05])  # weights estimated; weights falling back
def test_kept_results_change_no_bit(monkeypatch: pytest.MonkeyPatch, noise_m: float) -> None:
    """The matrices and Jacobians kept between the solver's calls give the uncached result."""
    from theodolite_comp.method import fusion_weights

    g1, g2, att = scenario(1500, TRUE, noise_m, seed=5, roll_amp=8.0)
    seg = segments(P_A, R_A, P_E, R_E, mean_err_a=TRUE[2])
    kept = estimate_fusion_weights(g1, g2, att, seg, lever_arm_1=C1, lever_arm_2=C2)
    monkeypatch.setattr(fusion_weights, "_KEPT", 0)  # nothing kept: every call computes
    computed = estimate_fusion_weights(g1, g2, att, seg, lever_arm_1=C1, lever_arm_2=C2)
    assert repr(kept) == repr(computed)
    for field in (
        "fusion_pitch",
        "fusion_roll",
        "fusion_pitch_stddev",
        "fusion_roll_stddev",
    ):
        assert getattr(kept, field).hex() == getattr(computed, field).hex(), field
    assert [v.hex() for v in kept.errors] == [v.hex() for v in computed.errors]
