"""gasgrain: kinetic theory of collisional granular flows in a viscous gas, in JAX.

Layering, one way: ``closures`` (pointwise constitutive relations) -> ``walls`` (boundary
models) -> ``scenes`` (residuals of steady balances) -> ``solver`` (structured Newton with
implicit differentiation). ``inference`` (a sibling package) builds inverse problems on top.

float64 is switched on at import: steady solves never run silently in float32.
"""

import jax


jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
