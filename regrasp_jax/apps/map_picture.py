"""The grasp-placement table picture (the paper's Figure 5) and the map's colours, without matplotlib.

`regrasp map` writes this picture on every run, so it is drawn straight into pixels with Pillow:
importing matplotlib and laying out some 80 text artists took 1.2 s of a 3.4 s warm map, drawing it
here takes a few tens of milliseconds. `apps.viz` (matplotlib, for notebooks and the plan pictures)
shows the same image and reads its colours from here, so every picture reads the same way.
"""

from __future__ import annotations

import functools
import importlib.util
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import PIL.Image
import PIL.ImageDraw
import PIL.ImageFont

from regrasp_jax.geometry.grasps import GraspClasses
from regrasp_jax.geometry.placements import PlacementClasses
from regrasp_jax.maps.grid import FeasibilityMap
from regrasp_jax.maps.types import REJECTED_BY_NAMES

# Feasible is the one saturated colour; the reasons are muted so that the eye goes to what works.
REJECTED_BY_COLOURS = (
    "#1a9641",  # feasible
    "#9db7d5",  # hand-object
    "#cbb5dc",  # contact-area
    "#e8d6a6",  # hand-table
    "#e2a2a2",  # ik
    "#b8a082",  # arm-table
    "#a3d3ca",  # hand-obstacle
    "#8e8e8e",  # arm-obstacle
    "#8a7fa8",  # arm-part
)
UNKNOWN_CODE_COLOUR = "#4d4d4d"  # a code this module does not know (a newer map file)
NO_FEASIBLE_EDGE = "#7a7a7a"
FEASIBLE_EDGE = "#0b4d22"
#: Display resolution of one table cell (pixels); finer maps are block-reduced to this.
CELL_PIXELS = 90
#: Pixels per inch of the saved pictures (`apps.viz.SAVE_DPI` too): text sizes below are in points.
DPI = 110


def hex_rgba(colour: str) -> tuple[float, float, float, float]:
    """``"#rrggbb"`` → RGBA in [0, 1]."""
    value = colour.lstrip("#")
    return (int(value[0:2], 16) / 255, int(value[2:4], 16) / 255, int(value[4:6], 16) / 255, 1.0)


def code_colours(n_codes: int | None = None) -> np.ndarray:
    """RGBA (n_codes, 4) of the `rejected_by` codes 0..n_codes−1 (code 0 = feasible, strong green)."""
    n = len(REJECTED_BY_COLOURS) if n_codes is None else int(n_codes)
    names = [
        REJECTED_BY_COLOURS[c] if c < len(REJECTED_BY_COLOURS) else UNKNOWN_CODE_COLOUR for c in range(n)
    ]
    return np.array([hex_rgba(c) for c in names])


def map_colours(fmap: FeasibilityMap) -> np.ndarray:
    """`code_colours` of every code a map's ``rejected_by`` holds, and at least of every known one."""
    top = int(fmap.rejected_by.max()) + 1 if fmap.rejected_by.size else 1
    return code_colours(max(len(REJECTED_BY_COLOURS), top))


def code_name(code: int) -> str:
    """The `rejected_by` name of a code (``"code 12"`` for one this version does not know)."""
    return REJECTED_BY_NAMES[code] if 0 <= code < len(REJECTED_BY_NAMES) else f"code {code}"


def reduce_codes(codes: np.ndarray, max_pixels: int) -> np.ndarray:
    """Block-reduce a (n_theta, n_phi) code grid to at most ``max_pixels`` per axis.

    A block is shown feasible when any of its cells is (a narrow feasible band is what the planner
    uses, so it must not vanish at display size), else by its most frequent rejection code.
    """
    fa = max(1, math.ceil(codes.shape[0] / max_pixels))
    fb = max(1, math.ceil(codes.shape[1] / max_pixels))
    if fa == 1 and fb == 1:
        return codes
    na, nb = math.ceil(codes.shape[0] / fa), math.ceil(codes.shape[1] / fb)
    # Pad by repeating the edge so that partial blocks vote with their own cells only.
    padded = np.pad(codes, ((0, na * fa - codes.shape[0]), (0, nb * fb - codes.shape[1])), mode="edge")
    blocks = padded.reshape(na, fa, nb, fb).transpose(0, 2, 1, 3).reshape(na, nb, fa * fb)
    n_codes = int(codes.max()) + 1
    counts = np.stack([(blocks == c).sum(axis=-1) for c in range(n_codes)], axis=-1)
    out = np.argmax(counts[..., 1:], axis=-1).astype(codes.dtype) + 1 if n_codes > 1 else np.zeros((na, nb))
    return np.where(counts[..., 0] > 0, 0, out).astype(codes.dtype)


