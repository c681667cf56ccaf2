"""The method: the paper's equations as plain numpy/scipy/pymap3d functions.

Frames and angles (Eq. 1-3), partials and the error model (Eq. 4-6),
residuals, the segmented dual regression (Eq. 7-9), fusion weights from two
antennas (Eq. 10-12), sea state (Eq. 13), extrapolation (Eq. 14),
compensation (Eq. 6, 16), target sectors, and the joint regressions beside
the paper's. Nothing here imports ROS, bags or the database (checked by
import-linter, ``.importlinter``).
"""
