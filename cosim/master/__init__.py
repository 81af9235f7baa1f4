"""The master: the dynamics process that runs a mission's phases and tells its listeners.

- :mod:`cosim.master.assembly` (with the central body's half, :mod:`cosim.master.bodies`): a validated scenario in,
  each phase's and each mode's objects out;
- :mod:`cosim.master.feasibility`: a run no controller can fly is refused before it flies;
- :mod:`cosim.master.loop`: commissioning and the operations phase, step by step;
- :mod:`cosim.master.step`: one record per control step, and the listeners that receive it;
- :mod:`cosim.master.bound`: the delta-v lower bound each step carries;
- :mod:`cosim.master.workers`: the modes side by side, one process each;
- :mod:`cosim.master.signals`: SIGINT, SIGTERM and SIGHUP over a run's whole life.

The master never imports :mod:`cosim.outputs`: the series, the recorder and the console listen to its records.
"""
