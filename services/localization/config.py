"""Settings of the localization service (`paas localization`), loaded by paas.config (env prefix PAAS_LOCALIZATION_)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field

from paas.config import about, connect_field, connect_timeout_field, instance_field, positive, session_field
from paas.log import LogLevel
from services.localization.core import FilterConfig
from services.localization.ekf import Noise

SERVICE = "localization"


def _probability(v: float) -> str | None:
    return None if 0.5 < v < 1.0 else "must be within (0.5, 1)"


@dataclasses.dataclass(frozen=True, kw_only=True)
class LocalizationConfig:
    """One session's localization filter: the bus side and the filter's sensor noise model."""

    session: str = session_field()
    connect: list[str] = connect_field()
    instance: str = instance_field(SERVICE)
    connect_timeout: float = connect_timeout_field()
    map_timeout_s: float = field(default=5.0, metadata=about("timeout of the map query, s", positive))
    startup_timeout_s: float = field(default=60.0, metadata=about("give up when no map came in this long", positive))
    gnss_sigma_m: float = field(default=1.0, metadata=about("GNSS horizontal noise the filter assumes, m", positive))
    compass_sigma_deg: float = field(default=2.0, metadata=about("compass noise, degrees", positive))
    accel_sigma: float = field(default=0.1, metadata=about("accelerometer noise, m/s^2", positive))
    gyro_sigma: float = field(default=0.01, metadata=about("gyroscope noise, rad/s", positive))
    speed_sigma: float = field(default=0.1, metadata=about("speedometer noise, m/s", positive))
    gate_probability: float = field(
        default=0.9995, metadata=about("chi-square quantile of the Mahalanobis outlier gate", _probability)
    )
    history_s: float = field(
        default=0.5, metadata=about("late messages are re-applied within this window, s", positive)
    )
    log_level: LogLevel = field(default="info", metadata=about("log level"))
    stats_interval: float = field(default=10.0, metadata=about("seconds between progress log lines", positive))

    def filter_config(self) -> FilterConfig:
        noise = Noise(
            gnss_m=self.gnss_sigma_m,
            compass_rad=math.radians(self.compass_sigma_deg),
            accel=self.accel_sigma,
            gyro=self.gyro_sigma,
            speed=self.speed_sigma,
        )
        return FilterConfig(noise=noise, gate_probability=self.gate_probability, history_s=self.history_s)