def code_image(codes: np.ndarray, colours: np.ndarray, max_pixels: int | None = None) -> np.ndarray:
    """RGBA image (n_phi, n_theta, 4) of a (n_theta, n_phi) code grid: ϑ to the right, φ upwards."""
    c = codes if max_pixels is None else reduce_codes(codes, max_pixels)
    c = np.minimum(c.astype(np.int64), len(colours) - 1)
    return colours[c.T]


def percent(f: float) -> str:
    """A share as the pictures print it: 0%, 0.3%, 12%."""
    if f <= 0:
        return "0%"
    if f < 0.01:
        return f"{100 * f:.1f}%"
    return f"{100 * f:.0f}%"


def grasp_label(fmap: FeasibilityMap, grasps: GraspClasses | None, i: int) -> str:
    """Two lines naming grasp class i: index and kind, then its width."""
    width = f"w = {1000 * float(fmap.widths[i]):.0f} mm"
    kind = grasps.kinds[i] if grasps is not None and i < len(grasps.kinds) else ""
    return f"G{i} {kind}\n{width}" if kind else f"G{i}\n{width}"


def place_label(placements: PlacementClasses | None, j: int) -> str:
    """Two lines naming placement class j: index, then its stability margin."""
    if placements is None or j >= placements.n_place:
        return f"P{j}"
    return f"P{j}\nmargin {1000 * float(placements.stability_margin[j]):.0f} mm"


def legend_entries(rejected_by: np.ndarray, n_codes: int) -> list[tuple[int, str]]:
    """(code, label) per code 0..n_codes−1, labelled with its share of ``rejected_by``."""
    total = max(rejected_by.size, 1)
    counts = np.bincount(rejected_by.ravel().astype(np.int64), minlength=n_codes)
    return [(c, f"{code_name(c)}  {percent(counts[c] / total)}") for c in range(n_codes)]


# --------------------------------------------------------------------------------------------------
# The table, laid out in pixels, then drawn.


@dataclass(frozen=True)
class Text:
    """A line-broken text at (x, y) px, ``anchor`` as Pillow's (e.g. "mm": centred both ways)."""

    x: float
    y: float
    text: str
    points: float  # font size, pt
    colour: str = "#000000"
    bold: bool = False
    anchor: str = "mm"


@dataclass(frozen=True)
class Cell:
    """One pair's picture: its top-left corner (px), codes image (CELL_PIXELS², RGB in [0, 1])."""

    x: int
    y: int
    pixels: np.ndarray
    feasible: bool


@dataclass(frozen=True)
class TableLayout:
    """Everything `map_table_image` draws, in pixels of a ``width`` × ``height`` white page."""

    width: int
    height: int
    texts: tuple[Text, ...]
    cells: tuple[Cell, ...]
    swatches: tuple[tuple[int, int, str], ...]  # legend squares: top-left x, y (px) and colour


def _px(points: float) -> int:
    return round(points * DPI / 72)


