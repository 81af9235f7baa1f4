"""Co-simulation master, plant adapter, navigation, recording and the ``orbit-cosim`` CLI.

``cosim.run(scenario, mode=..., plant=...)`` runs a scenario and returns a :class:`cosim.runner.RunResult`.
Heavy modules (CasADi, Rerun) load on first use, so ``import cosim.world.plant`` stays cheap.
"""

__all__ = ["run", "load_scenario"]


def __getattr__(name):
    if name == "run":
        from cosim.runner import run

        return run
    if name == "load_scenario":
        from cosim.config import load_scenario

        return load_scenario
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
