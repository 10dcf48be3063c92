"""compose.yaml end to end with real Docker: build the image, `docker-compose up` one scenario, check, tear down.

    python -m tests.compose.e2e [--scenario red_light_queue] [--keep]
    PAAS_COMPOSE_E2E=1 pytest -q tests/compose          # the same, as a test

Works without a container registry: the base image is made with `debootstrap` (Debian bookworm,
Python 3.11) and `docker import` unless `--base IMAGE` names one already there; the Python
dependencies are downloaded on the host (`pip download`, the host's package index / wheel cache) into
the build context's `wheels/`, so the build itself needs no network. The context is a fresh copy of
the repository's tracked and untracked-but-not-ignored files. When no Docker daemon answers and this
runs as root, it starts one: `dockerd --storage-driver=overlay2 --iptables=false --bridge=none`, or
with vfs where overlay2 cannot start or run containers. Skips (exit 77) when the Docker root lacks the
disk the containers need (vfs copies the ~2 GB image into each of them).

Checks: the simulator exited 0 with its route completed and no late tick; the recording (written by
the recorder container into the mounted PAAS_OUT) holds the expected channels; the planner answered
every tick (one agent command per ground-truth frame, a reply to every plan request, no safe stop for
want of a plan - the pipeline's safe stops while localization converges at the start are allowed); with `--planners N` (`--scale planner=N`, default 2) the replies came from N replicas (they
share the queries). Prints the time of each phase.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
COMPOSE = REPO / "compose.yaml"
BASE_TAG = "paas-base:bookworm"
IMAGE = "paas:latest"
PROJECT = "paas-e2e"
LABEL = "org.paas.project=paas"  # the Dockerfile labels both its stages with it
MIRROR = "http://deb.debian.org/debian"
EXPECTED_CHANNELS = {
    "clock",
    "ground_truth",
    "route",
    "map",
    "metrics",
    "agent/trajectory",
    "planner/request",
    "planner/reply",
    "predictions",
    "localization/estimate",
    "sensors/lidar",
    "sensors/camera",
    "perception/tracks",
    "perception/lights",
}


def _run(cmd: list[str], *, timeout: float = 600, check: bool = True, **kw) -> subprocess.CompletedProcess:
    print("$ " + " ".join(cmd), flush=True)
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    if check and result.returncode != 0:
        raise RuntimeError(
            f"{' '.join(cmd)} failed ({result.returncode}):\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
        )
    return result


def _daemon_up() -> bool:
    if shutil.which("docker") is None:
        return False
    return subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode == 0


# overlay2 shares the image's layers between containers; vfs (the fallback where overlay mounts fail)
# copies the whole image per container: ~2 GB each, ten containers, which a small CI disk cannot hold.
STORAGE_DRIVERS = ("overlay2", "vfs")
_started: dict = {}  # the dockerd this module started: {"proc": Popen, "driver": str}


def _start_dockerd(driver: str) -> str | None:
    """Start dockerd with this storage driver; None once it answers, else why not."""
    log = open(Path(tempfile.gettempdir()) / "paas-e2e-dockerd.log", "ab")  # noqa: SIM115 - the daemon keeps it
    proc = subprocess.Popen(
        ["dockerd", f"--storage-driver={driver}", "--iptables=false", "--bridge=none"],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    for _ in range(60):
        if _daemon_up():
            print(f"started dockerd (pid {proc.pid}, storage driver {driver}; log {log.name})", flush=True)
            _started.update(proc=proc, driver=driver)
            return None
        if proc.poll() is not None:
            break
        time.sleep(0.5)
    tail = Path(log.name).read_text(errors="replace")[-1500:]
    _stop_started_dockerd(proc)
    return f"dockerd --storage-driver={driver} could not start here (exit {proc.poll()}):\n{tail}"


def _stop_started_dockerd(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
    _started.clear()


def docker_unavailable(*, start: bool = True) -> str | None:
    """None when a Docker daemon answers (started here when needed and possible), else why not."""
    missing = [b for b in ("docker", "docker-compose") if shutil.which(b) is None]
    if missing:
        return f"{', '.join(missing)} not installed (apt-get install docker.io docker-compose debootstrap)"
    if _daemon_up():
        return None
    if not start:
        return "no Docker daemon answers (docker info failed)"
    if shutil.which("dockerd") is None:
        return "no Docker daemon answers and dockerd is not installed"
    if os.geteuid() != 0:
        return "no Docker daemon answers and starting dockerd needs root"
    reasons = []
    for driver in STORAGE_DRIVERS:
        reason = _start_dockerd(driver)
        if reason is None:
            return None
        reasons.append(reason)
    return "\n".join(reasons)


def _docker_info(field: str) -> str:
    return _run(["docker", "info", "--format", "{{." + field + "}}"], timeout=60).stdout.strip()


def _image_exists(tag: str) -> bool:
    return subprocess.run(["docker", "image", "inspect", tag], capture_output=True).returncode == 0


def _containers_run(tag: str) -> bool:
    probe = ["docker", "run", "--rm", "--network", "none", tag, "python3", "-c", "print('ok')"]
    return subprocess.run(probe, capture_output=True, text=True, timeout=300).stdout.strip() == "ok"


def ensure_base_image(tag: str = BASE_TAG) -> float:
    """A bookworm image with python3 + venv that runs containers (s spent; 0 if it was there and runs).

    Made by debootstrap + docker import. Where the dockerd started here uses overlay2 but a container
    cannot run on it, that daemon is replaced by a vfs one and the image is made again there."""
    t0 = time.perf_counter()
    _make_base_image(tag)
    if not _containers_run(tag):
        if _started.get("driver") != "overlay2":
            raise RuntimeError(f"a container of {tag} does not run on this Docker daemon")
        print("overlay2: containers do not run here; restarting dockerd with vfs", flush=True)
        _stop_started_dockerd(_started["proc"])
        reason = _start_dockerd("vfs")
        if reason:
            raise RuntimeError(reason)
        _make_base_image(tag)
        if not _containers_run(tag):
            raise RuntimeError(f"a container of {tag} does not run on this Docker daemon (vfs)")
    return time.perf_counter() - t0


def _make_base_image(tag: str) -> None:
    if _image_exists(tag):
        return
    if shutil.which("debootstrap") is None:
        raise RuntimeError("no base image and no debootstrap (apt-get install debootstrap)")
    with tempfile.TemporaryDirectory(prefix="paas-rootfs-") as root:
        _run(
            [
                "debootstrap",
                "--variant=minbase",
                "--include=python3,python3-venv,passwd,ca-certificates",
                "bookworm",
                root,
                MIRROR,
            ],
            timeout=1200,
        )
        tar = subprocess.Popen(["tar", "-C", root, "-c", "."], stdout=subprocess.PIPE)
        imp = subprocess.run(["docker", "import", "-", tag], stdin=tar.stdout, capture_output=True, text=True)
        tar.wait()
        if imp.returncode != 0:
            raise RuntimeError(f"docker import failed: {imp.stderr}")


def disk_shortfall(planners: int, *, margin_bytes: float = 2e9) -> str | None:
    """None when the Docker root has room for the compose run, else how much is missing and why.

    vfs copies the image into every container; overlay2 only adds each container's writable layer."""
    size = int(_run(["docker", "image", "inspect", "-f", "{{.Size}}", IMAGE]).stdout.strip())
    services = _run(["docker-compose", "-f", str(COMPOSE), "config", "--services"]).stdout.split()
    containers = len(services) + planners - 1
    driver = _docker_info("Driver")
    need = margin_bytes + (containers * size if driver == "vfs" else 0)
    free = shutil.disk_usage(_docker_info("DockerRootDir")).free
    if free >= need:
        return None
    return (
        f"{free / 1e9:.1f} GB free under the Docker root, {need / 1e9:.1f} GB needed "
        f"({containers} containers of a {size / 1e9:.2f} GB image, storage driver {driver})"
    )


