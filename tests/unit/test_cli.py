"""The `paas` command line: sub-command registration, argument forwarding, exit codes without a bus."""

from __future__ import annotations

import importlib.util
import subprocess

import pytest

from paas import bench, cli
from tests.support.processes import REPO, child_env, paas_command

RECEIVED: list[list[str]] = []


def fake_bench(argv: list[str]) -> int:
    RECEIVED.append(argv)
    return 5


def _commands() -> set[str]:
    parser = cli.build_parser()
    (action,) = [a for a in parser._actions if a.dest == "command"]
    return set(action.choices)


def test_core_commands_are_registered():
    assert {"router", "planner", "plan", "health", "bench"} <= _commands()


def test_map_command_exactly_when_paas_maps_cli_exists():
    try:
        present = importlib.util.find_spec("paas.maps.cli") is not None
    except ModuleNotFoundError:
        present = False
    assert ("map" in _commands()) == present


def test_bench_forwards_everything_after_the_target(monkeypatch):
    monkeypatch.setitem(bench.BENCHES, "planner", f"{__name__}:fake_bench")
    RECEIVED.clear()
    assert cli.main(["bench", "planner", "--json", "--n", "3", "-h"]) == 5
    assert RECEIVED == [["--json", "--n", "3", "-h"]]


def test_bench_rejects_unknown_target(capsys):
    with pytest.raises(SystemExit) as err:
        cli.main(["bench", "teleporter"])
    assert err.value.code == 2


def test_python_dash_m_paas_cli_works():
    result = subprocess.run(
        paas_command("--help"), capture_output=True, text=True, timeout=30, cwd=REPO, env=child_env()
    )
    assert result.returncode == 0
    assert "planner" in result.stdout and "router" in result.stdout


@pytest.mark.parametrize("argv", [["plan", "/nonexistent/request.json"], ["plan", "-"]])
def test_plan_with_unreadable_request_exits_2(argv):
    result = subprocess.run(
        paas_command(*argv), input="[1, 2]", capture_output=True, text=True, timeout=30, cwd=REPO, env=child_env()
    )
    assert result.returncode == 2, result.stderr


@pytest.mark.parametrize(
    ("argv", "command"),
    [
        (["router", "--listen", "x"], "router"),
        (["--cpus", "0", "router"], "router"),
        (["--cpus=0-1", "plan", "-"], "plan"),
        (["--cpus", "0"], None),
        ([], None),
    ],
)
def test_the_sub_command_is_found_past_the_global_cpus_option(argv, command):
    assert cli._command_of(argv) == command


def test_cpus_is_a_global_option_of_every_command():
    args = cli.build_parser("health").parse_args(["--cpus", "0", "health", "router"])
    assert args.cpus == "0" and args.command == "health"
