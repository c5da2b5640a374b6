#!/usr/bin/env python3
"""Soak test: mixed load against one viapoint process, its RSS sampled every second.

Starts the binary ($VIAPOINT_BIN, default target/release/viapoint) on a free
loopback port, then for --seconds (600 by default) keeps --clients threads
sending a mix: valid plans, invalid bodies (malformed, null, duplicate
keys), oversized bodies (a head declaring 9 MiB: 413 before the body is
sent), the 256-scene batch asking for 2 000 frames each (refused), the
210 000-keyframe batch item (refused), small batches, slow clients (a head,
then a trickling body; a client that stops reading its answer) and stalled
batches (a 16-scene batch whose 4 MB streamed answer is not read for 2 s,
then dropped). RSS (VmRSS of /proc/PID/status) is sampled every second into
--out (CSV: seconds, rss_kib). At the end it prints the answers by kind and
status and the RSS after warm-up (the first --warmup seconds), and fails
(exit 1) if the RSS level (the median over a minute) at the end is more
than --max-growth (25 % by default) above the level just after the
warm-up, if any sample passes the memory bound of docs/service.md
(--max-rss-mib), or if the service answered any 5xx other than 503.

Standard library only. Example: loadtest/soak.py --seconds 30 --clients 4
"""
import argparse
import http.client
import json
import os
import random
import socket
import statistics
import subprocess
import sys
import threading
import time

from vp_common import HERE, ROOT, free_port, status_kib, wait_listening  # a sibling module


def bodies():
    with open(os.path.join(ROOT, "examples", "cx_right.json")) as f:
        cx = json.load(f)
    frames = json.loads(json.dumps(cx))
    frames.setdefault("options", {}).update({"frames": 2000, "include_frames": True})
    kf = '{"time":0,"pose":{"r_elbow":[1,0]}}'
    return {
        "valid": ("/v1/plan", json.dumps(cx).encode()),
        "batch": ("/v1/plan/batch", json.dumps({"requests": [cx] * 4}).encode()),
        "malformed": ("/v1/plan", b'{"keyframes": ['),
        "null": ("/v1/plan", json.dumps(dict(cx, skeleton=None)).encode()),
        "duplicate": ("/v1/plan", b'{"keyframes":[],"keyframes":[]}'),
        "stalled": ("/v1/plan/batch", json.dumps({"requests": [cx] * 16}).encode()),
        "frames": ("/v1/plan/batch", json.dumps({"requests": [frames] * 256}).encode()),
        "hostile": ("/v1/plan/batch", ('{"requests":[{"keyframes":[' + ",".join([kf] * 210_000) + "]}]}").encode()),
    }


class Counts:
    def __init__(self):
        self.lock = threading.Lock()
        self.by_status = {}
        self.by_kind = {}
        self.errors = 0

    def add(self, kind, status):
        with self.lock:
            self.by_status[status] = self.by_status.get(status, 0) + 1
            per = self.by_kind.setdefault(kind, {})
            per[status] = per.get(status, 0) + 1

    def error(self, kind):
        with self.lock:
            self.errors += 1
            per = self.by_kind.setdefault(kind, {})
            per["error"] = per.get("error", 0) + 1


def post(port, kind, path, body, counts):
    try:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
        c.request("POST", path, body=body, headers={"content-type": "application/json"})
        r = c.getresponse()
        r.read()
        counts.add(kind, r.status)
        c.close()
    except OSError:
        counts.error(kind)


def slow_client(port, counts):
    """A head, then a body that trickles (answered 408), or a client that stops reading."""
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=60)
        if random.random() < 0.5:
            s.sendall(b"POST /v1/plan HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\ncontent-length: 100\r\n\r\n{")
            time.sleep(2)
        else:
            s.sendall(b"GET /v1/skeletons HTTP/1.1\r\nhost: t\r\n\r\n")
            time.sleep(2)  # never reads the answer
        s.close()
        counts.add("slow", "slow")
    except OSError:
        counts.error("slow")


def oversized_client(port, counts):
    """A head declaring a 9 MiB body: refused (413) before a byte of it is read, so only the head is sent."""
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=60)
        s.sendall(b"POST /v1/plan HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\n"
                  + f"content-length: {9 * 1024 * 1024}\r\n\r\n".encode())
        head = s.recv(65536)
        s.close()
        counts.add("oversized", int(head.split(b" ", 2)[1]) if head.startswith(b"HTTP/1.1 ") else "no answer")
    except (OSError, ValueError, IndexError):
        counts.error("oversized")


