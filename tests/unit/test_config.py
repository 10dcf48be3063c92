"""paas.config: defaults < TOML file < environment < flags, and fail-fast errors naming field and source."""

from __future__ import annotations

import dataclasses
import subprocess
from dataclasses import field
from typing import Literal

import pytest

from paas.config import ConfigError, about, at_least, load_config, positive
from services.planner.config import PlannerServiceConfig
from tests.support.processes import REPO, child_env, paas_command


@dataclasses.dataclass(frozen=True)
class Sample:
    name: str = "x"
    count: int = field(default=3, metadata=about("how many", at_least(1)))
    rate: float = field(default=1.5, metadata=about(check=positive))
    verbose: bool = False
    peers: list[str] = field(default_factory=list)
    level: Literal["low", "high"] = "low"
    limit: float | None = None

    def validate(self) -> None:
        if self.name == "forbidden":
            raise ValueError("name: 'forbidden' is reserved")


def _toml(tmp_path, text: str):
    path = tmp_path / "sample.toml"
    path.write_text(text)
    return path


def test_defaults():
    assert load_config(Sample, "sample", env={}) == Sample()


def test_precedence_file_env_overrides(tmp_path):
    path = _toml(tmp_path, 'name = "file"\ncount = 5\nrate = 2\npeers = ["tcp/a:1"]\n')
    env = {"PAAS_SAMPLE_COUNT": "7", "PAAS_SAMPLE_VERBOSE": "yes", "PAAS_SAMPLE_PEERS": "tcp/b:1, tcp/c:2"}
    cfg = load_config(Sample, "sample", file=path, env=env, overrides={"name": "flag", "count": None})
    assert cfg == Sample(name="flag", count=7, rate=2.0, verbose=True, peers=["tcp/b:1", "tcp/c:2"])
    assert isinstance(cfg.rate, float)


def test_env_parsing_of_literal_and_optional():
    cfg = load_config(Sample, "sample", env={"PAAS_SAMPLE_LEVEL": "high", "PAAS_SAMPLE_LIMIT": "2.5"})
    assert cfg.level == "high" and cfg.limit == 2.5
    assert load_config(Sample, "sample", env={"PAAS_SAMPLE_LIMIT": ""}).limit is None


def test_unrelated_environment_is_ignored():
    assert load_config(Sample, "sample", env={"PAAS_OTHER_COUNT": "x", "HOME": "/"}) == Sample()


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("colour = 1\n", ["colour", "sample.toml", "known"]),
        ('count = "three"\n', ["count", "sample.toml", "integer"]),
        ("count = 1.5\n", ["count", "sample.toml", "integer"]),
        ("count = true\n", ["count", "sample.toml", "integer"]),
        ("rate = 0\n", ["rate", "sample.toml", "> 0"]),
        ("rate = nan\n", ["rate", "sample.toml", "finite"]),
        ('verbose = "yes"\n', ["verbose", "sample.toml", "boolean"]),
        ("peers = [1]\n", ["peers[0]", "sample.toml", "string"]),
        ('peers = "tcp/a:1"\n', ["peers", "sample.toml", "list"]),
        ('level = "medium"\n', ["level", "sample.toml", "'low'"]),
        ("count = \n", ["sample.toml"]),
        ('name = "forbidden"\n', ["name", "reserved"]),
    ],
)
def test_bad_file_values_fail_naming_field_and_source(tmp_path, text, fragments):
    with pytest.raises(ConfigError) as err:
        load_config(Sample, "sample", file=_toml(tmp_path, text), env={})
    for fragment in fragments:
        assert fragment in str(err.value)


@pytest.mark.parametrize(
    ("env", "fragments"),
    [
        ({"PAAS_SAMPLE_COLOUR": "red"}, ["PAAS_SAMPLE_COLOUR", "PAAS_SAMPLE_COUNT"]),
        ({"PAAS_SAMPLE_COUNT": "many"}, ["count", "PAAS_SAMPLE_COUNT", "integer"]),
        ({"PAAS_SAMPLE_COUNT": "0"}, ["count", "PAAS_SAMPLE_COUNT", ">= 1"]),
        ({"PAAS_SAMPLE_VERBOSE": "perhaps"}, ["verbose", "PAAS_SAMPLE_VERBOSE", "boolean"]),
        ({"PAAS_SAMPLE_RATE": "inf"}, ["rate", "PAAS_SAMPLE_RATE", "finite"]),
    ],
)
def test_bad_environment_fails_naming_field_and_variable(env, fragments):
    with pytest.raises(ConfigError) as err:
        load_config(Sample, "sample", env=env)
    for fragment in fragments:
        assert fragment in str(err.value)


def test_bad_override_names_the_flag():
    with pytest.raises(ConfigError, match=r"count .*--count.*>= 1"):
        load_config(Sample, "sample", env={}, overrides={"count": 0})


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(Sample, "sample", file=tmp_path / "nope.toml", env={})


def test_planner_config_defaults_and_env():
    cfg = load_config(PlannerServiceConfig, "planner", env={})
    assert cfg.connect == [] and cfg.log_level == "info"
    assert cfg.instance.endswith(f"-{__import__('os').getpid()}")
    cfg = load_config(
        PlannerServiceConfig,
        "planner",
        env={
            "PAAS_PLANNER_INSTANCE": "p-7",
            "PAAS_PLANNER_CONNECT": "tcp/router:7447",
            "PAAS_PLANNER_LOG_LEVEL": "debug",
        },
    )
    assert (cfg.instance, cfg.connect, cfg.log_level) == ("p-7", ["tcp/router:7447"], "debug")


@pytest.mark.parametrize(
    ("env", "fragment"),
    [
        ({"PAAS_PLANNER_INSTANCE": "a/b"}, "instance"),
        ({"PAAS_PLANNER_CONNECT": "router:7447"}, "connect"),
        ({"PAAS_PLANNER_LOG_LEVEL": "loud"}, "log_level"),
        ({"PAAS_PLANNER_STATS_INTERVAL": "0"}, "stats_interval"),
        ({"PAAS_PLANNER_QUEUE_SIZE": "0"}, "queue_size"),
    ],
)
def test_planner_config_rejects_bad_values(env, fragment):
    with pytest.raises(ConfigError, match=fragment):
        load_config(PlannerServiceConfig, "planner", env=env)


def test_cli_exits_2_on_config_error_before_touching_the_bus(tmp_path):
    bad = tmp_path / "planner.toml"
    bad.write_text("stats_interval = -1\n")
    result = subprocess.run(
        paas_command("planner", "--config", str(bad)),
        capture_output=True,
        text=True,
        timeout=30,
        cwd=REPO,
        env=child_env({"PAAS_PLANNER_QUEUE_SIZE": "8"}),
    )
    assert result.returncode == 2
    assert "stats_interval" in result.stderr and str(bad) in result.stderr
    assert "Traceback" not in result.stderr
