"""One simulated run, through the offline tools' own path: scenario → rosbag2 → arrays.

The demo does not feed the estimators from memory: every scenario is written
as a rosbag2 with its parameter file (:func:`write_scenario_bag`), read back
with :func:`read_bag_data` and configured with :func:`load_settings`, exactly
as ``theodolite-comp regress`` and ``compensate`` would. The in-memory
:class:`Scenario` is kept alongside for its truth only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from theodolite_comp.config import Settings, load_settings
from theodolite_comp.errors import TheodoliteCompError
from theodolite_comp.io.bag_reading import BagData, read_bag_data
from theodolite_comp.procedure.series import AttitudeSeries, FixSeries, TheodoliteSeries
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import Scenario, simulate

NS = 1_000_000_000


@dataclass(frozen=True)
class SimulatedRun:
    """A scenario, its bag, what the offline tools read from it and its settings.

    Attributes:
        name: Run name (also the bag's directory name and the database run).
        scenario: The simulated scenario (its truth is what residuals are measured against).
        bag: The rosbag2 directory.
        data: The bag's topics as arrays (:func:`read_bag_data`).
        settings: The bag's parameter file (lever arms, targets, thresholds).
    """

    name: str
    scenario: Scenario
    bag: Path
    data: BagData
    settings: Settings

    @property
    def start_ns(self) -> int:
        """The first attitude stamp (the run's time origin), ns."""
        return int(self.scenario.attitude.stamp_ns[0])

    def seconds(self, stamp_ns: np.ndarray) -> np.ndarray:
        """Stamps as seconds from the run's start."""
        return np.asarray((stamp_ns - self.start_ns).astype(np.float64) / NS)


def simulate_run(name: str, bag_dir: Path, **config: Any) -> SimulatedRun:
    """Simulate a scenario, write it as ``bag_dir/name`` and read it back.

    Raises:
        TheodoliteCompError: the bag does not give back the scenario's measurements.
    """
    scenario = simulate(**config)
    bag = bag_dir / name
    write_scenario_bag(scenario, bag)
    data = read_bag_data(bag, need_gps=True)
    settings = load_settings(bag / TRUTH_DIR / PARAMETERS_FILE)
    if not np.array_equal(data.theodolite.stamp_ns, scenario.theodolite.stamp_ns):
        msg = f"{bag}: the bag's theodolite measurements are not the scenario's (order or count)"
        raise TheodoliteCompError(msg)
    return SimulatedRun(name, scenario, bag, data, settings)


def _window(stamp_ns: np.ndarray, lo_ns: int, hi_ns: int) -> np.ndarray:
    return np.asarray((stamp_ns >= lo_ns) & (stamp_ns < hi_ns))


def theodolite_window(series: TheodoliteSeries, lo_ns: int, hi_ns: int) -> TheodoliteSeries:
    """The measurements stamped in [lo_ns, hi_ns)."""
    sel = _window(series.stamp_ns, lo_ns, hi_ns)
    return replace(
        series,
        **{
            f: getattr(series, f)[sel]
            for f in ("stamp_ns", "target_id", "azimuth", "elevation", "frame_id")
        },
    )


def attitude_window(series: AttitudeSeries, lo_ns: int, hi_ns: int) -> AttitudeSeries:
    """The attitude samples stamped in [lo_ns, hi_ns)."""
    sel = _window(series.stamp_ns, lo_ns, hi_ns)
    return replace(
        series, **{f: getattr(series, f)[sel] for f in ("stamp_ns", "roll", "pitch", "heading")}
    )


def fix_window(series: FixSeries | None, lo_ns: int, hi_ns: int) -> FixSeries | None:
    """The GPS fixes stamped in [lo_ns, hi_ns) (None stays None)."""
    if series is None:
        return None
    sel = _window(series.stamp_ns, lo_ns, hi_ns)
    return replace(
        series,
        **{
            f: getattr(series, f)[sel]
            for f in ("stamp_ns", "latitude", "longitude", "altitude", "covariance", "status")
        },
    )
