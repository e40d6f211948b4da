"""Feasibility maps: reference (one definition per constraint), fused (fast kernels), driver, grid, store."""
