"""`make demo` (`paas demo`): compose.yaml under the local runner, one recorded closed-loop scenario, planner answers."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.support.deployment import COMPOSE_START_ORDER
from tests.support.processes import REPO, child_env, paas_command


@pytest.mark.contract
@pytest.mark.timeout(240)
def test_demo_runs_the_compose_services_and_a_recorded_scenario(tmp_path: Path):
    out = subprocess.run(
        paas_command("demo", "--out", str(tmp_path)),
        capture_output=True,
        text=True,
        timeout=220,
        env=child_env(),
        cwd=REPO,
    )
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-3000:]
    text = out.stdout
    # the runner started every compose service in dependency order, each once the one before was healthy
    started = re.findall(r"^up\s+\| started (\S+) \(pid \d+\)", text, re.M)
    assert started == COMPOSE_START_ORDER, started
    assert started.index("simulator") > max(started.index("planner"), started.index("recorder"))
    assert started.index("pipeline") > started.index("perception") > started.index("simulator")
    for name in started:
        assert re.search(rf"^up\s+\| {name} healthy after", text, re.M), name
    # the example queries against the same planner
    assert text.count("status ok") >= 4, text
    assert "status fallback, mode emergency_stop" in text, "the boxed-in scene falls back"
    assert "mode following" in text and "served by" in text
    assert "70 cycles, 70 ok" in text, "the closed loop over Zenoh was answered every cycle"
    # the scenario's results and the recording
    # Over the bus the run is not bit-reproducible: now and then the ego, turning left inside the junction, and
    # an oncoming car waiting at its entry wait for each other until the route times out (README, known limits).
    # Required: the ego got through the red-light queue and into the junction, with no infraction but the timeout.
    result = re.search(
        r"^scenario red_light_queue .*? (completed|timeout): route completion ([\d.]+) %.*?infractions: (.*?); ",
        text,
        re.M,
    )
    assert result, "the closed-loop scenario's results were printed"
    end, completion, infractions = result.group(1), float(result.group(2)), result.group(3)
    assert completion >= 50.0, result.group(0)
    if end == "completed":
        assert completion == 100.0 and infractions == "none", result.group(0)
    else:
        assert re.fullmatch(r"route_timeout at [\d.]+ s", infractions), result.group(0)
    assert "restarts: none" in text
    rec = next(line for line in text.splitlines() if line.startswith("recording:"))
    path = Path(rec.split()[1])
    assert path.parent == tmp_path and path.suffix == ".mcap", rec
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    topics = {summary.channels[c].topic.split("/", 3)[-1]: n for c, n in counts.items()}
    assert topics.get("agent/trajectory", 0) > 100 and topics.get("ground_truth", 0) > 100, topics
    assert topics.get("predictions", 0) > 0, "the prediction service ran in the loop"
    # the agent saw the world through the sensors: LiDAR tracks and the camera's light states
    assert topics.get("sensors/lidar", 0) > 50 and topics.get("sensors/camera", 0) > 50, topics
    assert topics.get("perception/tracks", 0) > 50 and topics.get("perception/lights", 0) > 50, topics
    cmds = re.search(r"agent commands: (\d+): (\d+) from the planner", text)
    frames = re.search(r"frames answered: (\d+) of (\d+) \((\d+) by the hold a plan announced\)", text)
    assert cmds and frames, text
    assert int(frames[1]) == int(frames[2]) == topics["ground_truth"], "every frame answered"
    assert int(cmds[1]) + int(frames[3]) == topics["ground_truth"], "one command per frame not held as announced"
    # safe stops while localization converges at the start are by design; for want of a plan they are not
    no_plan = sum(int(n) for n in re.findall(r"^\s+(\d+) x planner", text, re.M))
    assert no_plan <= 0.02 * int(cmds[1]), f"the planner answered (nearly) every tick: {no_plan} safe stops"
    assert "all services stopped cleanly" in text
