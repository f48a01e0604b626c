"""The point-mass walker with a bisecting upper body (SPEC section 2; docs/pointmass.md).

    params   Table I / Table II from sim/config/pointmass.toml
    model    stance-phase equations of motion, energies, heel-strike impact map
    stepmap  one step from the state just after heel strike to the next
    cycle    Newton fixed point, Floquet multipliers, gait figures
    basin    cell-mapping basin of attraction, uniform relative error
    sweeps   continuation in a parameter, attractors and the k sweep
    match    k and gamma for a changed body at a target step length and time
"""
from maxloop.sim.pointmass.params import PointMassParams, ReferenceCycle, load_params, load_reference_cycle

__all__ = ["PointMassParams", "ReferenceCycle", "load_params", "load_reference_cycle"]
