"""Catalogue sweeps: many parts in one cell, each at several layouts (`spec` reads the file, `evaluate` scores a part)."""
