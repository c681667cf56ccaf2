"""theodolite_comp: attitude-error regression and compensation for a shipboard theodolite.

The method (SHENG Lei et al., Opt. Precision Eng. 22(9), 2014) lives in plain
modules that import nothing from ROS; the nodes and the bag tools are thin
adapters around them. See docs/ and docs/design/METHOD.md for the equations.
"""

import os as _os

__version__ = "0.1.0"

# OpenBLAS (numpy's and scipy's) keeps its worker threads spinning for 2^28 cycles, some
# 0.1 s, after each call it ran on several threads: on the shared two-core machine a
# regression burnt more CPU spinning (1 s) than computing the matrix products. 2^4 cycles
# puts them to sleep at once. It only takes effect if set before numpy is first imported
# (importing this package first does), and changes no result: the number of threads and so
# the split of every product stay the same. An OPENBLAS_THREAD_TIMEOUT already set is kept.
_os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")
