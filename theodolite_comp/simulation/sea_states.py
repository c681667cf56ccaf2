"""Sea states 1-5: the cited wave table and the ship-response assumption.

Sources (cited; the numbers below are theirs):

* **Wave height ranges and names**: the WMO sea state code (WMO Manual on
  Codes, code table 3700, which adopts the wind-sea part of the Douglas scale),
  as printed e.g. in E. C. Tupper, *Introduction to Naval Architecture*,
  Butterworth-Heinemann, Table 5.4 "Sea state code".
* **Significant wave height and modal (peak) wave period per sea state**:
  S. L. Bales, "Designing ships to the natural environment", *Naval Engineers
  Journal* 95(2), 1983, pp. 31-40: table "Open ocean annual sea state
  occurrences", North Atlantic rows: mean H1/3, the modal period's
  5 %-95 % range and its most probable value. (Reproduced in many seakeeping
  texts; a copy: https://club.imarine.cn/shiptec/37723.html.)

  ======  ===============  =======  ==============  ==============
  state   WMO H1/3 range   Bales    Bales Tp range  Bales Tp most
          (m)              H1/3 (m) (s, 5-95 %)     probable (s)
  ======  ===============  =======  ==============  ==============
  1       0 - 0.1          0.05     (none given)    (none given)
  2       0.1 - 0.5        0.3      3.3 - 12.8      7.5
  3       0.5 - 1.25       0.88     5.0 - 14.8      7.5
  4       1.25 - 2.5       1.88     6.1 - 15.2      8.8
  5       2.5 - 4.0        3.25     8.3 - 15.5      9.7
  ======  ===============  =======  ==============  ==============

What is **assumed** (not from a source; every number is a field of
:class:`ShipResponse` and can be changed):

1. Sea state 1: Bales lumps states 0-1 and gives no period. We take the
   periods of sea state 2 (most probable 7.5 s, short component 3.3 s).
2. The wave slope that drives the ship is the steepness of a regular wave of
   height H1/3 at the modal period in deep water:
   ``θ_w = π·H1/3 / λ`` with ``λ = g·Tp² / (2π)``, i.e. ``θ_w = 2π²·H1/3 / (g·Tp²)``.
3. Ship response, quasi-static: significant roll amplitude ``a_R = 1.0·θ_w``
   (a beam-sea response of a ship not at resonance; stabilised ships roll
   less, unstabilised ones at resonance more), pitch ``a_P = 0.5·θ_w`` (pitch
   of a ship whose length is comparable to the wavelength, 88-147 m here, is
   attenuated), yaw ``0.3·θ_w``, heave ``1.0·H1/3/2``.
4. Frequency content: roll 80 % of ``a_R`` at the ship's natural roll period
   and 20 % at the modal wave period; pitch 80 % of ``a_P`` at the modal
   period and 20 % at Bales's 5 % (shortest) modal period; yaw and heave at
   the modal period. The natural roll period is 10 s: the IMO Intact
   Stability Code (2008) weather-criterion formula ``T = 2·C·B/√GM`` with
   ``C = 0.373 + 0.023·B/d - 0.043·L/100`` gives 10.1 s for a 100 m survey
   ship of beam B = 15 m, draught d = 5 m and GM = 1.4 m.
5. The swing table reproduces the same roll and pitch components as pure
   sinusoids (a two-axis table: no yaw, no heave).

Resulting amplitudes (degrees) and the nominal Ks of Eq. 13 (the dominant
swing is the roll at 10 s, so ``Ks = (a_R + a_P)·exp(-10/60)``):

  ======  ======  ======  ======
  state   a_R     a_P     Ks
  ======  ======  ======  ======
  1       0.10    0.05    0.13
  2       0.62    0.31    0.78
  3       1.80    0.90    2.29
  4       2.80    1.40    3.55
  5       3.98    1.99    5.05
  ======  ======  ======  ======

The paper reports Ks = 0.76 on its ship "at about sea state 1"; with the
assumptions above that value falls at our sea state 2: the real sea carried
swell that sea-state codes for wind sea do not describe. The biases this
simulator injects depend on Ks, not on the sea-state number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from theodolite_comp.errors import InputError

#: Standard gravity, m/s² (deep-water dispersion λ = g·T²/2π).
GRAVITY: float = 9.80665

#: Sea states the simulator models.
SEA_STATES: tuple[int, ...] = (1, 2, 3, 4, 5)


@dataclass(frozen=True)
class SeaStateRow:
    """One row of the cited wave table.

    Attributes:
        code: WMO sea state code.
        description: WMO name.
        wave_height_range_m: WMO H1/3 range, m.
        significant_wave_height_m: Bales (1983) mean H1/3, North Atlantic, m.
        modal_period_range_s: Bales 5 %-95 % modal period range, s (sea state 1:
            assumed, see the module docstring).
        modal_period_s: Bales most probable modal period, s (sea state 1: assumed).
        periods_assumed: True where Bales gives no period (sea state 1).
    """

    code: int
    description: str
    wave_height_range_m: tuple[float, float]
    significant_wave_height_m: float
    modal_period_range_s: tuple[float, float]
    modal_period_s: float
    periods_assumed: bool = False

    @property
    def wave_slope(self) -> float:
        """Steepness ``π·H1/3/λ`` of a regular wave of H1/3 at the modal period, rad."""
        wavelength = GRAVITY * self.modal_period_s**2 / (2.0 * math.pi)
        return math.pi * self.significant_wave_height_m / wavelength


#: WMO code 3700 (names, height ranges) and Bales (1983) North Atlantic (H1/3, Tp).
SEA_STATE_TABLE: dict[int, SeaStateRow] = {
    1: SeaStateRow(1, "Calm (rippled)", (0.0, 0.1), 0.05, (3.3, 12.8), 7.5, periods_assumed=True),
    2: SeaStateRow(2, "Smooth (wavelets)", (0.1, 0.5), 0.3, (3.3, 12.8), 7.5),
    3: SeaStateRow(3, "Slight", (0.5, 1.25), 0.88, (5.0, 14.8), 7.5),
    4: SeaStateRow(4, "Moderate", (1.25, 2.5), 1.88, (6.1, 15.2), 8.8),
    5: SeaStateRow(5, "Rough", (2.5, 4.0), 3.25, (8.3, 15.5), 9.7),
}


@dataclass(frozen=True)
class ShipResponse:
    """The assumed ship response to a sea state (module docstring, items 2-4).

    Attributes:
        roll_natural_period_s: Natural roll period, s.
        roll_gain: Significant roll amplitude per rad of wave slope.
        pitch_gain: Significant pitch amplitude per rad of wave slope.
        yaw_gain: Yaw amplitude per rad of wave slope.
        heave_gain: Heave amplitude per metre of H1/3/2.
        main_share: Fraction of the roll (pitch) amplitude in its main component.
    """

    roll_natural_period_s: float = 10.0
    roll_gain: float = 1.0
    pitch_gain: float = 0.5
    yaw_gain: float = 0.3
    heave_gain: float = 1.0
    main_share: float = 0.8

    def __post_init__(self) -> None:
        """Check the values."""
        for name in ("roll_natural_period_s", "roll_gain", "pitch_gain", "yaw_gain", "heave_gain"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise InputError(
                    f"ShipResponse.{name}: expected a finite number >= 0, got {value!r}"
                )
        if self.roll_natural_period_s <= 0.0:
            raise InputError("ShipResponse.roll_natural_period_s: expected a period > 0 s")
        if not 0.0 <= self.main_share <= 1.0:
            raise InputError(f"ShipResponse.main_share: expected [0, 1], got {self.main_share!r}")


@dataclass(frozen=True)
class Component:
    """One sinusoid ``amplitude·sin(2π·t/period + phase)``.

    Attributes:
        amplitude: Rad for angles, m for heave.
        period_s: Period, s (> 0).
    """

    amplitude: float
    period_s: float


@dataclass(frozen=True)
class MotionSpec:
    """The frequency content of a sea state's ship motion (phases are drawn per scenario).

    Attributes:
        sea_state: WMO code.
        roll: Roll components, rad.
        pitch: Pitch components, rad.
        yaw: Yaw (heading oscillation) components, rad.
        heave: Heave components, m.
    """

    sea_state: int
    roll: tuple[Component, ...]
    pitch: tuple[Component, ...]
    yaw: tuple[Component, ...]
    heave: tuple[Component, ...]

    @property
    def roll_amplitude(self) -> float:
        """Significant roll amplitude ``a_R`` (sum of the component amplitudes), rad."""
        return sum(c.amplitude for c in self.roll)

    @property
    def pitch_amplitude(self) -> float:
        """Significant pitch amplitude ``a_P``, rad."""
        return sum(c.amplitude for c in self.pitch)

    @property
    def dominant_period_s(self) -> float:
        """Period of the largest roll or pitch component, s (the T_per of Eq. 13)."""
        return max(self.roll + self.pitch, key=lambda c: c.amplitude).period_s

    @property
    def nominal_ks(self) -> float:
        """Eq. 13 of this motion: ``(a_R + a_P)·exp(-T/60)`` in degrees, T the dominant period."""
        amplitude_deg = math.degrees(self.roll_amplitude + self.pitch_amplitude)
        return amplitude_deg * math.exp(-self.dominant_period_s / 60.0)


def sea_state_row(sea_state: int) -> SeaStateRow:
    """The cited table's row of a sea state.

    Raises:
        InputError: not one of 1-5.
    """
    if isinstance(sea_state, bool) or not isinstance(sea_state, int) or sea_state not in SEA_STATES:
        raise InputError(f"sea_state: expected an integer 1-5 (WMO code), got {sea_state!r}")
    return SEA_STATE_TABLE[sea_state]


def motion_spec(sea_state: int, response: ShipResponse | None = None) -> MotionSpec:
    """Ship-motion components of a sea state under the stated response assumption.

    Args:
        sea_state: WMO code 1-5.
        response: The ship response; default :class:`ShipResponse`.

    Returns:
        Roll, pitch, yaw and heave components.

    Raises:
        InputError: unknown sea state.
    """
    row = sea_state_row(sea_state)
    resp = response or ShipResponse()
    slope = row.wave_slope
    a_r, a_p = resp.roll_gain * slope, resp.pitch_gain * slope
    main, rest = resp.main_share, 1.0 - resp.main_share
    tp, t_short = row.modal_period_s, row.modal_period_range_s[0]
    return MotionSpec(
        sea_state=sea_state,
        roll=(Component(main * a_r, resp.roll_natural_period_s), Component(rest * a_r, tp)),
        pitch=(Component(main * a_p, tp), Component(rest * a_p, t_short)),
        yaw=(Component(resp.yaw_gain * slope, tp),),
        heave=(Component(resp.heave_gain * 0.5 * row.significant_wave_height_m, tp),),
    )