def build_context(dest: Path) -> None:
    """Tracked + untracked-not-ignored files of the repository, and every wheel the install needs."""
    files = _run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO).stdout.split("\0")
    for rel in filter(None, files):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    wheels = dest / "wheels"
    pip = [sys.executable, "-m", "pip", "download", "--quiet", "-d", str(wheels)]
    _run([*pip, str(dest), "setuptools>=77", "wheel"], timeout=1200)
    for leftover in wheels.glob("paas-*"):
        leftover.unlink()


def build(base: str) -> float:
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="paas-ctx-") as ctx:
        build_context(Path(ctx))
        _run(
            ["docker", "build", "--network", "host", "--build-arg", f"BASE_IMAGE={base}", "-t", IMAGE, ctx],
            timeout=1800,
        )
    # the image this build replaced (and the build stage) are left untagged: drop ours, keep everyone else's
    _run(["docker", "image", "prune", "-f", "--filter", f"label={LABEL}"], timeout=600)
    return time.perf_counter() - t0


def _compose(*args: str, env: dict[str, str], timeout: float = 600, check: bool = True):
    return _run(["docker-compose", "-f", str(COMPOSE), "-p", PROJECT, *args], env=env, timeout=timeout, check=check)


def up_one_scenario(out: Path, scenario: str, *, planners: int = 1, timeout: float = 600) -> dict:
    """`docker-compose up -d`, wait for the simulator container, stop (the recorder finalises), collect, down."""
    from paas.runner.cli import _speed_cap

    session = f"e2e-{uuid.uuid4().hex[:6]}"
    # lockstep: the simulator waits for each answer, so a longer planner timeout changes no result, it only
    # keeps a loaded CI machine (containers on 2 shared cores) from turning slow replies into safe stops
    env = dict(os.environ, PAAS_OUT=str(out), PAAS_SESSION=session, PAAS_SCENARIO=scenario, PAAS_PLANNER_TIMEOUT="1.0")
    # vfs copies the whole image per container (torch makes it large): give the Docker API time on a busy host.
    env.setdefault("COMPOSE_HTTP_TIMEOUT", "600")
    cap = _speed_cap(REPO, scenario)
    if cap is not None:
        env["PAAS_SPEED_CAP"] = f"{cap:g}"
    with socket.socket() as s:
        if s.connect_ex(("127.0.0.1", 7447)) == 0:
            raise RuntimeError("127.0.0.1:7447 is in use on this host; compose publishes the router there")
    timings = {}
    t0 = time.perf_counter()
    try:
        _compose("up", "-d", "--no-build", "--scale", f"planner={planners}", env=env, timeout=timeout)
        timings["up_healthy_s"] = time.perf_counter() - t0
        sim = _compose("ps", "-q", "simulator", env=env).stdout.strip()
        code = int(_run(["docker", "wait", sim], timeout=timeout).stdout.strip())
        timings["scenario_s"] = time.perf_counter() - t0 - timings["up_healthy_s"]
        _compose("stop", "-t", "20", env=env)
        logs = _compose("logs", "--no-color", env=env, check=False).stdout
        ps = _compose("ps", env=env, check=False).stdout
    finally:
        _compose("down", "-v", "--remove-orphans", env=env, check=False)
    timings["total_s"] = time.perf_counter() - t0
    return {
        "session": session,
        "simulator_exit": code,
        "logs": logs,
        "ps": ps,
        "timings": timings,
        "planners": planners,
    }


