"""Printing the HTML report to PDF with headless Chromium (no Python dependency).

Chromium's own print-to-PDF applies the report's print CSS (A4, a page per section).  The
browser is looked for as ``$FORCETUNE_CHROMIUM``, then ``chromium``, ``chromium-browser``,
``google-chrome`` and ``google-chrome-stable`` on ``PATH``.  It runs with a fresh profile
and with its background networking switched off: it opens the local file and nothing
else.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from forcetune.errors import InputError
from forcetune.fileio import write_bytes

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")

#: Flags for a headless Chromium that touches nothing but the file it is given.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-dev-shm-usage",
)

#: Longest a print may take, s.
PRINT_TIMEOUT_S = 180


def find_chromium() -> str | None:
    """Path of a Chromium executable, or ``None``."""
    env = os.environ.get("FORCETUNE_CHROMIUM")
    if env:
        return env if shutil.which(env) else None
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def require_chromium() -> str:
    """Like :func:`find_chromium`, but a missing browser is a one-line error.

    Raises
    ------
    InputError
    """
    path = find_chromium()
    if path is None:
        raise InputError(
            "--pdf needs headless Chromium and none was found (looked for $FORCETUNE_CHROMIUM, "
            + ", ".join(CHROMIUM_NAMES)
            + "); install it (Debian: apt-get install chromium) or leave out --pdf"
        )
    return path


def print_pdf(
    html_path: str | os.PathLike,
    pdf_path: str | os.PathLike,
    *,
    force: bool = False,
    chromium: str | None = None,
) -> Path:
    """Print an HTML file to PDF, written atomically to ``pdf_path``.

    Raises
    ------
    InputError
        No Chromium, or Chromium did not produce a PDF (its last error line is quoted).
    """
    exe = chromium or require_chromium()
    html_path = Path(html_path).resolve()
    with tempfile.TemporaryDirectory(prefix="forcetune-pdf-") as tmp:
        out = Path(tmp) / "report.pdf"
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={Path(tmp) / 'profile'}",
            "--no-pdf-header-footer",
            f"--print-to-pdf={out}",
            html_path.as_uri(),
        ]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=PRINT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise InputError(
                f"Chromium ({exe}) did not print {html_path.name} within {PRINT_TIMEOUT_S} s"
            ) from None
        data = out.read_bytes() if out.is_file() else b""
        if not data.startswith(b"%PDF"):
            lines = [ln for ln in (proc.stderr or "").splitlines() if ln.strip()]
            last = lines[-1].strip() if lines else "no error output"
            raise InputError(
                f"Chromium ({exe}) did not print {html_path.name} to PDF"
                f" (exit {proc.returncode}: {last})"
            )
    return write_bytes(pdf_path, data, force=force)
