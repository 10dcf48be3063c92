"""The localization service: the session's navigation sensors in, the ego state estimate out.

Per session `sid` (keys from schemas.keys):
  in   `session_gnss(sid)` (GnssFix), `session_imu(sid)` (ImuSample), `session_speedometer(sid)`
       (SpeedSample); `session_map(sid)` queried once for the OpenDRIVE geoReference;
  out  `session_ego_estimate(sid)` (EgoEstimate, CongestionControl.BLOCK) after every IMU sample (the
       IMU rate), with covariance, `converged`, and the accepted / rejected counts by reason; before
       start-up (no fix and compass yet) an EgoEstimate with status 'error', converged false.
Messages are handled one at a time, in arrival order, in the subscriber callback (no thread hand-off on
the lockstep critical path; the core re-orders by stamp);
undecodable payloads are counted by the subscriber, invalid / stale / outlier ones by the core.
Liveliness token `keys.alive("localization", instance)` once the map is loaded.
"""

from __future__ import annotations

import logging
import threading
import time

from paas import bus
from paas.log import setup_logging
from paas.maps import parse_xodr
from paas.maps.geodesy import GeoReference
from schemas import keys
from schemas.navigation import GnssFix, ImuSample, SpeedSample
from services.localization.config import SERVICE, LocalizationConfig
from services.localization.core import Localizer

log = logging.getLogger("paas.localization")


def localizer_for(header, config: LocalizationConfig) -> Localizer:
    """The core for a map header: its geoReference, and the map area's centre for plausibility checks."""
    centre = (0.5 * (header.east + header.west), 0.5 * (header.north + header.south))
    return Localizer(GeoReference.of(header), config.filter_config(), session=config.session, centre=centre)


def main(config: LocalizationConfig) -> int:
    """Localize for `config.session` until SIGTERM / SIGINT; the exit code."""
    setup_logging(config.log_level, service=SERVICE, instance=config.instance)
    runtime = bus.ServiceRuntime(
        SERVICE, config.instance, connect=config.connect or None, connect_timeout=config.connect_timeout
    )
    with runtime as rt:
        deadline = time.monotonic() + config.startup_timeout_s
        try:
            xodr = bus.fetch_map_text(rt, config.session, timeout=config.map_timeout_s, deadline=deadline)
        except TimeoutError:
            log.error("no map for session %s within %g s", config.session, config.startup_timeout_s)
            return 1
        if xodr is None:
            return 0  # stopped during start-up
        header = parse_xodr(xodr).header
        loc = localizer_for(header, config)
        out = rt.publisher(keys.session_ego_estimate(config.session), block=True)
        lock = threading.Lock()

        def handle(msg) -> None:
            # In the subscriber callback, not on a worker thread: a thread hand-off per message costs
            # ~0.3 ms of wake-up on the lockstep critical path (IMU -> estimate -> pipeline); the lock
            # keeps messages one at a time (Zenoh delivers one session's samples in arrival order).
            with lock:
                try:
                    est = loc.push(msg)
                    if est is None and isinstance(msg, ImuSample) and loc.kf is None:
                        est = loc.estimate()  # status 'error': initialising
                    if est is not None:
                        out.put(est)
                except Exception:
                    log.exception("could not process a %s", type(msg).__name__)

        sid = config.session
        subs = [
            rt.subscribe(keys.session_gnss(sid), GnssFix, handle),
            rt.subscribe(keys.session_imu(sid), ImuSample, handle),
            rt.subscribe(keys.session_speedometer(sid), SpeedSample, handle),
        ]
        log.info("localizing for session %s, alive at %s", sid, rt.declare_alive())

        def report() -> None:
            with lock:  # the counters change in the callbacks
                undecodable = sum(s.decode_errors for s in subs)
                accepted, rejected = dict(loc.accepted), dict(loc.rejected)
            log.info(
                "converged %s, accepted %s, rejected %s, undecodable %d",
                loc.converged,
                accepted,
                rejected,
                undecodable,
            )

        rt.wait(tick=report, every=config.stats_interval)
        report()
    return 0
