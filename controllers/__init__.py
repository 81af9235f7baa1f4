"""The flight software: everything that runs on board and sees only measurements.

* ``controllers.kernel``: the shared model kernel (canonical units, the candidate library, frames and orbits);
* ``controllers.navigation``: the navigation filter and the measurement types it consumes;
* ``controllers.identification``: batch SINDy, recursive SINDy and the model-update supervisor;
* ``controllers.control``: the NMPC, its optimal control problem and the compile cache.

Nothing here imports ``cosim`` (the world and the master); ``tests/test_architecture.py`` checks it.
"""
