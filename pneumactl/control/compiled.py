"""One compiled entry to the control laws, so the simulation engine can run whole
blocks of control steps without returning to Python.  It calls the very kernels the
controllers' `step` methods call: the law is the same code either way."""

from __future__ import annotations

from .._jit import njit
from .mrac import mrac_step
from .smc_force import force_smc_step

KIND_MRAC, KIND_FORCE_SMC = 1, 2


@njit(cache=True)
def controller_step(kind, t, dt, meas, prm, force_prm, ref, state, lut_u, lut_a, terms, ref_out):
    if kind == KIND_MRAC:
        return mrac_step(t, dt, meas, prm, force_prm, ref, state, lut_u, lut_a, terms, ref_out)
    return force_smc_step(t, meas, force_prm, ref, lut_u, lut_a, terms, ref_out)