def _served_by(recording: Path, session: str) -> dict[str, int]:
    """Plan replies per answering planner instance (container hostname-pid), from the recording."""
    import msgspec

    from schemas import keys
    from services.recorder.core import read_messages

    topic = keys.session_planner_reply(session)
    counts: dict[str, int] = {}
    for _schema, channel, message in read_messages(recording):
        if channel.topic == topic:
            who = str(msgspec.msgpack.decode(message.data).get("served_by", ""))
            counts[who] = counts.get(who, 0) + 1
    return counts


def check(out: Path, run: dict) -> list[str]:
    """Problems found (empty: all good)."""
    from paas.runner import report

    problems = []
    session = run["session"]
    if run["simulator_exit"] != 0:
        problems.append(f"simulator exited {run['simulator_exit']}")
    results = out / f"{session}.results.json"
    if not results.exists():
        return [*problems, f"no results file {results}"]
    m = report.read_metrics(results)
    print(report.format_metrics(m))
    # Over the bus the run is not bit-reproducible: now and then the ego, turning left inside the junction,
    # and an oncoming car waiting at its entry wait for each other until the route times out (README, known
    # limits). What the deployment must show: the ego drove through the red-light queue and the junction entry,
    # and nothing else ended the route.
    if m.end not in ("completed", "timeout") or m.route_completion < 50.0:
        problems.append(f"route ended {m.end} at RC {m.route_completion:.1f} % (want completed, or timeout past 50 %)")
    if any(i.kind != "route_timeout" for i in m.infractions):
        problems.append(f"infractions: {[i.kind for i in m.infractions]}")
    if m.late_ticks:
        problems.append(f"{m.late_ticks} late ticks: the agent did not answer every tick in time")
    recording = out / f"{session}.mcap"
    if not recording.exists():
        return [*problems, f"no recording {recording}"]
    rec = report.read_recording(recording, session)
    print(report.format_recording(rec))
    missing = EXPECTED_CHANNELS - set(rec.channels)
    if missing:
        problems.append(f"recording lacks channels {sorted(missing)}")
    frames, commands = rec.channels.get("ground_truth", 0), rec.channels.get("agent/trajectory", 0)
    if frames == 0 or rec.frames != frames or rec.answered != frames or commands + rec.announced != frames:
        problems.append(
            f"{rec.answered} of {frames} ground-truth frames answered ({commands} agent commands, "
            f"{rec.announced} frames held as a plan announced)"
        )
    requests, replies = rec.channels.get("planner/request", 0), rec.channels.get("planner/reply", 0)
    if requests == 0 or replies != requests:
        problems.append(f"the planner answered {replies} of {requests} plan requests")
    planner_stops = {k: n for k, n in rec.commands.items() if k[1] != "planner" and k[2].startswith("planner")}
    if planner_stops:
        problems.append(f"safe stops because the planner did not answer: {planner_stops}")
    served = _served_by(recording, session)
    print(f"plan replies served by: {served}")
    if len(served) != run["planners"]:
        problems.append(f"{run['planners']} planner replicas, but replies came from {sorted(served)}")
    if "Traceback" in run["logs"]:
        problems.append("a traceback in the container logs")
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.compose.e2e", description=__doc__)
    p.add_argument("--scenario", default="red_light_queue")
    p.add_argument("--base", default=None, help=f"base image (default: {BASE_TAG}, made with debootstrap)")
    p.add_argument("--skip-build", action="store_true", help=f"use the existing {IMAGE}")
    p.add_argument("--planners", type=int, default=2, help="planner replicas (docker-compose --scale planner=N)")
    p.add_argument("--json", dest="json_out", help="write the timings and problems as JSON here")
    args = p.parse_args(argv)
    reason = docker_unavailable(start=True)
    if reason:
        print(f"SKIP: {reason}", file=sys.stderr)
        return 77
    t0 = time.perf_counter()
    timings = {}
    base = args.base or BASE_TAG
    if args.base is None:
        timings["base_image_s"] = ensure_base_image(base)
    if not args.skip_build:
        timings["build_s"] = build(base)
    shortfall = disk_shortfall(args.planners)
    if shortfall:
        print(f"SKIP: {shortfall}", file=sys.stderr)
        return 77
    with tempfile.TemporaryDirectory(prefix="paas-e2e-out-") as out:
        os.chmod(out, 0o777)  # the image runs as uid 10001
        run = up_one_scenario(Path(out), args.scenario, planners=args.planners)
        timings.update(run["timings"])
        problems = check(Path(out), run)
    timings["all_s"] = time.perf_counter() - t0
    print("timings: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()))
    if problems:
        print("--- container logs (tail) ---\n" + run["logs"][-6000:])
        print("PROBLEMS:\n  " + "\n  ".join(problems))
    else:
        print("compose end to end: OK")
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"timings": timings, "problems": problems}, indent=2))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
