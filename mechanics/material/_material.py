r"""The endochronic-damage model as a 3D finite-strain material (thesis Ch. 5.2–5.3)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError
from mechanics._parameters import EndochronicParameters
from mechanics.material import _kernel
from mechanics.material._spectral import exponents

Form = Literal["consistent", "literal"]
InitialInternalStress = Literal["zero", "elastic"]
DamageMeasure = Literal["isochoric", "total"]

#: Default bulk modulus, as a multiple of the total initial shear modulus (Poisson's ratio
#: 0.4995: nearly incompressible, like the binder-dominated composite).
DEFAULT_BULK_FACTOR = 1000.0


class MaterialError(MechanicsError):
    """Bad input to, or a failed update of, the 3D material (a :class:`MechanicsError`)."""


class EndochronicDamage:
    r"""Finite-strain endochronic-damage material: Ogden elasticity, N yield-surface-free
    endochronic branches with a fading-memory scale function, isotropic damage.

    The incremental procedure of Ch. 5.3 in full tensor form, vectorised over material
    points (numba). :meth:`update` takes the deformation gradient at step n+1 and the state
    at step n, and returns the first Piola–Kirchhoff stress, its consistent algorithmic
    tangent and the state at step n+1; it never modifies its inputs, so a caller (a
    finite-element Newton iteration) can try any trial F from the same state.

    Parameters
    ----------
    parameters : EndochronicParameters
        Material parameters (Tables 5.1, 6.1 or a calibration), moduli in MPa.
    bulk_modulus : float, optional
        :math:`\kappa` of the volumetric energy :math:`U(J) = \frac{\kappa}{2}(J - 1)^2`,
        MPa. Default ``1000 * parameters.total_stiffness`` (nearly incompressible). ``0``
        leaves the volumetric energy out: the isochoric part alone, for a mixed
        (u–p–J) finite-element formulation that adds its own :math:`U(J)`, or for an
        exactly incompressible point whose pressure is a Lagrange multiplier.
    form : {"consistent", "literal"}, default "consistent"
        Where DEV acts on the endochronic branches. ``"consistent"``: on the assembled
        branch stress of Eq. 5.28 (the form that reduces exactly to the uniaxial Eq. 5.39
        that produced Tables 5.1 and 6.1, so calibrated parameters mean the same here).
        ``"literal"``: inside each :math:`\mathbf S^e_{\mathrm{iso},j}` as Eq. 5.20 is
        printed (its uniaxial reduction is :func:`mechanics.material.literal_uniaxial`;
        its tangent is computed by central differences of the update).
    initial_internal_stress : {"zero", "elastic"}, default "zero"
        :math:`\tilde{\mathbf S}_j(0) = \mathbf 0` (the compax convention, DESIGN.md) or
        the driving stress of the branch at :math:`\mathbf F = \mathbf I` (as
        :func:`mechanics.simulate_uniaxial`'s option; identical to ``"zero"`` in the
        literal form, whose driving stress vanishes at the identity).
    damage_measure : {"isochoric", "total"}, default "isochoric"
        The deformation measure :math:`\phi` of the damage and of the reversal rule
        (Eqs 5.13–5.15, 5.34): :math:`|\bar{\mathbf C}|` or, as Eq. 5.14 is printed,
        :math:`|\mathbf C|`. The thesis's model is incompressible, where the two are equal.
        With a volumetric energy they are not: :math:`|\mathbf C| < \sqrt 3` for any
        :math:`J < 1`, so :math:`|\mathbf C|` would damage a virgin point under pressure
        alone, and the cusp of :math:`D` at :math:`\phi^\mathrm{max}` (infinite slope for
        :math:`p < 1`) is reached by volume changes at the level of round-off, which stalls a
        finite-element Newton iteration. :math:`|\bar{\mathbf C}| \ge \sqrt 3` with
        equality only at :math:`\bar{\mathbf C} = \mathbf I`.

    Notes
    -----
    With :math:`J = \det\mathbf F`, :math:`\mathbf C = \mathbf F^T\mathbf F`,
    :math:`\bar{\mathbf C} = J^{-2/3}\mathbf C` and the fictitious Ogden stresses
    :math:`f(\bar{\mathbf C}) = 2\partial\Psi/\partial\bar{\mathbf C}
    = \sum_i \mu_i \bar{\mathbf C}^{\alpha_i/2 - 1}` of the elastic branch (Eq. 5.10,
    :math:`f_e`) and of branch :math:`j` (Eq. 5.21, :math:`f_j`), the thesis-consistent form
    computes, for step :math:`n \to n+1`,

    .. math::
        \phi = |\bar{\mathbf C}| \ (5.14), \quad
        \phi^\mathrm{max}_{n+1} = \max(\phi^\mathrm{max}_n, \phi) \ (5.15), \quad
        D = \tanh^p\frac{\phi^\mathrm{max} - \phi}{m} \ (5.13)

        \Delta z\, f\!\left(z_n + \tfrac{\Delta z}{2}\right) = |\bar{\mathbf C}_{n+1}
        - \bar{\mathbf C}_n| \quad (5.27, 5.33), \qquad z_\mathrm{ref} \text{ by } (5.34)

        \tilde{\mathbf S}_{j,n+1} = \frac{(1 - h_j)\tilde{\mathbf S}_{j,n} + f_j(\bar{\mathbf
        C}_{n+1}) - f_j(\bar{\mathbf C}_n)}{1 + h_j}, \quad h_j = \frac{\Delta z}{2\gamma_j}
        \quad (5.31)

        \mathbf A = f_e + \sum_j \Big[f_j - \frac{1}{\mu_j}\mathrm Df_j[f_j - \tilde{\mathbf
        S}_{j,n+1}]\Big] \quad (5.28, 5.29)

        \mathbf S = (1 - D)\big[J U'(J)\mathbf C^{-1} + J^{-2/3}\operatorname{DEV}\mathbf A
        \big] \quad (5.3, 5.5, 5.6)

    with :math:`\operatorname{DEV}\mathbf X = \mathbf X - \frac13(\mathbf X:\mathbf C)
    \mathbf C^{-1}`, :math:`\mu_j = \sum_i\mu_{ij}\alpha_{ij}/2` (5.24), and
    :math:`\mathrm Df_j[\mathbf Y] = \frac12\bar{\mathbb C}_j:\mathbf Y` the derivative of
    the matrix function (Eq. 5.30: :math:`\bar{\mathbb C}_j = 2\partial f_j/\partial\bar{\mathbf
    C}`). In uniaxial, incompressible, unconfined loading :math:`\mathbf A` is diagonal with
    exactly the components of Eq. 5.39 and the pressure of Eq. 5.40 absorbs the
    :math:`\mathbf C^{-1}` part of DEV, so this form reproduces
    :func:`mechanics.simulate_uniaxial`. At :math:`\mathbf F = \mathbf I`, :math:`\mathbf A`
    is spherical and DEV removes it: the virgin material is stress free for either start of
    :math:`\tilde{\mathbf S}_j`.

    The literal form replaces the driving stress :math:`f_j` of Eq. 5.31 by
    :math:`\mathbf S^e_{\mathrm{iso},j} = J^{-2/3}\operatorname{DEV} f_j` (Eq. 5.20) and adds
    :math:`\mathbf S^e_{\mathrm{iso},j} - \frac{1}{2\mu_j}\bar{\mathbb C}_j :
    (\mathbf S^e_{\mathrm{iso},j} - \tilde{\mathbf S}_j)` with :math:`\bar{\mathbb C}_j =
    2\partial\mathbf S^e_{\mathrm{iso},j}/\partial\mathbf C` (5.28, 5.30). The difference:
    with :math:`\tilde{\mathbf S}_j(0) = 0`, :math:`f_j - \tilde{\mathbf S}_j` starts at
    :math:`\sum_i\mu_{ij}\mathbf I` in the consistent form and is removed by DEV, whereas in
    the literal form DEV removes a term of order :math:`\mu_{ij}\mathbf C^{-1}` from the
    driving stress itself, which the internal variable then forgets at rate
    :math:`1/\gamma_j` and the fourth-order tensor turns into deviatoric stress
    (``docs/material-3d.md``).

    The algorithmic tangent of the consistent form is exact (Daleckii–Krein derivatives of
    the matrix functions, including the second derivative that :math:`\mathrm Df_j[\cdot]`
    contributes, and the dependence of :math:`\Delta z` on :math:`\bar{\mathbf C}_{n+1}`);
    :math:`z_\mathrm{ref}` is piecewise constant and the kink of :math:`D` at
    :math:`\phi = \phi^\mathrm{max}` is taken from the loading side.

    Examples
    --------
    >>> import numpy as np
    >>> from mechanics import presets
    >>> from mechanics.material import EndochronicDamage
    >>> material = EndochronicDamage(presets.load("85-15"))
    >>> state = material.initial_state(1)
    >>> F = np.diag([1.02, 1.02, 0.96])[None]
    >>> P, dPdF, state = material.update(F, state)
    """

    def __init__(
        self,
        parameters: EndochronicParameters,
        *,
        bulk_modulus: float | None = None,
        form: Form = "consistent",
        initial_internal_stress: InitialInternalStress = "zero",
        damage_measure: DamageMeasure = "isochoric",
    ) -> None:
        if not isinstance(parameters, EndochronicParameters):
            raise MaterialError(
                f"parameters: expected mechanics.EndochronicParameters, got "
                f"{type(parameters).__name__}"
            )
        if form not in ("consistent", "literal"):
            raise MaterialError(f"form: expected 'consistent' or 'literal', got {form!r}")
        if initial_internal_stress not in ("zero", "elastic"):
            raise MaterialError(
                f"initial_internal_stress: expected 'zero' or 'elastic', "
                f"got {initial_internal_stress!r}"
            )
        if damage_measure not in ("isochoric", "total"):
            raise MaterialError(
                f"damage_measure: expected 'isochoric' or 'total', got {damage_measure!r}"
            )
        mu = parameters.total_stiffness
        if bulk_modulus is None:
            bulk_modulus = DEFAULT_BULK_FACTOR * mu
        bulk_modulus = float(bulk_modulus)
        if not (np.isfinite(bulk_modulus) and bulk_modulus >= 0.0):
            raise MaterialError(
                f"bulk_modulus: expected a finite modulus >= 0 MPa, got {bulk_modulus}"
            )
        self.parameters = parameters
        self.bulk_modulus = bulk_modulus
        self.form = form
        self.initial_internal_stress = initial_internal_stress
        self.damage_measure = damage_measure
        self.shear_modulus = mu
        self.n_state = _kernel.n_state(parameters.N)
        N, P = parameters.N, parameters.P
        branch_mu = np.array(parameters.branch_mu, dtype=np.float64).reshape(N, P)
        branch_alpha = np.array(parameters.branch_alpha, dtype=np.float64).reshape(N, P)
        self._arguments = (
            np.array(parameters.mu, dtype=np.float64).reshape(1, -1),
            exponents(parameters.alpha).reshape(1, -1),
            branch_mu,
            exponents(branch_alpha),
            1.0 / np.array(parameters.branch_moduli, dtype=np.float64).reshape(N),
            0.5 / np.array(parameters.gamma, dtype=np.float64).reshape(N),
            parameters.c,
            parameters.s,
            parameters.beta_c,
            parameters.beta_s,
            parameters.m,
            parameters.p,
            parameters.damage,
            bulk_modulus,
            damage_measure == "isochoric",
        )
        self._branch_sum = branch_mu.sum(axis=1)

    def __repr__(self) -> str:
        return (
            f"EndochronicDamage(M={self.parameters.M}, N={self.parameters.N}, "
            f"P={self.parameters.P}, bulk_modulus={self.bulk_modulus:g}, form={self.form!r})"
        )

    def initial_state(self, n_points: int) -> np.ndarray:
        """States of ``n_points`` virgin points (:math:`\\mathbf F = \\mathbf I`), shape
        ``(n_points, n_state)``; the layout is documented in ``mechanics.material._kernel``."""
        if int(n_points) != n_points or n_points < 0:
            raise MaterialError(f"n_points: expected a count >= 0, got {n_points!r}")
        state = np.zeros((int(n_points), self.n_state))
        state[:, 0:3] = 1.0  # C-bar = I
        state[:, 6] = state[:, 7] = np.sqrt(3.0)  # phi = phi_max = |I|
        for j, total in enumerate(self._branch_sum):
            off = _kernel.N_HEADER + _kernel.PER_BRANCH * j
            if self.form == "consistent":
                state[:, off + 6 : off + 9] = total  # f_j(I) = sum_i mu_ij I
                if self.initial_internal_stress == "elastic":
                    state[:, off : off + 3] = total
        return state

    def _check(self, F: ArrayLike, state: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        F = np.ascontiguousarray(F, dtype=np.float64)
        if F.ndim != 3 or F.shape[1:] != (3, 3):
            raise MaterialError(f"F: expected shape (n, 3, 3), got {F.shape}")
        state = np.ascontiguousarray(state, dtype=np.float64)
        if state.shape != (F.shape[0], self.n_state):
            raise MaterialError(
                f"state: expected shape ({F.shape[0]}, {self.n_state}) for {F.shape[0]} "
                f"points, got {state.shape}"
            )
        if not np.all(np.isfinite(F)):
            raise MaterialError("F: every component must be finite")
        return F, state

    def update(
        self,
        F: ArrayLike,
        state: ArrayLike,
        *,
        tangent: bool = True,
        reversal: ArrayLike | None = None,
        out: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        r"""Stress, tangent and state after one step to the deformation gradient ``F``.

        Parameters
        ----------
        F : (n, 3, 3) array_like of float
            Deformation gradients at step n+1.
        state : (n, n_state) array_like of float
            States at step n (from :meth:`initial_state` or a previous :meth:`update`);
            not modified.
        tangent : bool, default True
            Also return the tangent (``None`` otherwise: a stress-only update is cheaper).
        reversal : (n,) array_like of int, optional
            Per point, 1 or 0 to impose a reversal of the deformation measure at this step
            or none (Eq. 5.34), -1 to decide it from ``F`` (the default everywhere). The
            reversal rule is a switch: decided afresh at every trial F, a point whose
            :math:`\phi` is nearly stationary can flip between iterations of a
            finite-element Newton solve and the stress jumps with the scale function
            (Eq. 5.27). A solver freezes the decisions within an increment and checks them
            afterwards with :meth:`reversals`.
        out : tuple of ndarray, optional
            ``(P, dPdF, new_state)`` arrays to write the results into (C-contiguous
            float64 of the returned shapes; ``dPdF`` may be None when ``tangent`` is
            False), as a finite-element code reuses them from one iteration to the next.
            Fresh arrays cost the operating system a page fault per 4 KiB on first write,
            which for the tangent (648 bytes a point) is a large part of an update. They
            must not share memory with ``F`` or ``state``.

        Returns
        -------
        P : (n, 3, 3) ndarray
            First Piola–Kirchhoff stress, MPa (tension positive).
        dPdF : (n, 3, 3, 3, 3) ndarray or None
            Consistent algorithmic tangent, ``dPdF[:, i, J, k, L]`` = :math:`\partial
            P_{iJ}/\partial F_{kL}`, MPa.
        new_state : (n, n_state) ndarray
            States at step n+1.

        Raises
        ------
        MaterialError
            For bad shapes, non-finite F, or det F <= 0 at some point.
        """
        F, state = self._check(F, state)
        n = F.shape[0]
        if reversal is None:
            forced = np.empty(0, dtype=np.int8)
        else:
            forced = np.ascontiguousarray(reversal, dtype=np.int8)
            if forced.shape != (n,) or not np.all(np.isin(forced, (-1, 0, 1))):
                raise MaterialError(
                    f"reversal: expected {n} values in -1, 0, 1, got shape {forced.shape}"
                )
        P, dPdF, new_state = self._outputs(n, tangent, out, (F, state))
        kernel = (
            _kernel.update_points if n >= _kernel.PARALLEL_POINTS else _kernel.update_points_serial
        )
        bad = kernel(
            F, state, P, dPdF, new_state, tangent, self.form == "literal", *self._arguments,
            forced,
        )  # fmt: skip
        if bad:
            raise MaterialError(
                f"F: det F <= 0 at {bad} of {n} points (an inverted element); "
                f"try a smaller increment"
            )
        return P, (dPdF if tangent else None), new_state

    def _outputs(self, n: int, tangent: bool, out, inputs) -> tuple[np.ndarray, ...]:
        shapes = ((n, 3, 3), (n, 3, 3, 3, 3) if tangent else (n, 0, 0, 0, 0), (n, self.n_state))
        if out is None:
            return tuple(np.empty(shape) for shape in shapes)
        if not isinstance(out, tuple) or len(out) != 3:
            raise MaterialError("out: expected a tuple (P, dPdF, new_state)")
        arrays = list(out)
        if arrays[1] is None and not tangent:
            arrays[1] = np.empty(shapes[1])
        for name, array, shape in zip(("P", "dPdF", "new_state"), arrays, shapes, strict=True):
            if not (
                isinstance(array, np.ndarray)
                and array.shape == shape
                and array.dtype == np.float64
                and array.flags.c_contiguous
                and array.flags.writeable
            ):
                raise MaterialError(
                    f"out: {name} must be a writeable C-contiguous float64 array of shape {shape}"
                )
            if any(np.shares_memory(array, x) for x in inputs):
                raise MaterialError(f"out: {name} shares memory with F or state")
        return tuple(arrays)

    @staticmethod
    def reversals(state: ArrayLike, new_state: ArrayLike) -> np.ndarray:
        """1 where the step from ``state`` to ``new_state`` reversed the deformation
        measure (Eq. 5.34), else 0: the ``reversal`` argument that reproduces it."""
        old = np.asarray(state)[:, 10]
        new = np.asarray(new_state)[:, 10]
        return (old * new < 0.0).astype(np.int8)

    @staticmethod
    def free_reversals(state: ArrayLike, new_state: ArrayLike) -> np.ndarray:
        r"""1 where the reversal rule (Eq. 5.34) decides freely that the step from
        ``state`` to the deformation of ``new_state`` reverses :math:`\phi`, whatever
        decisions were imposed to compute ``new_state``, else 0.

        The rule depends only on :math:`\phi_{n+1}` and :math:`\bar{\mathbf C}_{n+1}`
        (both in ``new_state``) and on the state at n: a reversal where the deformation has
        changed and :math:`\phi` moved against the sign of its last nonzero increment.
        A solver that froze the decisions during its iterations gets the free ones at the
        solution without another update.
        """
        old = np.asarray(state)
        new = np.asarray(new_state)
        changed = np.any((new[:, :6] - old[:, :6]) ** 2 > 0.0, axis=1)
        moved = np.sign(new[:, 6] - old[:, 6])
        return (changed & (moved * old[:, 10] < 0.0)).astype(np.int8)

    def state_variables(self, state: ArrayLike) -> dict[str, np.ndarray]:
        r"""Named internal variables of each point.

        Returns
        -------
        dict of (n,) ndarray
            ``damage`` :math:`D` (Eq. 5.13), ``intrinsic_time`` :math:`z` (5.33),
            ``z_ref`` (5.34), ``phi`` (5.14, see ``damage_measure``), ``phi_max`` (5.15).
        """
        state = np.asarray(state, dtype=np.float64)
        if state.ndim != 2 or state.shape[1] != self.n_state:
            raise MaterialError(f"state: expected shape (n, {self.n_state}), got {state.shape}")
        return {
            "damage": state[:, 11].copy(),
            "intrinsic_time": state[:, 8].copy(),
            "z_ref": state[:, 9].copy(),
            "phi": state[:, 6].copy(),
            "phi_max": state[:, 7].copy(),
        }
