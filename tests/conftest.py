"""Strict JAX for every test: float64 (precision matters for FK/IK oracles), rank promotion raises."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
