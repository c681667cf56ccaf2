"""theodolite_comp: attitude-error regression and compensation for a shipboard theodolite.

The method (SHENG Lei et al., Opt. Precision Eng. 22(9), 2014) lives in plain
modules that import nothing from ROS; the nodes and the bag tools are thin
adapters around them. See docs/ and docs/design/METHOD.md for the equations.
"""

__version__ = "0.1.0"
