"""The README's picture of the explorer: the demo task's page in headless Chromium, saved as docs/explorer.png.

``python scripts/explorer_screenshot.py [--out docs/explorer.png] [--resolution 360,360]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from regrasp_jax.apps.explore import Explorer
from regrasp_jax.resources import demo_task

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' browser runner: the package starts no programs
from browser import browser_screenshot, new_client_of  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "explorer.png"))
    parser.add_argument("--resolution", default="360,360", help="NTHETA,NPHI")
    parser.add_argument("--size", default="1600,1000", help="window WIDTH,HEIGHT in pixels")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split(","))
    with Explorer(demo_task(), port=0, resolution=args.resolution, use_cache=False) as explorer:
        ready = new_client_of(explorer.server)
        print(browser_screenshot(explorer.url, Path(args.out), size=(width, height), ready=ready))


if __name__ == "__main__":
    main()
