"""The grasp-placement table picture: its layout, and its pixels against the map read independently."""

from __future__ import annotations

import dataclasses
import io
import re
import sys
from pathlib import Path

import numpy as np
import PIL.Image
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_jax.apps import map_picture as mp
from regrasp_jax.maps import types as mtypes

TASKS = Path(__file__).resolve().parent.parent / "scripts" / "tasks"


@pytest.fixture(scope="module")
def fmap(fmap36):
    return fmap36


def _rgb(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[k : k + 2], 16) for k in (1, 3, 5)])


def test_the_layout_labels_every_row_column_and_pair(fmap, model):
    layout = mp.map_table_layout(fmap, model.grasps, model.placements)
    n_grasp, n_place = fmap.shape[:2]
    texts = [t.text for t in layout.texts]
    for i in range(n_grasp):
        assert sum(t.startswith(f"G{i} ") for t in texts) == 1
    for j in range(n_place):
        assert sum(t.startswith(f"P{j}\n") for t in texts) == 1
    assert sum(re.fullmatch(r"[\d.]+%", t) is not None for t in texts) == n_grasp * n_place  # one per pair
    fractions = fmap.grid.mean(axis=(2, 3))
    assert [c.feasible for c in layout.cells] == [bool(f > 0) for f in fractions.ravel()]
    # every known code is in the legend, feasible first
    assert len(layout.swatches) >= len(mtypes.REJECTED_BY_NAMES)
    assert layout.swatches[0][2] == mp.REJECTED_BY_COLOURS[0]
    # nothing is drawn outside the page
    for c in layout.cells:
        assert 0 <= c.x and c.x + mp.CELL_PIXELS <= layout.width
        assert 0 <= c.y and c.y + mp.CELL_PIXELS <= layout.height


def test_a_truncated_table_says_so(fmap):
    layout = mp.map_table_layout(fmap, max_rows=3, max_cols=2)
    assert len(layout.cells) == 6
    assert sum(re.fullmatch(r"[\d.]+%", t.text) is not None for t in layout.texts) == 6
    assert "first 3 × 2" in layout.texts[0].text


def test_cell_pixels_are_the_map_read_cell_by_cell(fmap, model):
    """Inside each pair's frame, pixel (r, c) has the colour of the code at ϑ = c, φ = upwards r.

    The oracle reads ``rejected_by`` with its own index arithmetic (a 36² map is not block-reduced:
    36 < CELL_PIXELS) and the colour table's hex strings, not the picture's code image.
    """
    image = np.asarray(mp.map_table_image(fmap, model.grasps, model.placements)).astype(int)
    layout = mp.map_table_layout(fmap, model.grasps, model.placements)
    n_theta, n_phi = fmap.shape[2:]
    inner = np.arange(3, mp.CELL_PIXELS - 3)  # in from the frame (≤ 2 px)
    fractions = fmap.grid.mean(axis=(2, 3))
    for k, cell in enumerate(layout.cells):
        i, j = divmod(k, fmap.shape[1])
        a = inner * n_theta // mp.CELL_PIXELS  # column → ϑ index
        b = n_phi - 1 - inner * n_phi // mp.CELL_PIXELS  # row (downwards) → φ index (upwards)
        codes = fmap.rejected_by[i, j][np.ix_(a, b)].T  # (rows, cols)
        expected = np.array([_rgb(c) for c in mp.REJECTED_BY_COLOURS])[codes]  # every code is known
        got = image[cell.y + inner][:, cell.x + inner]
        if fractions[i, j] > 0:
            np.testing.assert_allclose(got, expected, atol=1)  # 8-bit rounding
        else:
            # greyed (45 % white) under the hatching: every pixel not on a hatch line
            grey = np.round(255 * (0.55 * expected / 255 + 0.45))
            hatch = np.all(got == _rgb(mp.NO_FEASIBLE_EDGE), axis=-1)
            assert 0.05 < hatch.mean() < 0.3
            np.testing.assert_allclose(got[~hatch], grey[~hatch], atol=1)


def test_png_round_trips(fmap):
    image = mp.map_table_image(fmap)
    decoded = PIL.Image.open(io.BytesIO(mp.png(image)))
    assert decoded.size == image.size
    np.testing.assert_array_equal(np.asarray(decoded.convert("RGB")), np.asarray(image))


def test_a_map_with_no_feasible_cell_draws(fmap):
    blocked = dataclasses.replace(fmap, rejected_by=np.full_like(fmap.rejected_by, mtypes.IK))
    layout = mp.map_table_layout(blocked)
    assert not any(c.feasible for c in layout.cells)
    assert mp.map_table_image(blocked).size == (layout.width, layout.height)


def test_every_code_has_its_own_colour():
    assert len(mp.REJECTED_BY_COLOURS) == len(mtypes.REJECTED_BY_NAMES)
    assert len(set(mp.REJECTED_BY_COLOURS) | {mp.UNKNOWN_CODE_COLOUR}) == len(mp.REJECTED_BY_COLOURS) + 1


def test_an_unknown_code_gets_a_colour(fmap):
    newer = dataclasses.replace(fmap, rejected_by=np.full_like(fmap.rejected_by, 14))
    assert len(mp.map_colours(newer)) == 15
    assert mp.code_name(14) == "code 14"
    assert mp.map_table_image(newer).size[0] > 0


def test_drawing_the_table_needs_no_matplotlib(fmap):
    """`regrasp map` draws this picture on every run: it must not pay matplotlib's import."""
    if "matplotlib" in sys.modules:  # another test imported it: check the module's own imports
        source = Path(mp.__file__).read_text()
        assert "import matplotlib" not in source and "from matplotlib" not in source
    else:
        mp.map_table_image(fmap)
        assert "matplotlib" not in sys.modules


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 200),
    st.integers(1, 200),
    st.integers(2, 60),
    st.integers(0, 2**32 - 1),
)
def test_reduce_codes_keeps_every_feasible_block(n_theta, n_phi, max_pixels, seed):
    """A block is feasible iff one of its cells is, else its most frequent rejection code."""
    rng = np.random.default_rng(seed)
    codes = rng.choice(
        np.arange(6, dtype=np.uint8), size=(n_theta, n_phi), p=[0.05, 0.3, 0.2, 0.2, 0.15, 0.1]
    )
    out = mp.reduce_codes(codes, max_pixels)
    assert out.shape[0] <= max_pixels and out.shape[1] <= max_pixels
    fa, fb = -(-n_theta // max_pixels), -(-n_phi // max_pixels)  # cells per block along ϑ, φ
    assert out.shape == (-(-n_theta // fa), -(-n_phi // fb))
    for r in range(out.shape[0]):
        for c in range(out.shape[1]):
            block = codes[r * fa : (r + 1) * fa, c * fb : (c + 1) * fb]
            assert (out[r, c] == 0) == (block == 0).any()
            assert out[r, c] in block
            if block.shape == (fa, fb) and out[r, c] != 0:  # a whole block: its most frequent code
                counts = np.bincount(block.ravel(), minlength=6)
                assert counts[out[r, c]] == counts[1:].max()
