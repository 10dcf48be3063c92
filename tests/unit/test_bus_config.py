"""paas.bus session configuration and identities (no network)."""

from __future__ import annotations

import json
import os

import pytest

from paas import bus


def _json(config, key):
    return json.loads(config.get_json(key))


def test_client_defaults_to_local_router_without_scouting(monkeypatch):
    monkeypatch.delenv(bus.CONNECT_ENV, raising=False)
    config = bus.make_config()
    assert _json(config, "mode") == "client"
    assert _json(config, "connect/endpoints") == [bus.DEFAULT_CONNECT]
    assert _json(config, "scouting/multicast/enabled") is False


def test_connect_from_environment(monkeypatch):
    monkeypatch.setenv(bus.CONNECT_ENV, "tcp/10.0.0.1:7447, tcp/10.0.0.2:7447")
    assert _json(bus.make_config(), "connect/endpoints") == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
    assert _json(bus.make_config(connect=["tcp/x:1"]), "connect/endpoints") == ["tcp/x:1"]


def test_router_listens_and_does_not_connect_to_itself():
    config = bus.make_config(mode="router")
    assert _json(config, "listen/endpoints") == [bus.DEFAULT_LISTEN]
    assert _json(config, "connect/endpoints") == []


def test_connect_timeout():
    assert _json(bus.make_config(connect_timeout=2.5), "connect/timeout_ms") == 2500


@pytest.mark.parametrize(
    "kwargs", [{"mode": "client", "listen": ["tcp/0.0.0.0:1"]}, {"connect": ["localhost:7447"]}, {"mode": "mesh"}]
)
def test_invalid_configurations(kwargs):
    with pytest.raises(ValueError):
        bus.make_config(**kwargs)


def test_default_instance_is_a_valid_key_chunk():
    from schemas import keys

    instance = bus.default_instance()
    assert instance.endswith(f"-{os.getpid()}")
    keys.alive("planner", instance)


def test_runtime_rejects_invalid_instance_before_opening():
    with pytest.raises(ValueError, match="instance"):
        bus.ServiceRuntime("planner", "a/b")


def test_encode_accepts_numpy_values():
    import msgpack
    import numpy as np

    from schemas.planner import Polyline

    payload = bus.encode(Polyline(x=[np.float64(1.5), 2.0], y=np.arange(2.0)))
    assert msgpack.unpackb(payload) == {"x": [1.5, 2.0], "y": [0.0, 1.0]}
