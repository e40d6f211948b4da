"""Write the built-in parts (`regrasp_jax.geometry.parts`) as the STL files shipped in the package.

Run after changing a part: ``python scripts/make_parts.py``; tests/test_parts.py checks that the
shipped files equal what the code builds, byte for byte.
"""

from __future__ import annotations

from regrasp_jax.geometry.mesh import mesh_stl_bytes
from regrasp_jax.geometry.parts import BUILTIN_PARTS, builtin_part
from regrasp_jax.resources import parts_dir


def main() -> None:
    """Write every built-in part's STL into the package data."""
    folder = parts_dir()
    for name in BUILTIN_PARTS:
        path = folder / f"{name}.stl"
        path.write_bytes(mesh_stl_bytes(builtin_part(name)))
        print(path)


if __name__ == "__main__":
    main()