def stalled_client(port, body, counts):
    """A batch whose streamed answer is not read for 2 s (a 4 KiB receive window), then dropped half-read."""
    try:
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.settimeout(60)
        s.connect(("127.0.0.1", port))
        s.sendall(b"POST /v1/plan/batch HTTP/1.1\r\nhost: t\r\ncontent-type: application/json\r\n"
                  + f"content-length: {len(body)}\r\n\r\n".encode() + body)
        time.sleep(2)
        head = s.recv(65536)
        s.close()
        counts.add("stalled", int(head.split(b" ", 2)[1]) if head.startswith(b"HTTP/1.1 ") else "no answer")
    except (OSError, ValueError, IndexError):
        counts.error("stalled")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=int, default=600)
    ap.add_argument("--warmup", type=int, default=60)
    ap.add_argument("--clients", type=int, default=8)
    ap.add_argument("--max-growth", type=float, default=0.25,
                    help="largest growth of the RSS level (median of a minute) from after the warm-up to the end")
    # docs/service.md "Memory": R0 + B + workers x W + S with the defaults (a worker per core).
    ap.add_argument("--max-rss-mib", type=float, default=25 + 128 + (os.cpu_count() or 1) * 8 + 32,
                    help="largest RSS at any sample, MiB (the bound of docs/service.md for the default settings)")
    ap.add_argument("--out", default=os.path.join(HERE, "out", "soak_rss.csv"))
    args = ap.parse_args()
    warmup = min(args.warmup, max(args.seconds // 3, 1))

    binary = os.environ.get("VIAPOINT_BIN", os.path.join(ROOT, "target", "release", "viapoint"))
    port = free_port()
    env = dict(os.environ, VIAPOINT_BIND=f"127.0.0.1:{port}", VIAPOINT_LOG="warn",
               VIAPOINT_SHUTDOWN_DRAIN_MS="0", VIAPOINT_BODY_TIMEOUT_MS="1000")
    proc = subprocess.Popen([binary, "serve"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_listening(port)
        mix = bodies()
        weights = {"valid": 40, "batch": 10, "malformed": 8, "null": 8, "duplicate": 8, "frames": 4,
                   "hostile": 2, "oversized": 4, "slow": 6, "stalled": 4}
        kinds = [k for k, w in weights.items() for _ in range(w)]
        counts = Counts()
        stop = time.monotonic() + args.seconds

        def client():
            while time.monotonic() < stop:
                kind = random.choice(kinds)
                if kind == "slow":
                    slow_client(port, counts)
                elif kind == "stalled":
                    stalled_client(port, mix[kind][1], counts)
                elif kind == "oversized":
                    oversized_client(port, counts)
                else:
                    path, body = mix[kind]
                    post(port, kind, path, body, counts)

        threads = [threading.Thread(target=client, daemon=True) for _ in range(args.clients)]
        for t in threads:
            t.start()
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
        samples = []
        started = time.monotonic()
        with open(args.out, "w") as f:
            f.write("seconds,rss_kib\n")
            while time.monotonic() < stop:
                time.sleep(1)
                t, r = round(time.monotonic() - started), status_kib(proc.pid, "VmRSS")
                samples.append((t, r))
                f.write(f"{t},{r}\n")
                f.flush()
        for t in threads:
            t.join(timeout=70)
        after = [r for t, r in samples if t > warmup]
        # Growth is judged on levels, not single samples: RSS swings by tens
        # of MiB within seconds as large bodies come and go (each within the
        # budget), so the median of the first minute after the warm-up is
        # compared with the median of the last minute.
        window = max(1, min(60, len(after) // 3))
        start = statistics.median(after[:window]) if after else 0
        end = statistics.median(after[-window:]) if after else 0
        peak = max(after) if after else 0
        print(f"answers: {dict(sorted(counts.by_status.items(), key=str))}; connection errors: {counts.errors}")
        for kind in sorted(counts.by_kind):
            per = counts.by_kind[kind]
            print(f"  {kind}: {sum(per.values())} ({', '.join(f'{k}: {v}' for k, v in sorted(per.items(), key=str))})")
        print(f"RSS after {warmup} s warm-up: median {start / 1024:.1f} MiB over the first {window} s, "
              f"{end / 1024:.1f} MiB over the last {window} s; min {min(after, default=0) / 1024:.1f}, "
              f"peak {peak / 1024:.1f} MiB (bound {args.max_rss_mib:.0f} MiB); samples in {args.out}")
        bad = {s: n for s, n in counts.by_status.items() if isinstance(s, int) and s >= 500 and s != 503}
        grew = start > 0 and end > start * (1 + args.max_growth)
        over = peak / 1024 > args.max_rss_mib
        ok = not bad and not grew and not over
        if bad:
            print(f"FAIL: server errors {bad}")
        if grew:
            print(f"FAIL: RSS grew more than {args.max_growth:.0%} after warm-up")
        if over:
            print(f"FAIL: RSS peaked over the memory bound of {args.max_rss_mib:.0f} MiB")
        return 0 if ok else 1
    finally:
        proc.terminate()
        proc.wait(timeout=30)


if __name__ == "__main__":
    sys.exit(main())
