"""The shared model kernel: canonical units, the physics-informed candidate library, frames and orbits.

A model is a library plus a coefficient vector (:class:`controllers.kernel.library.SindyModel`). Navigation
flies it, identification produces it, the NMPC consumes its coefficients, the recorder logs them.
"""
