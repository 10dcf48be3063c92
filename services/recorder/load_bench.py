"""`paas bench recorder [--seconds 60] [--json]`: does `paas record` keep every message under load?

A real router and a real `paas record` process on loopback; this process publishes, for `--seconds`,
the issue's realistic mix on three keys of one session (keys.session(sid, ...)):
  lidar   0.8 MB at 10 Hz   (a 64-beam sweep of float32 x, y, z, intensity is ~1-2 MB; 0.8 MB as asked)
  camera  0.7 MB at 10 Hz   (a compressed 1080p frame)
  small   2,000 messages/s of ~60 B (ticks, states, small control messages)
each payload a msgpack map {seq, stamp, data} (data fresh random bytes per message, so compression
cannot hide volume),
put with CongestionControl.BLOCK and RELIABLE (what the services use for data that must not be lost).
Then the recorder is stopped with SIGTERM (it writes the summary) and the file is read back with the
`mcap` package: per stream, published vs recorded, lost (sequence numbers missing), duplicates; the
file size, the write rate, and the delivery latency (recorder receive time - publish stamp).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

import msgpack
import numpy as np
import zenoh

from paas.launcher import ServiceProcess, endpoint, free_port, paas_command, start_router
from schemas import keys
from services.recorder.core import read_messages

STREAMS = {  # name: (payload bytes, messages per second)
    "lidar": (800_000, 10.0),
    "camera": (700_000, 10.0),
    "small": (40, 2000.0),
}


def _publish_stream(
    pub: zenoh.Publisher, size: int, rate: float, seconds: float, t0: float, sent: Counter, name: str
) -> None:
    rng = np.random.default_rng(sorted(STREAMS).index(name))
    n = round(rate * seconds)
    burst = max(1, round(rate / 500))  # fast streams go in small bursts (sleep granularity ~1-2 ms)
    for i in range(n):
        due = t0 + i / rate
        if i % burst == 0:
            pause = due - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
        data = rng.bytes(size)  # fresh random bytes per message: nothing for the compressor to share
        pub.put(msgpack.packb({"seq": i, "stamp": time.time(), "data": data}, use_bin_type=True))
        sent[name] += 1


def run(seconds: float, *, out: Path, compression: str = "zstd", timeout: float = 30.0) -> dict:
    """Run the load and read the file back; returns the measured numbers."""
    ep = endpoint(free_port())
    router, session, watch = start_router(ep, instance="bench-router")
    sid = f"bench-{os.getpid()}"
    recorder = ServiceProcess(
        "bench-recorder",
        paas_command(
            "record",
            str(out),
            "--keys",
            keys.session_all(sid),
            "--connect",
            ep,
            "--instance",
            "bench-recorder",
            "--compression",
            compression,
            "--no-map",
            "--log-level",
            "warning",
        ),
    )
    sent: Counter[str] = Counter()
    key_of = {name: keys.session(sid, "bench", name) for name in STREAMS}
    try:
        watch.wait_for(keys.alive("recorder", "bench-recorder"), timeout=timeout, proc=recorder)
        pubs = {
            name: session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE
            )
            for name, key in key_of.items()
        }
        t0 = time.perf_counter() + 0.2
        threads = [
            threading.Thread(target=_publish_stream, args=(pubs[n], size, rate, seconds, t0, sent, n), daemon=True)
            for n, (size, rate) in STREAMS.items()
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        publish_s = time.perf_counter() - t0
        time.sleep(1.0)  # the last samples cross the router (no receipt to wait on)
        for p in pubs.values():
            p.undeclare()
        t_stop = time.perf_counter()
        rc = recorder.terminate(timeout=timeout)
        close_s = time.perf_counter() - t_stop
        log = recorder.log()
    finally:
        recorder.stop()
        recorder.cleanup()
        watch.close()
        session.close()
        router.stop()
        router.cleanup()

    seqs: dict[str, list[int]] = defaultdict(list)
    latency: list[float] = []
    name_of = {key: name for name, key in key_of.items()}
    payload_bytes = 0
    for _schema, channel, message in read_messages(out):
        doc = msgpack.unpackb(message.data)
        seqs[name_of.get(channel.topic, channel.topic)].append(doc["seq"])
        latency.append(message.log_time / 1e9 - doc["stamp"])
        payload_bytes += len(message.data)
    size = out.stat().st_size
    streams = {}
    for name, (msg_size, rate) in STREAMS.items():
        got = seqs.get(name, [])
        unique = set(got)
        streams[name] = {
            "payload_bytes": msg_size,
            "rate_hz": rate,
            "published": sent[name],
            "recorded": len(got),
            "lost": sent[name] - len(unique & set(range(sent[name]))),
            "duplicates": len(got) - len(unique),
        }
    lat = np.array(latency) * 1e3 if latency else np.zeros(1)
    return {
        "seconds": seconds,
        "publish_s": publish_s,
        "recorder_exit": rc,
        "recorder_close_s": close_s,
        "recorder_log_tail": log[-2000:] if rc != 0 or "Traceback" in log else "",
        "compression": compression,
        "streams": streams,
        "published": sum(sent.values()),
        "recorded": sum(len(v) for v in seqs.values()),
        "lost": sum(s["lost"] for s in streams.values()),
        "file_bytes": size,
        "payload_bytes": payload_bytes,
        "write_rate_mb_s": size / 1e6 / publish_s,
        "payload_rate_mb_s": payload_bytes / 1e6 / publish_s,
        "latency_ms": {
            "p50": float(np.percentile(lat, 50)),
            "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()),
        },
    }


def table(r: dict) -> str:
    lines = [
        f"recorder under load: {r['seconds']:g} s, compression {r['compression']}, published in {r['publish_s']:.1f} s",
        f"{'stream':<8} {'size':>10} {'rate':>8} {'published':>10} {'recorded':>9} {'lost':>5} {'dup':>4}",
    ]
    for name, s in r["streams"].items():
        lines.append(
            f"{name:<8} {s['payload_bytes']:>8} B {s['rate_hz']:>6g}/s {s['published']:>10} {s['recorded']:>9}"
            f" {s['lost']:>5} {s['duplicates']:>4}"
        )
    lat = r["latency_ms"]
    lines += [
        f"{'total':<8} {'':>10} {'':>8} {r['published']:>10} {r['recorded']:>9} {r['lost']:>5}",
        f"file {r['file_bytes'] / 1e6:.1f} MB, written at {r['write_rate_mb_s']:.1f} MB/s (payload"
        f" {r['payload_rate_mb_s']:.1f} MB/s); delivery latency p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms,"
        f" max {lat['max']:.1f} ms; recorder exit {r['recorder_exit']} after SIGTERM in {r['recorder_close_s']:.2f} s",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="paas bench recorder", description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=60.0, help="publishing time, s (default 60)")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    p.add_argument("--out", help="MCAP file to write (default: a temporary file, removed)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="paas-bench-rec-") as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "load.mcap"
        result = run(args.seconds, out=out, compression=args.compression)
    print(json.dumps(result, indent=2) if args.json else table(result))
    return 0 if result["lost"] == 0 and result["recorder_exit"] == 0 else 1
