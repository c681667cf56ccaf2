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
# One OpenBLAS thread unless the user chose a number: beside other work (a ship's computer,
# a machine reprocessing several bags) each multithreaded product waits for a thread whose
# core is busy. Beside other processes, `regress` on a 2 h bag took 27.4 s with two threads
# and 13.4 s with one, 300 products of 4000 x 22 rows 38 s and 0.8 s; the products' split,
# and so their rounding, may change by an ulp. OpenBLAS reads these three, in this order.
if not any(
    _os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")
):
    _os.environ["OPENBLAS_NUM_THREADS"] = "1"
