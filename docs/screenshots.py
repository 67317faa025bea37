"""Screenshots of the built documentation in headless Chromium: the landing page and a tutorial.

Run ``python docs/screenshots.py BUILD_DIR [--out DIR]`` after building the site
(``python -m sphinx -W --keep-going -n -b html docs BUILD_DIR``); it writes
``landing.png`` and ``tutorial.png`` (the executed notebook "Reproduce the paper step by
step") into ``--out`` (default ``BUILD_DIR/../screenshots``). It drives Debian's
``chromium`` through ``chromedriver`` with selenium (the ``test`` extra), as the monitor's
browser tests do; the pages are opened from the files (``file://``), no server.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
#: page -> file name of its screenshot
PAGES = {"index.html": "landing.png", "tutorials/reproduce-the-paper.html": "tutorial.png"}


def take(build: Path, out: Path, width: int = 1280, height: int = 1600) -> list[Path]:
    """Open each page of :data:`PAGES` under ``build`` and save its screenshot in ``out``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    out.mkdir(parents=True, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="workbench-docs-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
        f"--user-data-dir={profile}", f"--window-size={width},{height}",
    ):  # fmt: skip
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_page_load_timeout(120)
    shots = []
    try:
        for page, name in PAGES.items():
            path = (build / page).resolve()
            if not path.is_file():
                raise SystemExit(f"screenshots: no {path}; build the site first")
            driver.get(path.as_uri())
            driver.execute_script("return document.fonts ? document.fonts.ready : true")
            target = out / name
            if not driver.save_screenshot(str(target)):
                raise SystemExit(f"screenshots: chromium took no screenshot of {page}")
            shots.append(target)
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
    return shots


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("build", type=Path, help="the built site (sphinx -b html output)")
    parser.add_argument("--out", type=Path, default=None, help="where the PNG files go")
    args = parser.parse_args(argv)
    for shot in take(args.build, args.out or args.build.parent / "screenshots"):
        print(shot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
