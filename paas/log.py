"""Process-wide logging set-up: one line per record on stderr, tagged with service and instance."""

from __future__ import annotations

import logging
import sys
from typing import Literal

LogLevel = Literal["debug", "info", "warning", "error"]
LEVELS: tuple[str, ...] = LogLevel.__args__  # type: ignore[attr-defined]


def setup_logging(level: str = "info", *, service: str = "paas", instance: str = "") -> None:
    """Send log records to stderr as `time level service[instance] logger: message`.

    Called once by each service entry point; replaces earlier handlers so repeated
    calls (tests, sub-commands) do not duplicate lines.
    """
    tag = f"{service}[{instance}]" if instance else service
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"%(asctime)s %(levelname)s {tag} %(name)s: %(message)s", "%H:%M:%S"))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper())
