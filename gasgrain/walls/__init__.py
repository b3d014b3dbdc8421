r"""Wall models: boundary ratios for the granular phase (docs/physics.md §6).

Every model works in the wall frame with the slip ``v`` of the solids relative to the wall,
the normal stress ``N`` (= the solids pressure at the wall), the wall shear ``S`` (signed like
``v``; the wall force on the flow is ``-S`` along the slip) and the dissipation rate ``D >= 0``
of wall collisions per unit area. The flux of fluctuation energy into the flow is
``Q = S v - D``. The Maxwellian models return ``S/N`` and ``D/(N sqrt(T))`` as functions of
``xi = v / sqrt(T)``; Johnson & Jackson returns dimensional stress and flux.

- :mod:`~gasgrain.walls.bumpy`: bumpy moving boundaries (§6.1, [R]), any slip, optional
  bump friction.
- :mod:`~gasgrain.walls.flat`: flat frictional side walls (§6.2).
- :mod:`~gasgrain.walls.joint`: both at once, one frictional quadrature for the two (the
  2D cell: one copy of the costliest graph in each compiled program).
- ``contact_model`` of the frictional averages (§6.5): ``"translational_only"`` (spin
  neglected; the default for now) or ``"spin_fluctuation"`` (Maxwellian spin fluctuation of
  rotational temperature ``spin_ratio`` x T in the contact velocity).
- :mod:`~gasgrain.walls.johnson_jackson`: Johnson & Jackson (1987) (§6.3, P2 Appendix A).
"""

from . import bumpy as bumpy, flat as flat, johnson_jackson as johnson_jackson
from .bumpy import (
    bump_contact_angle as bump_contact_angle,
    bumpy_wall_ratios as bumpy_wall_ratios,
    dissipation_coefficient as dissipation_coefficient,
    slip_coefficient as slip_coefficient,
)
from ._contact import CONTACT_MODELS as CONTACT_MODELS, contact_spread as contact_spread
from .flat import flat_wall_ratios as flat_wall_ratios
from .joint import bumpy_and_flat_wall_ratios as bumpy_and_flat_wall_ratios
from .johnson_jackson import (
    dilute_a1_coefficient as dilute_a1_coefficient,
    energy_flux as energy_flux,
    shear_stress as shear_stress,
)


__all__ = [
    "bumpy",
    "flat",
    "johnson_jackson",
    "bump_contact_angle",
    "bumpy_wall_ratios",
    "dissipation_coefficient",
    "slip_coefficient",
    "flat_wall_ratios",
    "bumpy_and_flat_wall_ratios",
    "CONTACT_MODELS",
    "contact_spread",
    "dilute_a1_coefficient",
    "energy_flux",
    "shear_stress",
]
