"""FElupe material interface around a compax material update (one update per iterate)."""

from __future__ import annotations

import time

import felupe as fem
import numpy as np

__all__ = ["MaterialAdapter"]


class MaterialAdapter:
    r"""A path-dependent compax material as a FElupe :class:`felupe.Material`.

    FElupe evaluates, per Newton iterate, the stress ``gradient([F, ζ_n])`` and then the
    tangent ``hessian([F, ζ_n])`` at the same deformation gradient, with arrays shaped
    ``(3, 3, q, c)`` (quadrature point ``q``, cell ``c``) and state variables
    ``(n_state, q, c)``. The compax protocol computes both in one call,
    ``P, dPdF, ζ_{n+1} = material.update(F, ζ_n)`` on ``(n, 3, 3)`` arrays, so the
    adapter calls it once and serves the tangent from a one-entry cache keyed on the
    values of ``F`` and ``ζ_n``. FElupe keeps the returned trial state and accepts it as
    the new state only after an increment has converged.

    Parameters
    ----------
    material
        Object with ``n_state`` and ``update(F, state) -> (P, dPdF, new_state)``.

    Attributes
    ----------
    umat : felupe.Material
        The FElupe material to pass to a solid body.
    n_updates : int
        Calls of ``material.update`` so far.
    update_seconds : float
        Wall time spent in ``material.update`` (layout changes included).
    """

    def __init__(self, material):
        self.material = material
        self.umat = fem.Material(self._stress, self._elasticity, nstatevars=material.n_state)
        self.n_updates = 0
        self.update_seconds = 0.0
        #: Whether the material takes switch decisions that a solver can freeze
        #: (``update(..., reversal=...)`` and ``reversals(state, new_state)``).
        self.switching = hasattr(material, "reversals")
        #: Reversal decisions imposed on the points (Eq. 5.34), or None to decide from F.
        self.reversal = None
        self._key = None
        self._value = None

    def _evaluate(self, F: np.ndarray, statevars: np.ndarray):
        key = self._key
        if not (
            key is not None
            and np.array_equal(key[0], F)
            and np.array_equal(key[1], statevars)
            and key[2] is self.reversal
        ):
            start = time.perf_counter()
            shape = F.shape[2:]
            frozen = {} if self.reversal is None else {"reversal": self.reversal}
            P, dPdF, new_state = self.material.update(
                np.ascontiguousarray(F.reshape(3, 3, -1).transpose(2, 0, 1)),
                np.ascontiguousarray(statevars.reshape(statevars.shape[0], -1).T),
                **frozen,
            )
            self._value = (
                np.ascontiguousarray(P.transpose(1, 2, 0)).reshape(3, 3, *shape),
                np.ascontiguousarray(dPdF.transpose(1, 2, 3, 4, 0)).reshape(3, 3, 3, 3, *shape),
                np.ascontiguousarray(new_state.T).reshape(statevars.shape),
            )
            self._key = (F.copy(), statevars.copy(), self.reversal)
            self.n_updates += 1
            self.update_seconds += time.perf_counter() - start
        return self._value

    def reversals(self, F: np.ndarray, statevars: np.ndarray) -> np.ndarray:
        """The reversal decisions of Eq. 5.34 that the material takes freely at ``F``
        (shape ``(3, 3, q, c)``) from ``statevars``, one int8 per point."""
        state = np.ascontiguousarray(statevars.reshape(statevars.shape[0], -1).T)
        _, _, new_state = self.material.update(
            np.ascontiguousarray(F.reshape(3, 3, -1).transpose(2, 0, 1)), state, tangent=False
        )
        return self.material.reversals(state, new_state)

    def free_reversals(self, F: np.ndarray, statevars: np.ndarray) -> np.ndarray:
        """:meth:`reversals`, from the last update when it was at ``F`` and ``statevars``
        (the residual of a converged Newton iteration was): no extra update then."""
        key = self._key
        if not (
            self.switching
            and key is not None
            and np.array_equal(key[0], F)
            and np.array_equal(key[1], statevars)
        ):
            return self.reversals(F, statevars)
        new_state = self._value[2]
        return self.material.free_reversals(
            statevars.reshape(statevars.shape[0], -1).T,
            new_state.reshape(new_state.shape[0], -1).T,
        )

    def _stress(self, x):
        P, _, new_state = self._evaluate(x[0], x[-1])
        # FElupe adds the pressure term in place; hand out a copy, keep the cache intact
        return [P.copy(), new_state]

    def _elasticity(self, x):
        _, dPdF, _ = self._evaluate(x[0], x[-1])
        return [dPdF.copy()]
