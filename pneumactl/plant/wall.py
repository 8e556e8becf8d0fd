"""A cylinder meeting an environment (ch. III): free space, then a wall at the scenario's
position with its stiffness and damping, and a load cell between rod and wall.

The wall can only push: F_e = k_e (x - x_e) + b_e xdot while x > x_e and that is positive
(ch. III §4, Eq. 39: the environment as a spring of stiffness k_e), nothing before it. The
load cell of the recipe (MLP-25 on `festo-slt20`) measures that contact force, positive in
compression, as `f_ext_n`. Without a scenario [environment] the wall is out of reach.
"""

from __future__ import annotations

from .._jit import kernel
from .base import TRUTH_SIG
from .cylinder import NO_WALL_M, WALL_B, WALL_K, WALL_X, XDOT, X, wall_force
from .cylinder import TRUTH_FIELDS as CYLINDER_TRUTH
from .cylinder import build as build_cylinder
from .cylinder import truth as cylinder_truth

TRUTH_FIELDS = CYLINDER_TRUTH + ("f_ext_n",)


@kernel(TRUTH_SIG)
def truth(t, s, p, cin, out):
    cylinder_truth(t, s, p, cin, out)
    out[8] = -wall_force(s[X], s[XDOT], p[WALL_X], p[WALL_K], p[WALL_B])  # the load cell: the wall's push on the rod, compression positive


def build(rig, substeps: int, options: dict):
    wall = options.get("wall") or (NO_WALL_M, 0.0, 0.0)
    return build_cylinder(rig, substeps, options, truth_kernel=truth, truth_fields=TRUTH_FIELDS, wall=wall,
                          name="wall")
