"""The shared kernel: canonical units, the physics-informed candidate library, frames and orbits, the periodic
harmonics of an orbit's phase, and the compile cache of CasADi functions.

A model is a library plus a coefficient vector (:class:`controllers.kernel.library.SindyModel`). Navigation
flies it, identification produces it, the NMPC consumes its coefficients, the recorder logs them. What two
parts of the flight software share lives here, so that neither imports the other.
"""
