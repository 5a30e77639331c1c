"""Fitted constants of the semi-mechanistic law (thesis Tables 3.3-3.4, Eqs 3.24-3.56)."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["LOADINGS", "THESIS_CONSTANTS", "MaterialConstants"]

LOADINGS = ("SC", "DC", "HC")


def _thesis_b() -> dict[str, tuple[float, float, float]]:
    return {"SC": (1.0, 1.0, 1.0), "DC": (1.048, 1.1818, 1.2352), "HC": (1.1701, 2.4002, 2.9376)}


@dataclass(frozen=True)
class MaterialConstants:
    r"""Constants of the material and loading functions of the semi-mechanistic law.

    Defaults are the thesis's values; new values can be fitted to a user's
    single-particle FE curves.

    Attributes
    ----------
    alpha, beta, delta : tuple of 3 floats
        :math:`\alpha_i, \beta_i, \delta_i` of Eq. 3.19 for i = 1, 3, 5 (Table 3.3).
    b : dict
        Loading parameters :math:`b_i^\mathrm{LC}` for "SC", "DC", "HC" (Table 3.4).
    h_max : tuple of 3 floats
        :math:`\bar H_\mathrm{max} = h_0\tanh(h_1\lambda^{h_2})` (Eq. 3.24).
    gamma_h_max : tuple of 2 floats
        :math:`\gamma|_{\bar H_\mathrm{max}} = (R_1+R_2)[\exp(g_0/\lambda^{g_1}) - 1]` (Eq. 3.25).
    q : tuple of 3 floats
        :math:`q = q_0\tanh(q_1\lambda^{q_2})` (Eq. 3.44).
    r : tuple of 2 floats
        :math:`r = \exp(r_0/\lambda^{r_1})` (Eq. 3.45).
    l : tuple of 2 floats
        :math:`l = 1 - 1/(1 + l_0\zeta^{l_1})` (Eq. 3.52).
    Gamma : float
        Density product at the minimum hardness (Eq. 3.33), 0.0593.
    yield_hardness : float
        :math:`\bar H` at first yield, 1.1 (Johnson 1985; Eq. 3.22).
    tau, omega : tuple of 3 floats
        Secondary die contacts, Eqs 3.55-3.56.
    """

    alpha: tuple[float, float, float] = (1.7527, 2.3702, 3.3715)
    beta: tuple[float, float, float] = (0.3540, 0.0411, 0.0634)
    delta: tuple[float, float, float] = (0.2633, 0.5366, 0.4766)
    b: dict[str, tuple[float, float, float]] = field(default_factory=_thesis_b)
    h_max: tuple[float, float, float] = (3.101, 0.6746, 0.0829)
    gamma_h_max: tuple[float, float] = (0.7073, 0.6547)
    q: tuple[float, float, float] = (14.1819, 0.3729, 0.1013)
    r: tuple[float, float] = (1.6199, 0.3232)
    l: tuple[float, float] = (0.1985, 1.0222)
    Gamma: float = 0.0593
    yield_hardness: float = 1.1
    tau: tuple[float, float, float] = (1480.8863, 5.0261e-5, 1.2889)
    omega: tuple[float, float, float] = (5.7775, 0.0159, 0.6146)


THESIS_CONSTANTS = MaterialConstants()
