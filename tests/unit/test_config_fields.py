"""The shared bus fields of service configs (paas.config field factories): checks, env names, docs."""

from __future__ import annotations

import dataclasses

import pytest

from paas import bus
from paas.config import (
    ConfigError,
    connect_field,
    connect_timeout_field,
    instance_field,
    load_config,
    session_field,
)
from services.localization.config import LocalizationConfig
from services.perception.config import PerceptionConfig
from services.simulator.config import SimulatorConfig


@dataclasses.dataclass(frozen=True, kw_only=True)
class Demo:
    session: str = session_field()
    connect: list[str] = connect_field()
    instance: str = instance_field("demo")
    connect_timeout: float = connect_timeout_field()


def _load(env=None, **over):
    return load_config(Demo, "demo", env=env or {}, overrides=over)


def test_defaults_and_environment_names():
    cfg = _load(session="s1")
    assert cfg.connect == [] and cfg.connect_timeout == 10.0 and cfg.instance == bus.default_instance()
    env = {
        "PAAS_DEMO_SESSION": "s2",
        "PAAS_DEMO_CONNECT": "tcp/127.0.0.1:1, tcp/127.0.0.1:2",
        "PAAS_DEMO_INSTANCE": "d-1",
        "PAAS_DEMO_CONNECT_TIMEOUT": "2.5",
    }
    cfg = _load(env)
    assert (cfg.session, cfg.connect, cfg.instance, cfg.connect_timeout) == (
        "s2",
        ["tcp/127.0.0.1:1", "tcp/127.0.0.1:2"],
        "d-1",
        2.5,
    )
    assert Demo(session="a").connect is not Demo(session="b").connect  # a fresh list each


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"session": "bad/id"}, "session"),
        ({"session": "s1", "connect": ["127.0.0.1:7447"]}, "connect"),
        ({"session": "s1", "instance": "a/b"}, "instance"),
        ({"session": "s1", "connect_timeout": -1.0}, "connect_timeout"),
    ],
)
def test_bad_values_name_their_field(over, field):
    with pytest.raises(ConfigError, match=field):
        _load(**over)


def test_session_is_required():
    with pytest.raises(ConfigError, match="session"):
        _load()


@pytest.mark.parametrize("cls", [LocalizationConfig, PerceptionConfig, SimulatorConfig])
def test_the_services_use_the_shared_fields(cls):
    ours = {f.name: f for f in dataclasses.fields(Demo)}
    theirs = {f.name: f for f in dataclasses.fields(cls)}
    for name in ("connect", "instance", "connect_timeout"):
        assert theirs[name].metadata["doc"] == ours[name].metadata["doc"]
        assert theirs[name].default == ours[name].default
    assert theirs["session"].default is dataclasses.MISSING
    assert theirs["instance"].metadata["check"]("a/b") is not None  # checked against the service's own key