def map_table_layout(
    fmap: FeasibilityMap,
    grasps: GraspClasses | None = None,
    placements: PlacementClasses | None = None,
    max_rows: int = 30,
    max_cols: int = 12,
) -> TableLayout:
    """The table of `map_table_image`: rows = grasp classes, columns = placement classes, in pixels."""
    n_grasp, n_place = fmap.shape[0], fmap.shape[1]
    rows, cols = min(n_grasp, max_rows), min(n_place, max_cols)
    colours = map_colours(fmap)
    cell, gap_x, gap_y = CELL_PIXELS, 13, 35  # cell side, gap between columns / rows (fraction text)
    label_w, header_h, legend_h, pad = 160, 121, 110, 11
    grid_w, grid_h = max(cols, 1) * (cell + gap_x), max(rows, 1) * (cell + gap_y)
    n_codes = len(colours)
    legend_cols = 4
    legend_rows = math.ceil(n_codes / legend_cols)
    legend_h = max(legend_h, 40 + 18 * legend_rows)
    width = max(pad + label_w + grid_w + pad, 825)
    height = header_h + grid_h + legend_h
    left = (width - (label_w + grid_w)) // 2 + label_w  # the grid, centred under the title
    top = header_h
    fractions = fmap.grid.mean(axis=(2, 3)) if fmap.rejected_by.size else np.zeros((n_grasp, n_place))
    texts: list[Text] = []
    cells: list[Cell] = []
    shown = (
        ""
        if (rows, cols) == (n_grasp, n_place)
        else f" (first {rows} × {cols} of {n_grasp} × {n_place} shown)"
    )
    total = float(fmap.grid.mean()) if fmap.rejected_by.size else 0.0
    texts.append(
        Text(
            width / 2,
            pad,
            f"Grasp-placement table: {n_grasp} grasp classes × {n_place} placements{shown}, "
            f"{percent(total)} of all (ϑ, φ) feasible",
            11,
            anchor="ma",
        )
    )
    texts.append(
        Text(
            width / 2,
            pad + 30,
            "each cell: grasp angle ϑ 0→360° left to right, table rotation φ 0→360° bottom to top\n"
            "number under a cell = its feasible fraction; hatched = the pair has no feasible (ϑ, φ)",
            8,
            colour="#444444",
            anchor="ma",
        )
    )
    for j in range(cols):
        x0 = left + j * (cell + gap_x)
        texts.append(Text(x0 + cell / 2, top - 9, place_label(placements, j), 8, anchor="md"))
    for i in range(rows):
        y0 = top + i * (cell + gap_y)
        texts.append(Text(left - 11, y0 + cell / 2, grasp_label(fmap, grasps, i), 8, anchor="rm"))
        for j in range(cols):
            x0 = left + j * (cell + gap_x)
            img = code_image(fmap.rejected_by[i, j], colours, CELL_PIXELS)[::-1, :, :3]  # φ upwards
            rows_px = (np.arange(CELL_PIXELS) * img.shape[0]) // CELL_PIXELS
            cols_px = (np.arange(CELL_PIXELS) * img.shape[1]) // CELL_PIXELS
            block = img[rows_px][:, cols_px]
            f = float(fractions[i, j])
            if f <= 0:
                block = 0.55 * block + 0.45  # greyed: 45 % white over it
            cells.append(Cell(x0, y0, block, f > 0))
            texts.append(
                Text(
                    x0 + cell / 2,
                    y0 + cell + 4,
                    percent(f),
                    7,
                    colour=FEASIBLE_EDGE if f > 0 else "#777777",
                    bold=f > 0,
                    anchor="ma",
                )
            )
    legend_top = top + grid_h + 16
    texts.append(
        Text(
            width / 2,
            legend_top,
            "colour = first constraint that rejects the cell (share of the whole map)",
            8,
            anchor="ma",
        )
    )
    entry_w = 180
    legend_left = (width - legend_cols * entry_w) // 2
    swatches = []
    for k, (c, label) in enumerate(legend_entries(fmap.rejected_by, n_codes)):
        # column-major, as matplotlib's legend fills its columns
        col, row = k // legend_rows, k % legend_rows
        x, y = legend_left + col * entry_w, legend_top + 24 + 18 * row
        swatches.append((x, y, _hex(colours[c])))
        texts.append(Text(x + 30, y + 6, label, 8, anchor="lm"))
    return TableLayout(width, height, tuple(texts), tuple(cells), tuple(swatches))


