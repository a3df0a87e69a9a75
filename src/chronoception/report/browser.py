"""Open a report in headless Chromium and read back what its self-check recorded.

The page's inline script writes ``{"images", "broken_images", "errors", "loaded"}`` as
JSON into ``#page-check`` at the load event; ``chromium --headless --dump-dom`` prints
the DOM after loading, so the check sees the page the way a reader's browser does.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["CHROMIUM_FLAGS", "check_page", "find_chromium"]

#: flags that work in containers and CI (no sandbox, GPU, network or first-run chatter)
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--virtual-time-budget=10000",
)

_CHECK = re.compile(r'<pre id="page-check"[^>]*>(.*?)</pre>', re.DOTALL)


def find_chromium() -> str | None:
    """Path of a Chromium binary on PATH (Debian's ``chromium`` first), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def check_page(page: Path, binary: str, timeout_s: float = 60.0) -> dict[str, Any]:
    """Load ``page`` in headless Chromium; the page's self-check as a dict.

    Raises
    ------
    RuntimeError
        If Chromium fails or the page has no completed self-check.
    """
    with tempfile.TemporaryDirectory(prefix="chronoception-chromium-") as profile:
        proc = subprocess.run(
            [
                binary,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                "--dump-dom",
                Path(page).resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"chromium exited with {proc.returncode}: {last}")
    match = _CHECK.search(proc.stdout)
    if match is None:
        raise RuntimeError("the page has no #page-check element")
    text = html.unescape(match.group(1))
    if text.strip() == "not run":
        raise RuntimeError("the page's self-check did not run (no load event)")
    result: dict[str, Any] = json.loads(text)
    return result
