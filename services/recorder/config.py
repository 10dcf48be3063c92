"""Settings of the recorder (`paas record`), loaded by paas.config (env prefix PAAS_RECORDER_)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from paas import bus
from paas.config import about, at_least, each, instance_of, positive
from paas.log import LogLevel
from schemas import keys
from services.recorder.core import Compression

SERVICE = "recorder"
DEFAULT_KEYS = f"{keys.ROOT}/**"


def _nonempty(value: str) -> str | None:
    return None if value.strip() else "must not be empty"


@dataclasses.dataclass(frozen=True, kw_only=True)
class RecorderConfig:
    """Record every message under `keys` into the MCAP file `output`."""

    output: str = field(metadata=about("MCAP file to write (replaced if it exists)", _nonempty))
    keys: str = field(default=DEFAULT_KEYS, metadata=about("key expression to record", _nonempty))
    connect: list[str] = field(
        default_factory=list,
        metadata=about(
            f"router endpoints (empty: ${bus.CONNECT_ENV} or {bus.DEFAULT_CONNECT})", each(bus.check_endpoint)
        ),
    )
    instance: str = field(default_factory=bus.default_instance, metadata=about("instance id", instance_of(SERVICE)))
    connect_timeout: float = field(default=10.0, metadata=about("seconds to keep retrying the router", at_least(0.0)))
    flush_period_s: float = field(
        default=1.0, metadata=about("write the open chunk at least this often, s (crash loses at most this)", positive)
    )
    chunk_size: int = field(default=1024 * 1024, metadata=about("chunk size before compression, bytes", at_least(1)))
    compression: Compression = field(default="zstd", metadata=about("chunk compression"))
    fetch_maps: bool = field(default=True, metadata=about("query and record each session's map once"))
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of that map query, s", positive))
    log_level: LogLevel = field(default="info", metadata=about("log level"))