def _hex(rgba: np.ndarray) -> str:
    r, g, b = (round(255 * float(v)) for v in rgba[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


@functools.cache
def _font(points: float, bold: bool) -> PIL.ImageFont.FreeTypeFont | PIL.ImageFont.ImageFont:
    """DejaVu Sans (matplotlib's own font file, found without importing matplotlib) at ``points``."""
    spec = importlib.util.find_spec("matplotlib")
    if spec is not None and spec.origin is not None:
        name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
        path = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf" / name
        if path.is_file():
            return PIL.ImageFont.truetype(str(path), _px(points))
    return PIL.ImageFont.load_default(_px(points))


def _draw_text(draw: PIL.ImageDraw.ImageDraw, t: Text) -> None:
    """Each line of ``t`` drawn on its own (Pillow's multiline text takes only some anchors)."""
    font = _font(t.points, t.bold)
    lines = t.text.split("\n")
    step = round(1.25 * _px(t.points))
    # the anchor's vertical part places the block: its first line (a), its middle (m) or its last (d)
    first = {"a": 0.0, "m": -(len(lines) - 1) / 2, "d": -(len(lines) - 1)}.get(t.anchor[1], 0.0)
    for k, line in enumerate(lines):
        draw.text((t.x, t.y + (first + k) * step), line, fill=t.colour, font=font, anchor=t.anchor)


def _hatch(draw: PIL.ImageDraw.ImageDraw, x0: int, y0: int, size: int, spacing: int = 9) -> None:
    """ "////" lines across a square cell."""
    for s in range(spacing, 2 * size, spacing):
        # the line x + y = s (cell coordinates, y downwards), clipped to the square
        a = (x0 + max(0, s - size), y0 + min(size, s))
        b = (x0 + min(size, s), y0 + max(0, s - size))
        draw.line([a, b], fill=NO_FEASIBLE_EDGE, width=1)


def draw_table(layout: TableLayout) -> PIL.Image.Image:
    """The RGB picture of a `TableLayout`."""
    image = PIL.Image.new("RGB", (layout.width, layout.height), "white")
    canvas = np.asarray(image).copy()
    for c in layout.cells:
        canvas[c.y : c.y + CELL_PIXELS, c.x : c.x + CELL_PIXELS] = np.round(255 * c.pixels).astype(np.uint8)
    image = PIL.Image.fromarray(canvas)
    draw = PIL.ImageDraw.Draw(image)
    for c in layout.cells:
        box = (c.x, c.y, c.x + CELL_PIXELS - 1, c.y + CELL_PIXELS - 1)
        if c.feasible:
            draw.rectangle(box, outline=FEASIBLE_EDGE, width=2)
        else:
            _hatch(draw, c.x, c.y, CELL_PIXELS)
            draw.rectangle(box, outline=NO_FEASIBLE_EDGE, width=1)
    for x, y, colour in layout.swatches:
        draw.rectangle((x, y, x + 22, y + 12), fill=colour, outline="#333333", width=1)
    for t in layout.texts:
        _draw_text(draw, t)
    return image


def map_table_image(
    fmap: FeasibilityMap,
    grasps: GraspClasses | None = None,
    placements: PlacementClasses | None = None,
    max_rows: int = 30,
    max_cols: int = 12,
) -> PIL.Image.Image:
    """The grasp-placement table (the paper's Figure 5): a (ϑ, φ) picture per pair (G_i, P_j).

    Rows are grasp classes, columns placement classes; each cell shows ``fmap.rejected_by[i, j]``
    (n_theta, n_phi) with ϑ to the right and φ upwards (both 0..360°), coloured by the reason a cell
    fails, with the pair's feasible fraction under it. Pairs with no feasible cell are greyed and
    hatched. At most ``max_rows`` × ``max_cols`` pairs are drawn (the first classes).
    """
    return draw_table(map_table_layout(fmap, grasps, placements, max_rows, max_cols))


def png(image: PIL.Image.Image) -> bytes:
    """PNG bytes of a picture (zlib level 1: PNG is lossless at any level, and level 1 is the fastest)."""
    buffer = io.BytesIO()
    image.save(buffer, format="png", compress_level=1)
    return buffer.getvalue()


__all__ = [
    "CELL_PIXELS",
    "REJECTED_BY_COLOURS",
    "TableLayout",
    "code_colours",
    "code_image",
    "code_name",
    "draw_table",
    "map_colours",
    "map_table_image",
    "map_table_layout",
    "png",
]
