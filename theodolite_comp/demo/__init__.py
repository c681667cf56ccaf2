"""`theodolite-comp demo`: the whole method on simulated data, end to end (docs/demo.md).

1. a swing-table campaign (sea states 1-5) regressed by the segmented method
   and stored in a regression database (:mod:`.campaign`);
2. a pre-mission calibration by the state machine on a simulated clock,
   checked against the database's Eq. 14 extrapolation (:mod:`.pre_mission`);
3. three mission segments compensated with the calibration in force (:mod:`.mission`);
4. a report in the shape of the paper's Table 1, against the truth, next to
   two reference estimators and the true-bias floor (:mod:`.evaluate`, :mod:`.report`);
5. the figures (:mod:`.plots`).

No math lives here: every step calls the package's own modules, the ones the
command-line tools and the nodes use.
"""

from __future__ import annotations

from theodolite_comp.demo.options import DemoOptions
from theodolite_comp.demo.pipeline import DemoResult, run_demo

__all__ = ["DemoOptions", "DemoResult", "run_demo"]
