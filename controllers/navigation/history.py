"""The navigation filter's record of what a fixed-interval smoother needs (:mod:`controllers.navigation.smoother`)."""

from __future__ import annotations

import numpy as np

from controllers.kernel.library import SindyModel

__all__ = ["FilterHistory"]


class FilterHistory:
    """The filter's record, epoch by epoch, of what a fixed-interval smoother needs (scaled units).

    One entry per :meth:`NavigationFilter.step`: the prior (after the prediction to the fix epoch) and the
    transition matrix Phi of that prediction (the product of the RK4 steps' STMs since the previous epoch),
    the posterior, and the force model. ``linked[k]`` is False where epoch k does not follow from epoch k-1
    by the filter's dynamics: the first epoch, a (re)initialisation, a step without an estimate, and a
    change of force model (:meth:`NavigationFilter.set_force_model` shifts the empirical state). Epochs
    without an estimate have ``valid[k]`` False. Memory: three n x n matrices an epoch (about 2 kB for the
    9-state filter).
    """

    def __init__(self, n_states: int) -> None:
        self.n_states = n_states
        self._nan_vector, self._nan_matrix = np.full(n_states, np.nan), np.full((n_states, n_states), np.nan)
        self._nan_vector.setflags(write=False)  # shared by every entry without an estimate
        self._nan_matrix.setflags(write=False)
        self.identity = np.eye(n_states)
        self.identity.setflags(write=False)
        self.t: list[float] = []
        self.x_prior: list[np.ndarray] = []
        self.p_prior: list[np.ndarray] = []
        self.transition: list[np.ndarray] = []
        self.x: list[np.ndarray] = []
        self.p: list[np.ndarray] = []
        self.linked: list[bool] = []
        self.valid: list[bool] = []
        self.models: list[SindyModel] = []
        self.model_index: list[int] = []

    def __len__(self) -> int:
        return len(self.t)

    def _model_index(self, model: SindyModel) -> int:
        if not self.models or self.models[-1] is not model:
            self.models.append(model)
        return len(self.models) - 1

    def append(
        self,
        t: float,
        prior: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        posterior: tuple[np.ndarray, np.ndarray] | None,
        model: SindyModel,
    ) -> None:
        """Record one epoch; ``prior`` = (x, P, Phi) or None if it does not follow from the last epoch."""
        nan_vector, nan_matrix = self._nan_vector, self._nan_matrix
        linked = prior is not None and bool(self.valid) and self.valid[-1]
        x_prior, p_prior, transition = prior if prior is not None else (nan_vector, nan_matrix, nan_matrix)
        x, p = posterior if posterior is not None else (nan_vector, nan_matrix)
        self.t.append(float(t))
        self.x_prior.append(x_prior)
        self.p_prior.append(p_prior)
        self.transition.append(transition)
        self.x.append(x)
        self.p.append(p)
        self.linked.append(linked)
        self.valid.append(posterior is not None)
        self.model_index.append(self._model_index(model))
