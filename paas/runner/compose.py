"""compose.yaml -> a plan of local processes: what `paas up` starts, in which order, how it checks health.

Pure (no processes, no Zenoh), so it is unit-tested on its own. It reads the subset of the Compose
Specification (https://github.com/compose-spec/compose-spec/blob/main/spec.md) PaaS uses:

* variable interpolation: `$VAR`, `${VAR}`, `${VAR:-default}`, `${VAR-default}`, `${VAR:?error}`,
  `${VAR?error}`, `${VAR:+alt}`, `${VAR+alt}`, `$$` for a literal `$` (spec section "Interpolation");
* per service: `command` (must run the `paas` CLI), `environment` (map or list), `depends_on` (list,
  or map with `condition` service_started / service_healthy / service_completed_successfully),
  `healthcheck.test` (`paas health SERVICE ...` gives the liveliness service to watch), `restart`
  (no / always / on-failure[:N] / unless-stopped), `stop_grace_period`, `deploy.replicas` or `scale`,
  `volumes` (short syntax `HOST:CONTAINER[:MODE]`);
* everything else (build, image, ports, init, ...) only matters to containers and is ignored.

Rewrites for one host: an endpoint `tcp/<host>:<port>` whose host is a service name, or a wildcard /
loopback address in that service's own command, becomes `tcp/127.0.0.1:<free port>` (one port per
listening service and container port); a path under a volume's container path becomes the host path.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

CONDITIONS = ("service_started", "service_healthy", "service_completed_successfully")
RESTART_POLICIES = ("no", "always", "on-failure", "unless-stopped")
LOCAL_HOSTS = {"0.0.0.0", "127.0.0.1", "localhost", "[::]", "::", "[::1]"}
LOOPBACK = "127.0.0.1"


class ComposeError(ValueError):
    """compose.yaml cannot be run as local processes (the message says where and why)."""


# ----------------------------------------------------------------------------- interpolation

_VAR = re.compile(
    r"\$(?:(?P<escaped>\$)|(?P<plain>[A-Za-z_][A-Za-z0-9_]*)|\{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)"
    r"(?:(?P<op>:?[-?+])(?P<arg>[^}]*))?\})"
)


def interpolate(value: str, env: Mapping[str, str], where: str = "") -> str:
    """`value` with compose variables substituted from `env` (raises ComposeError for `${VAR?msg}`)."""

    def sub(m: re.Match) -> str:
        if m["escaped"]:
            return "$"
        name = m["plain"] or m["braced"]
        op, arg = m["op"], m["arg"] or ""
        if "${" in arg:
            raise ComposeError(f"{where}: nested or malformed variable in {value!r}")
        present = name in env
        current = env.get(name, "")
        if op is None:
            return current
        unset = not present or (op.startswith(":") and current == "")
        kind = op[-1]
        if kind == "-":
            return arg if unset else current
        if kind == "+":
            return "" if unset else arg
        if unset:  # "?": required
            raise ComposeError(f"{where}: variable {name} is required: {arg or 'not set'}")
        return current

    if "${" in value and "${" in _VAR.sub("", value):
        raise ComposeError(f"{where}: nested or malformed variable in {value!r}")
    return _VAR.sub(sub, value)


def interpolate_tree(node: Any, env: Mapping[str, str], where: str = "") -> Any:
    """Every string in a parsed YAML tree interpolated (keys stay as written)."""
    if isinstance(node, str):
        return interpolate(node, env, where)
    if isinstance(node, list):
        return [interpolate_tree(v, env, f"{where}[{i}]") for i, v in enumerate(node)]
    if isinstance(node, dict):
        return {k: interpolate_tree(v, env, f"{where}.{k}" if where else str(k)) for k, v in node.items()}
    return node


# ----------------------------------------------------------------------------- small parsers

_DURATION = re.compile(r"(\d+(?:\.\d+)?)(us|ms|s|m|h)")
_UNIT = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "m": 60.0, "h": 3600.0}


def duration(value: str | int | float, where: str = "") -> float:
    """Seconds of a compose duration (`10s`, `1m30s`, `500ms`; a bare number is seconds)."""
    if isinstance(value, int | float):
        return float(value)
    text = str(value).strip()
    parts = _DURATION.findall(text)
    if not parts or "".join(n + u for n, u in parts) != text:
        raise ComposeError(f"{where}: invalid duration {value!r} (e.g. 10s, 1m30s, 500ms)")
    return sum(float(n) * _UNIT[u] for n, u in parts)


@dataclasses.dataclass(frozen=True)
class RestartPolicy:
    """Compose `restart`: whether an exited process starts again (`max_retries` 0 = unlimited)."""

    mode: str = "no"
    max_retries: int = 0

    @classmethod
    def parse(cls, value: str | None, where: str = "") -> RestartPolicy:
        if value is None or value is False:
            return cls("no")
        text = str(value)
        mode, _, count = text.partition(":")
        if mode not in RESTART_POLICIES or (count and (mode != "on-failure" or not count.isdigit())):
            raise ComposeError(f"{where}: invalid restart policy {text!r}: one of {', '.join(RESTART_POLICIES)}")
        return cls(mode, int(count or 0))

    def restarts(self, returncode: int, restarts_so_far: int) -> bool:
        """Whether a process that exited with `returncode` (negative: killed by a signal) starts again."""
        if self.mode == "no":
            return False
        if self.mode == "on-failure":
            return returncode != 0 and (self.max_retries == 0 or restarts_so_far < self.max_retries)
        return True  # always, unless-stopped: the runner itself never 'stops' a service but at shutdown


def restart_delay(failures: int, *, base: float = 0.1, cap: float = 10.0) -> float:
    """Back-off before restart number `failures` (1, 2, ...): base * 2^(failures-1), at most `cap` seconds.

    Docker's restart policy: the delay starts at 100 ms and doubles after each consecutive failure;
    the runner resets the count once a process stayed up `STABLE_S` (Docker: 10 s).
    """
    if failures < 1:
        return 0.0
    return min(cap, base * 2.0 ** min(failures - 1, 60))


STABLE_S = 10.0
"""A process up this long counts as healthy again: its next crash restarts after `base` seconds."""


def _environment(raw: Any, where: str, host_env: Mapping[str, str]) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, dict):
        items = raw.items()
    elif isinstance(raw, list):
        items = [(e.split("=", 1) + [None])[:2] if "=" in e else (e, None) for e in map(str, raw)]
    else:
        raise ComposeError(f"{where}.environment: a map or a list of NAME=VALUE")
    out = {}
    for k, v in items:
        if v is None:  # `NAME` alone: passed through from the caller's environment when set
            if k in host_env:
                out[str(k)] = host_env[k]
            continue
        out[str(k)] = "true" if v is True else "false" if v is False else str(v)
    return out


def _depends_on(raw: Any, where: str) -> dict[str, str]:
    if raw is None:
        return {}
    if isinstance(raw, list):
        return {str(s): "service_started" for s in raw}
    if not isinstance(raw, dict):
        raise ComposeError(f"{where}.depends_on: a list of services or a map service -> {{condition: ...}}")
    out = {}
    for name, spec in raw.items():
        condition = (spec or {}).get("condition", "service_started")
        if condition not in CONDITIONS:
            raise ComposeError(f"{where}.depends_on.{name}: condition {condition!r} is not one of {CONDITIONS}")
        out[str(name)] = condition
    return out


def _argv(raw: Any, where: str) -> list[str]:
    if isinstance(raw, str):
        argv = shlex.split(raw)
    elif isinstance(raw, list) and raw:
        argv = [str(a) for a in raw]
    else:
        raise ComposeError(f"{where}.command: missing (every PaaS service runs a `paas ...` command)")
    if argv[0] != "paas" or len(argv) < 2:
        raise ComposeError(f"{where}.command: {argv!r} must start with `paas <sub-command>`")
    return argv


def health_service(test: Any) -> str | None:
    """SERVICE of a healthcheck `["CMD", "paas", "health", SERVICE, ...]` (or CMD-SHELL / a string)."""
    if test is None:
        return None
    if isinstance(test, str):
        args = shlex.split(test)
    else:
        args = [str(a) for a in test]
        if args and args[0] == "CMD-SHELL":
            args = shlex.split(" ".join(args[1:]))
        elif args and args[0] == "CMD":
            args = args[1:]
        elif args and args[0] == "NONE":
            return None
    if len(args) >= 3 and args[0] == "paas" and args[1] == "health" and not args[2].startswith("-"):
        return args[2]
    return None


def _volumes(raw: Any, where: str, base: Path) -> list[tuple[str, Path, bool]]:
    """(container path, host path, read-only) of bind mounts; named and anonymous volumes are ignored."""
    out = []
    for i, v in enumerate(raw or []):
        if isinstance(v, dict):
            if v.get("type", "bind") != "bind" or "source" not in v or "target" not in v:
                continue
            host, target, ro = str(v["source"]), str(v["target"]), bool(v.get("read_only"))
        else:
            parts = str(v).split(":")
            if len(parts) < 2:
                continue  # anonymous volume
            host, target = parts[0], parts[1]
            ro = len(parts) > 2 and "ro" in parts[2].split(",")
        if not (host.startswith((".", "/", "~"))):
            continue  # a named volume: container storage, nothing to map on the host
        if not target.startswith("/"):
            raise ComposeError(f"{where}.volumes[{i}]: container path {target!r} must be absolute")
        out.append((target.rstrip("/") or "/", (base / Path(host).expanduser()).resolve(), ro))
    return out


# ----------------------------------------------------------------------------- the plan


@dataclasses.dataclass(frozen=True)
class Service:
    """One compose service as written (after interpolation), not yet rewritten for the host."""

    name: str
    argv: list[str]
    environment: dict[str, str]
    depends_on: dict[str, str]
    health: str | None
    restart: RestartPolicy
    stop_grace: float
    replicas: int
    volumes: list[tuple[str, Path, bool]]


@dataclasses.dataclass(frozen=True)
class Replica:
    """One process to run: `name` is the service, `id` the log prefix (`planner-2` when scaled)."""

    name: str
    id: str
    index: int
    argv: list[str]
    environment: dict[str, str]
    depends_on: dict[str, str]
    health: str | None
    restart: RestartPolicy
    stop_grace: float
    instance: str | None = None

    def option(self, flag: str) -> str | None:
        """Value of `--flag VALUE` / `--flag=VALUE` in argv (the last one), or None."""
        found = None
        for i, a in enumerate(self.argv):
            if a == flag and i + 1 < len(self.argv):
                found = self.argv[i + 1]
            elif a.startswith(flag + "="):
                found = a.split("=", 1)[1]
        return found


@dataclasses.dataclass(frozen=True)
class Plan:
    """What `paas up` runs: replicas in start order, the bus endpoint, host ports, writable host folders."""

    replicas: list[Replica]
    endpoint: str | None
    ports: dict[tuple[str, int], int]
    folders: list[Path]

    def services(self) -> list[str]:
        return list(dict.fromkeys(r.name for r in self.replicas))

    def of(self, service: str) -> list[Replica]:
        return [r for r in self.replicas if r.name == service]


def load(path: str | Path, env: Mapping[str, str] | None = None) -> dict[str, Service]:
    """Services of a compose file, interpolated with `env` (default os.environ)."""
    path = Path(path)
    env = dict(os.environ if env is None else env)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ComposeError(f"{path}: {exc}") from None
    return parse(doc, env, base=path.resolve().parent, source=str(path))


def parse(doc: Any, env: Mapping[str, str], *, base: Path, source: str = "compose.yaml") -> dict[str, Service]:
    """Services of an already parsed compose document."""
    if not isinstance(doc, dict) or not isinstance(doc.get("services"), dict) or not doc["services"]:
        raise ComposeError(f"{source}: no `services:` map")
    services = {}
    for name, raw in doc["services"].items():
        where = f"{source}: services.{name}"
        raw = interpolate_tree(raw or {}, env, where)
        deploy = raw.get("deploy") or {}
        replicas = int(deploy.get("replicas", raw.get("scale", 1)))
        if replicas < 0:
            raise ComposeError(f"{where}: replicas must be >= 0")
        services[name] = Service(
            name=name,
            argv=_argv(raw.get("command"), where),
            environment=_environment(raw.get("environment"), where, env),
            depends_on=_depends_on(raw.get("depends_on"), where),
            health=health_service((raw.get("healthcheck") or {}).get("test")),
            restart=RestartPolicy.parse(raw.get("restart"), where),
            stop_grace=duration(raw.get("stop_grace_period", "10s"), f"{where}.stop_grace_period"),
            replicas=replicas,
            volumes=_volumes(raw.get("volumes"), where, base),
        )
    for s in services.values():
        for dep in s.depends_on:
            if dep not in services:
                raise ComposeError(f"{source}: services.{s.name}.depends_on names unknown service {dep!r}")
    return services


def start_order(deps: Mapping[str, Iterable[str]]) -> list[str]:
    """Services so that each comes after everything it depends on (ties in file order); raises on a cycle."""
    order: list[str] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: placed

    def visit(name: str, path: list[str]) -> None:
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            cycle = path[path.index(name) :] + [name]
            raise ComposeError(f"depends_on cycle: {' -> '.join(cycle)}")
        state[name] = 1
        for dep in deps[name]:
            visit(dep, [*path, name])
        state[name] = 2
        order.append(name)

    for name in deps:
        visit(name, [])
    return order


def select(services: Mapping[str, Service], wanted: Iterable[str] | None) -> list[str]:
    """`wanted` plus everything they depend on, transitively (all services when None), as compose does."""
    if not wanted:
        return list(services)
    out: list[str] = []
    todo = list(wanted)
    while todo:
        name = todo.pop()
        if name not in services:
            raise ComposeError(f"no service {name!r} in compose file (have {', '.join(services)})")
        if name not in out:
            out.append(name)
            todo.extend(services[name].depends_on)
    return [n for n in services if n in out]


_ENDPOINT = re.compile(r"\b(tcp|udp|tls|quic|ws)/(\[[^\]]*\]|[A-Za-z0-9_.\-]+):(\d+)")


def rewrite(
    text: str,
    own: str,
    services: Iterable[str],
    port_of: Callable[[str, int], int],
    volumes: list[tuple[str, Path, bool]],
) -> str:
    """One argument or env value for the host: endpoints to loopback ports, volume paths to host paths."""
    names = set(services)

    def endpoint(m: re.Match) -> str:
        proto, host, port = m[1], m[2], int(m[3])
        target = host if host in names else own if host in LOCAL_HOSTS else None
        if target is None:
            return m[0]  # some other host: leave it
        return f"{proto}/{LOOPBACK}:{port_of(target, port)}"

    text = _ENDPOINT.sub(endpoint, text)
    for container, host, _ro in volumes:
        for lead in ("", "="):
            prefix = lead + container
            i = text.find(prefix)
            if i >= 0 and (i == 0 or lead) and text[i + len(prefix) : i + len(prefix) + 1] in ("", "/"):
                text = text[:i] + lead + str(host) + text[i + len(prefix) :]
    return text


def plan(
    services: Mapping[str, Service],
    *,
    wanted: Iterable[str] | None = None,
    scale: Mapping[str, int] | None = None,
    free_port: Callable[[], int],
) -> Plan:
    """The replicas to run for `wanted` (and their dependencies), rewritten for this host, in start order."""
    scale = dict(scale or {})
    for name in scale:
        if name not in services:
            raise ComposeError(f"--scale {name}: no such service")
    chosen = select(services, wanted)
    order = start_order({n: [d for d in services[n].depends_on if d in chosen] for n in chosen})
    ports: dict[tuple[str, int], int] = {}

    def port_of(target: str, port: int) -> int:
        if (target, port) not in ports:
            ports[(target, port)] = free_port()
        return ports[(target, port)]

    replicas: list[Replica] = []
    folders: list[Path] = []
    endpoint = None
    for name in order:
        s = services[name]
        folders.extend(h for _, h, ro in s.volumes if not ro and h not in folders)
        n = scale.get(name, s.replicas)
        for i in range(1, n + 1):
            fix = lambda t, s=s: rewrite(t, s.name, services, port_of, s.volumes)  # noqa: E731
            argv = [fix(a) for a in s.argv]
            rid = name if n == 1 else f"{name}-{i}"
            r = Replica(
                name=name,
                id=rid,
                index=i,
                argv=argv,
                environment={k: fix(v) for k, v in s.environment.items()},
                depends_on=s.depends_on,
                health=s.health,
                restart=s.restart,
                stop_grace=s.stop_grace,
            )
            replicas.append(dataclasses.replace(r, instance=r.option("--instance")))
            if argv[1] == "router" and endpoint is None:
                listen = r.option("--listen") or r.option("-l")
                endpoint = listen if listen and listen.startswith(f"tcp/{LOOPBACK}:") else None
    return Plan(replicas, endpoint, ports, folders)
