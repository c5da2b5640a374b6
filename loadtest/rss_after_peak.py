#!/usr/bin/env python3
"""Memory given back after a peak: RSS of a viapoint process before, at and after a burst of worst-case bodies.

For each binary given (e.g. the mimalloc build and the system-allocator
build), starts `BIN serve` on a free loopback port, warms it up with --plans
(200) plans of examples/cx_right.json on two connections (their CPU time
per plan reported), then sends --concurrent (8) worst-case bodies at once, as
tests/service_memory.rs does: the 210 000-keyframe batch item (7.8 MB,
refused while scanned), the 256-scene batch asking for 2 000 frames each
(refused before planning), the 7 MB batch of 256 items of 256 keyframes
read in full and refused item by item, and a batch of 64 Cx scenes whose
16 MB answer is streamed and read in full — two of each. Then it idles
--idle seconds (10). RSS is VmRSS of /proc/PID/status; the peak is VmHWM,
reset before the burst (/proc/PID/clear_refs). Printed per binary and
round: RSS after warm-up, the peak, RSS 1 s, 5 s and --idle s after the
last answer, and the service's CPU time during the burst, as a Markdown
table. The machine should be otherwise idle for the CPU figures; the RSS
figures do not depend on it.

Standard library only. Example:

  cargo build --release
  cargo build --release --no-default-features --target-dir target/sysalloc
  loadtest/rss_after_peak.py target/release/viapoint target/sysalloc/release/viapoint
  loadtest/rss_after_peak.py --env MIMALLOC_PURGE_DELAY=0 target/release/viapoint
"""
import argparse
import http.client
import json
import os
import subprocess
import sys
import threading
import time

from vp_common import ROOT, free_port, status_kib, wait_listening  # a sibling module


def bodies():
    with open(os.path.join(ROOT, "examples", "cx_right.json")) as f:
        cx = json.load(f)
    frames = json.loads(json.dumps(cx))
    frames.setdefault("options", {}).update({"frames": 2000, "include_frames": True})
    kf = '{"time":0,"pose":{"r_elbow":[1,0]}}'
    full = [{"time": i, "pose": {"r_shoulder": [10.5, 20.25, 5.125], "r_elbow": [30.5, 0.0],
                                 "l_shoulder": [10.5, 20.25, 5.125], "l_elbow": [30.5, 0.0]}} for i in range(256)]
    compact = {"separators": (",", ":")}
    return {
        "hostile": ('{"requests":[{"keyframes":[' + ",".join([kf] * 210_000) + "]}]}").encode(),
        "frames": json.dumps({"requests": [frames] * 256}, **compact).encode(),
        "parsed": json.dumps({"requests": [{"skeleton": "nobody", "keyframes": full}] * 256}, **compact).encode(),
        "answer": json.dumps({"requests": [cx] * 64}, **compact).encode(),
    }, json.dumps(cx, **compact).encode()


def cpu_seconds(pid):
    """User + system CPU time of the process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def post(port, path, body, out):
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
        c.request("POST", path, body=body, headers={"content-type": "application/json"})
        r = c.getresponse()
        n = 0
        while True:
            chunk = r.read(1 << 16)
            if not chunk:
                break
            n += len(chunk)
        out.append((r.status, n))
        c.close()
    except OSError as e:
        out.append((f"error {e}", 0))


def measure(binary, env_extra, args, mix, plan):
    port = free_port()
    env = dict(os.environ, VIAPOINT_BIND=f"127.0.0.1:{port}", VIAPOINT_LOG="warn", VIAPOINT_SHUTDOWN_DRAIN_MS="0")
    env.update(env_extra)
    proc = subprocess.Popen([binary, "serve"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = []
    try:
        wait_listening(port)
        # Warm-up: ordinary plans on two connections, their CPU cost measured.
        cpu = cpu_seconds(proc.pid)
        warm = [threading.Thread(target=lambda: [post(port, "/v1/plan", plan, []) for _ in range(args.plans // 2)])
                for _ in range(2)]
        for t in warm:
            t.start()
        for t in warm:
            t.join()
        per_plan_ms = (cpu_seconds(proc.pid) - cpu) * 1e3 / max(args.plans // 2 * 2, 1)
        kinds = list(mix)
        for rnd in range(1, args.rounds + 1):
            time.sleep(1)
            before = status_kib(proc.pid, "VmRSS")
            try:
                with open(f"/proc/{proc.pid}/clear_refs", "w") as f:
                    f.write("5")
            except OSError:
                pass
            out = []
            threads = [threading.Thread(target=post, args=(port, "/v1/plan/batch", mix[kinds[i % len(kinds)]], out))
                       for i in range(args.concurrent)]
            started, cpu = time.monotonic(), cpu_seconds(proc.pid)
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            burst = time.monotonic() - started
            cpu = cpu_seconds(proc.pid) - cpu
            peak = status_kib(proc.pid, "VmHWM")
            done = time.monotonic()
            settled = {}
            for at in sorted({1, 5, args.idle}):
                time.sleep(max(0.0, done + at - time.monotonic()))
                settled[at] = status_kib(proc.pid, "VmRSS")
            statuses = sorted(str(s) for s, _ in out)
            rows.append((rnd, before, peak, settled, burst, cpu, per_plan_ms, statuses))
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("binaries", nargs="+", help="viapoint binaries to measure, one after the other")
    ap.add_argument("--env", action="append", default=[], metavar="NAME=VALUE",
                    help="environment for the service (repeatable), e.g. MIMALLOC_PURGE_DELAY=0")
    ap.add_argument("--concurrent", type=int, default=8, help="bodies sent at once (8)")
    ap.add_argument("--rounds", type=int, default=2, help="bursts per binary, each followed by the idle time (2)")
    ap.add_argument("--idle", type=int, default=10, help="seconds of idleness measured after each burst (10)")
    ap.add_argument("--plans", type=int, default=200, help="warm-up plans of examples/cx_right.json, CPU measured (200)")
    args = ap.parse_args()
    env_extra = dict(e.split("=", 1) for e in args.env)
    mix, plan = bodies()
    mib = lambda kib: f"{kib / 1024:.1f}"
    print(f"| binary | env | round | RSS before (MiB) | peak (MiB) | +1 s | +5 s | +{args.idle} s | burst (s) | burst CPU (s) | CPU per plan (ms) | answers |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for binary in args.binaries:
        for rnd, before, peak, settled, burst, cpu, per_plan_ms, statuses in measure(binary, env_extra, args, mix, plan):
            counts = {s: statuses.count(s) for s in sorted(set(statuses))}
            env_text = " ".join(args.env) or "-"
            print(f"| {binary} | {env_text} | {rnd} | {mib(before)} | {mib(peak)} | {mib(settled[1])} | "
                  f"{mib(settled[5])} | {mib(settled[args.idle])} | {burst:.1f} | {cpu:.2f} | {per_plan_ms:.2f} | "
                  f"{', '.join(f'{k}: {v}' for k, v in counts.items())} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
