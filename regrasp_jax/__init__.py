"""regrasp_jax: minimum-regrasp planning on dense JAX feasibility maps (re-exports only)."""

from regrasp_jax.errors import RegraspInputError

__all__ = ["RegraspInputError"]
