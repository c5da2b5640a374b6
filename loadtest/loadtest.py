#!/usr/bin/env python3
"""The load test's runs, measurements and summary (loadtest/run.sh calls this).

Against one viapoint on loopback it generates the scenes (gen_scenes.py),
warms the service up, then runs wrk with rotate.lua once per row of RUNS:

- mix-c1, mix-c16, mix-c64: the mixed scenes on 1, 16 and 64 connections;
- cy-c64: the Cy-like scenes on 64 connections (the throughput target);
- mix-batch16, cy-batch16: /v1/plan/batch, 16 scenes a request;
- overload: the mix paced at about four times the capacity that mix-c64
  measured, on more connections than the service admits;
- retry-fairness: 200 connections (--fairness-connections) resending the
  slowest example the moment they are answered, for 30 s, while two more
  clients post the same scene and count their tries per answer: one waits
  the `Retry-After` of each 503, the other 20 ms (fairness()).

For each run it reports answers and plans per second, per-status counts and
latency percentiles (from rotate.lua), the service's CPU time per plan and
plans per second per core (from /proc/PID/stat), its peak RSS (VmHWM, reset
before each run), the load generator's own CPU, and checks the client's
counts against the service's /metrics: every request the service admitted
was answered to the client, every other one was a 503.

Every run is bounded in time (SECONDS, with wrk's -d as a backstop) and in
requests (MAX_REQUESTS). Only loopback addresses are accepted.
"""

import argparse
import http.client
import json
import os
import re
import resource
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
LOOPBACK = {"127.0.0.1", "localhost", "::1"}
CLK_TCK = os.sysconf("SC_CLK_TCK")


def get(url, timeout=5):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return r.read().decode()


def metrics(base):
    """The counters the checks compare, from /metrics."""
    text = get(base + "/metrics")
    out = {"requests": {}, "rejected": 0.0, "plans": {}}
    for line in text.splitlines():
        if line.startswith("viapoint_http_requests_total{"):
            labels = dict(re.findall(r'(\w+)="([^"]*)"', line))
            key = (labels.get("route"), labels.get("status"))
            out["requests"][key] = out["requests"].get(key, 0.0) + float(line.rsplit(" ", 1)[1])
        elif line.startswith("viapoint_pool_rejected_total"):
            out["rejected"] = float(line.rsplit(" ", 1)[1])
        elif line.startswith("viapoint_plans_total{"):
            outcome = re.search(r'outcome="([^"]*)"', line).group(1)
            out["plans"][outcome] = float(line.rsplit(" ", 1)[1])
    return out


def delta(after, before):
    req = {k: v - before["requests"].get(k, 0.0) for k, v in after["requests"].items()}
    return {"requests": {k: int(v) for k, v in req.items() if v},
            "rejected": int(after["rejected"] - before["rejected"]),
            "plans": {k: int(v - before["plans"].get(k, 0.0)) for k, v in after["plans"].items()
                      if v - before["plans"].get(k, 0.0)}}


class Process:
    """CPU time and resident memory of the service's process."""

    def __init__(self, pid):
        self.pid = pid

    def cpu_seconds(self):
        fields = open(f"/proc/{self.pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime

    def status_kib(self, key):
        for line in open(f"/proc/{self.pid}/status"):
            if line.startswith(key + ":"):
                return int(line.split()[1])
        return 0

    def reset_peak(self):
        """Resets VmHWM to the current RSS (Linux clear_refs 5); False if not allowed."""
        try:
            with open(f"/proc/{self.pid}/clear_refs", "w") as f:
                f.write("5")
            return True
        except OSError:
            return False


class RssSampler(threading.Thread):
    """Samples VmRSS every 50 ms: the peak where VmHWM cannot be reset."""

    def __init__(self, proc):
        super().__init__(daemon=True)
        self.proc, self.peak, self.stop = proc, 0, threading.Event()

    def run(self):
        while not self.stop.is_set():
            try:
                self.peak = max(self.peak, self.proc.status_kib("VmRSS"))
            except OSError:
                return
            self.stop.wait(0.05)


class ProbeSampler(threading.Thread):
    """Times GET /healthz every 200 ms during a run: what a liveness probe would see."""

    def __init__(self, base):
        super().__init__(daemon=True)
        self.base, self.times, self.failures, self.stop = base, [], 0, threading.Event()

    def run(self):
        while not self.stop.is_set():
            t = time.perf_counter()
            try:
                get(self.base + "/healthz", timeout=2)
                self.times.append(1000 * (time.perf_counter() - t))
            except OSError:
                self.failures += 1
            self.stop.wait(0.2)

    def summary(self):
        ts = sorted(self.times)
        return {"probes": len(ts), "failures": self.failures,
                "p50_ms": round(ts[len(ts) // 2], 2) if ts else None, "max_ms": round(ts[-1], 2) if ts else None}


def compilers_running():
    """rustc or cargo processes (others building on this machine skew the figures)."""
    found = []
    for name in ("rustc", "cargo"):
        r = subprocess.run(["pgrep", "-x", name], capture_output=True, text=True)
        found += [name] * len(r.stdout.split())
    return found


def machine_busy():
    """Busy and total CPU time of the whole machine, in seconds (from /proc/stat)."""
    f = [int(x) for x in open("/proc/stat").readline().split()[1:]]
    idle = f[3] + f[4]  # idle + iowait
    return (sum(f[:8]) - idle) / CLK_TCK


def busy_cores(seconds=2.0):
    b0 = machine_busy()
    time.sleep(seconds)
    return (machine_busy() - b0) / seconds


def wait_quiet(max_wait, idle_below=0.15):
    """Waits (at most max_wait seconds) until no compiler runs and the machine
    is idle: others building, testing or benchmarking here would take CPU
    from the service and the load generator. Returns what was seen."""
    start = time.time()
    while True:
        seen, load = compilers_running(), busy_cores()
        if (not seen and load < idle_below) or time.time() - start >= max_wait:
            break
        time.sleep(3)
    return {"waited_s": round(time.time() - start, 1), "compilers_at_start": seen,
            "busy_cores_before": round(load, 2), "quiet": not seen and load < idle_below,
            "loadavg": open("/proc/loadavg").read().split()[:3]}


def wrk(url, bodies, path, conns, seconds, max_requests, delay_ms=0, token=""):
    """Runs wrk with one connection per thread; returns rotate.lua's RESULT, wrk's text, its CPU."""
    cmd = ["wrk", f"-t{conns}", f"-c{conns}", f"-d{int(seconds + 5)}s", "--timeout", "10s",
           "-s", os.path.join(HERE, "rotate.lua"), url, "--",
           bodies, path, str(max_requests), str(conns), str(seconds), str(delay_ms)]
    if token:
        cmd.append(token)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if p.returncode != 0:
        raise RuntimeError(f"wrk failed ({p.returncode}): {p.stderr.strip()}")
    line = next(l for l in p.stdout.splitlines() if l.startswith("RESULT "))
    shown = " ".join(c if " " not in c else repr(c) for c in cmd[:-1 if token else None])
    return json.loads(line[len("RESULT "):]), p.stdout.replace(line, "").rstrip(), cpu, shown


def measure(args, proc, name, bodies, path, conns, seconds, scenes_per_request=1, delay_ms=0):
    quiet = wait_quiet(args.max_wait)
    before = metrics(args.url)
    reset = proc.reset_peak() if proc else False
    sampler = RssSampler(proc) if proc else None
    cpu0 = proc.cpu_seconds() if proc else None
    machine0 = machine_busy()
    probe = ProbeSampler(args.url)
    probe.start()
    if sampler:
        sampler.start()
    res, text, client_cpu, cmd = wrk(args.url, bodies, path, conns, seconds, args.max_requests, delay_ms, args.token)
    probe.stop.set()
    probe.join()
    if sampler:
        sampler.stop.set()
        sampler.join()
    cpu = proc.cpu_seconds() - cpu0 if proc else None
    machine_cpu = machine_busy() - machine0
    peak_kib = max(proc.status_kib("VmHWM") if reset else 0, sampler.peak) if proc else None
    # Let anything still computing finish before reading the counters (there
    # should be nothing: every thread stops right after an answer).
    for _ in range(50):
        if json.loads(get(args.url + "/readyz")).get("busy", 0) == 0:
            break
        time.sleep(0.1)
    served = delta(metrics(args.url), before)

    statuses = res["statuses"]
    ok = statuses.get("200", {}).get("count", 0)
    shed = statuses.get("503", {}).get("count", 0)
    plans = res["outcomes"]["collision_free"] + res["outcomes"]["unresolved"]
    route = path
    server_ok = served["requests"].get((route, "200"), 0)
    server_shed = served["requests"].get((route, "503"), 0)
    # Any other answer of the API (the script's own /readyz and /metrics reads do not count).
    other = {f"{r} {s}": n for (r, s), n in served["requests"].items()
             if r.startswith("/v1/") and (r, s) not in ((route, "200"), (route, "503"))}
    server_plans = sum(n for o, n in served["plans"].items() if o in ("collision_free", "unresolved"))
    errors = {k: v for k, v in res["errors"].items() if v and k != "status"}
    checks = {
        "client 200 = service 200": ok == server_ok,
        "client 503 = service 503 = rejected": shed == server_shed == served["rejected"],
        "plans seen by client = plans counted by service": plans == server_plans,
        "no other status, no socket error or timeout": not other and not errors
        and set(statuses) <= {"200", "503"},
    }
    row = {
        "name": name, "command": cmd, "connections": conns, "route": path, "scenes_per_request": scenes_per_request,
        "delay_ms": delay_ms, "conditions": quiet, "active_s": res["active_s"],
        "requests": res["answers"], "offered_per_s": res["answers"] / res["active_s"],
        "ok_per_s": ok / res["active_s"], "plans": plans, "plans_per_s": plans / res["active_s"],
        "statuses": statuses, "outcomes": res["outcomes"], "errors": res["errors"],
        "wrk_corrected_latency_ms": res["wrk_corrected_latency_ms"],
        "service": {"cpu_s": cpu, "cpu_ms_per_plan": (1000 * cpu / plans) if cpu and plans else None,
                    "plans_per_cpu_s": (plans / cpu) if cpu else None,
                    "cores_busy": (cpu / res["active_s"]) if cpu else None,
                    "peak_rss_mib": peak_kib / 1024 if peak_kib else None, "peak_from": "VmHWM" if reset else "VmRSS samples",
                    "counted": {"200": server_ok, "503": server_shed, "rejected": served["rejected"],
                                "plans": served["plans"], "other": other}},
        "healthz_during_run": probe.summary(),
        # Whatever else ran: the machine's busy time less the service's and wrk's.
        "machine_busy_cores": machine_cpu / res["active_s"],
        "other_cores": (machine_cpu - (cpu or 0) - client_cpu) / res["active_s"],
        "client_cpu_s": client_cpu, "checks": checks, "wrk_output": text,
    }
    print(line_of(row), flush=True)
    return row


class RetryingClient(threading.Thread):
    """One client posting `body` in a loop on one kept-alive connection; after
    a 503 it waits the answer's Retry-After (`wait_s` None) or `wait_s`
    seconds, then sends again. Counts the tries each answer took and the
    time from its first try to the answer."""

    def __init__(self, base, path, body, wait_s, token):
        super().__init__(daemon=True)
        u = urllib.parse.urlsplit(base)
        self.host, self.port, self.path, self.body, self.wait_s = u.hostname, u.port, path, body, wait_s
        self.headers = {"Content-Type": "application/json"}
        if token:
            self.headers["Authorization"] = "Bearer " + token
        self.stop = threading.Event()
        self.answers = []          # (tries, seconds from the first try to the answer)
        self.retry_after = {}      # Retry-After values seen, and how often
        self.pending_tries = 0     # tries of the answer still missing when the run ended
        self.errors, self.other = 0, {}

    def run(self):
        conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        tries, first = 0, None
        while not self.stop.is_set():
            if first is None:
                first = time.perf_counter()
            tries += 1
            try:
                conn.request("POST", self.path, self.body, self.headers)
                r = conn.getresponse()
                r.read()
            except (OSError, http.client.HTTPException):
                self.errors += 1
                conn.close()
                conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
                continue
            if r.status == 200:
                self.answers.append((tries, time.perf_counter() - first))
                tries, first = 0, None
            elif r.status == 503:
                ra = r.getheader("Retry-After", "1")
                self.retry_after[ra] = self.retry_after.get(ra, 0) + 1
                self.stop.wait(float(ra) if self.wait_s is None else self.wait_s)
            else:
                self.other[r.status] = self.other.get(r.status, 0) + 1
        self.pending_tries = tries
        conn.close()

    def summary(self):
        tries = sorted(t for t, _ in self.answers)
        waits = sorted(s for _, s in self.answers)
        total = sum(tries) + self.pending_tries
        pick = (lambda xs, q: xs[min(len(xs) - 1, int(q * len(xs)))] if xs else None)
        return {"answers": len(self.answers), "tries": total,
                "tries_per_answer": round(total / len(self.answers), 2) if self.answers else None,
                "tries_max": max(tries + [self.pending_tries]) if tries or self.pending_tries else 0,
                "tries_p50": pick(tries, 0.5), "tries_p99": pick(tries, 0.99),
                "unanswered_tries_at_end": self.pending_tries,
                "time_to_answer_p50_s": round(pick(waits, 0.5), 3) if waits else None,
                "time_to_answer_max_s": round(waits[-1], 3) if waits else None,
                "retry_after_seen": self.retry_after, "socket_errors": self.errors, "other_statuses": self.other}


def fairness(args, proc, conns):
    """Retry fairness under sustained overload: `conns` wrk connections resend
    the slowest example the moment they are answered (a 503 included), for
    --fairness-seconds; meanwhile one client honours Retry-After and another
    waits 20 ms after each 503 (the issue's starving client), each on its
    own connection, counting its tries per answer."""
    quiet = wait_quiet(args.max_wait)
    path = "/v1/plan"
    body = json.dumps(json.load(open(args.fairness_body)), separators=(",", ":"))
    bodies = os.path.join(args.out, "fairness.jsonl")
    with open(bodies, "w") as f:
        f.write((body + "\n") * 16)
    before = metrics(args.url)
    clients = {"honours Retry-After": RetryingClient(args.url, path, body, None, args.token),
               "waits 20 ms": RetryingClient(args.url, path, body, 0.02, args.token)}
    result = {}

    def load():
        result["wrk"] = wrk(args.url, bodies, path, conns, args.fairness_seconds, 10_000_000, 0, args.token)

    loader = threading.Thread(target=load, daemon=True)
    t0 = time.time()
    loader.start()
    # The overload established first (every connection has sent).
    time.sleep(1)
    for c in clients.values():
        c.start()
    # The clients stop when the load's connections do (wrk's own -d runs
    # a few seconds longer, idle, as a backstop): counted under load only.
    time.sleep(max(0.0, t0 + args.fairness_seconds - time.time()))
    for c in clients.values():
        c.stop.set()
    for c in clients.values():
        c.join()
    loader.join()
    res, text, client_cpu, cmd = result["wrk"]
    served = delta(metrics(args.url), before)
    ready = json.loads(get(args.url + "/readyz"))
    statuses = res["statuses"]
    row = {"name": f"retry-fairness-c{conns}", "command": cmd, "connections": conns, "conditions": quiet,
           "scene": os.path.relpath(args.fairness_body, os.path.dirname(HERE)), "active_s": res["active_s"],
           "places": ready["workers"] + ready["queue"], "load_statuses": statuses,
           "load_plans_per_s": statuses.get("200", {}).get("count", 0) / res["active_s"],
           "rejected_by_service": served["rejected"],
           "clients": {name: c.summary() for name, c in clients.items()}, "client_cpu_s": client_cpu,
           "wrk_output": text}
    ok, shed = statuses.get("200", {}), statuses.get("503", {})
    print(f"{row['name']:<12} load: 200 {ok.get('count', 0)} (p50 {ok.get('p50_ms')} p99 {ok.get('p99_ms')} ms), "
          f"503 {shed.get('count', 0)} | " + " | ".join(
              f"{name}: {s['answers']} answers in {s['tries']} tries ({s['tries_per_answer']} per answer, "
              f"max {s['tries_max']}), answered within {s['time_to_answer_max_s']} s"
              for name, s in row["clients"].items()), flush=True)
    return row


def fairness_markdown(rows):
    out = ["", "Retry fairness (tries per answer of one more client while the load's connections resend at once):", "",
           "| run | load conns | load 200 (p50 / p99 ms) | load 503 | client | answers | tries | tries per answer | max tries | slowest answer (s) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok, shed = r["load_statuses"].get("200", {}), r["load_statuses"].get("503", {}).get("count", 0)
        for name, s in r["clients"].items():
            out.append(f"| {r['name']} | {r['connections']} | {ok.get('count', 0)} ({ok.get('p50_ms')} / "
                       f"{ok.get('p99_ms')}) | {shed} | {name} | {s['answers']} | {s['tries']} | "
                       f"{s['tries_per_answer']} | {s['tries_max']} | {s['time_to_answer_max_s']} |")
    return "\n".join(out) + "\n"


def line_of(r):
    s = r["statuses"]
    ok = s.get("200", {})
    svc = r["service"]
    parts = [f"{r['name']:<12} c={r['connections']:<3} {r['requests']:>6} req in {r['active_s']:.1f}s",
             f"{r['plans_per_s']:7.0f} plans/s",
             f"200: {ok.get('count', 0)} p50 {ok.get('p50_ms')} p95 {ok.get('p95_ms')} p99 {ok.get('p99_ms')} ms"]
    if "503" in s:
        parts.append(f"503: {s['503']['count']} (p99 {s['503']['p99_ms']} ms), offered {r['offered_per_s']:.0f}/s")
    if svc["cpu_s"] is not None:
        parts.append(f"svc {svc['cpu_ms_per_plan']:.2f} CPU-ms/plan, {svc['plans_per_cpu_s']:.0f} plans/s/core, "
                     f"peak RSS {svc['peak_rss_mib']:.1f} MiB")
    parts.append(f"wrk CPU {r['client_cpu_s']:.1f}s, other {r['other_cores']:.2f} cores"
                 + ("" if r["conditions"]["quiet"] else " (machine was NOT quiet at start)"))
    h = r["healthz_during_run"]
    parts.append(f"/healthz max {h['max_ms']} ms ({h['failures']} failed)")
    parts.append("checks " + ("ok" if all(r["checks"].values()) else
                              "FAILED: " + ", ".join(k for k, v in r["checks"].items() if not v)))
    return " | ".join(parts)


def markdown(rows, machine):
    out = [f"Machine: {machine}", "",
           "| run | conns | requests | plans/s | 200 p50 / p95 / p99 (ms) | 503 | service CPU ms/plan | plans/s per core | peak RSS (MiB) | wrk cores | other cores | checks |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok, svc = r["statuses"].get("200", {}), r["service"]
        shed = r["statuses"].get("503", {}).get("count", 0)
        fmt = (lambda v, f: f.format(v) if v is not None else "n/a")
        out.append(f"| {r['name']} | {r['connections']} | {r['requests']} | {r['plans_per_s']:.0f} | "
                   f"{ok.get('p50_ms')} / {ok.get('p95_ms')} / {ok.get('p99_ms')} | {shed} | "
                   f"{fmt(svc['cpu_ms_per_plan'], '{:.3f}')} | {fmt(svc['plans_per_cpu_s'], '{:.0f}')} | "
                   f"{fmt(svc['peak_rss_mib'], '{:.1f}')} | {r['client_cpu_s'] / r['active_s']:.2f} | "
                   f"{r['other_cores']:.2f} | {'ok' if all(r['checks'].values()) else 'FAILED'} |")
    return "\n".join(out) + "\n"


def machine():
    model = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    mem = next((int(l.split()[1]) for l in open("/proc/meminfo") if l.startswith("MemTotal")), 0)
    return f"{os.cpu_count()} × {model}, {mem / 1024 / 1024:.0f} GiB, Linux {os.uname().release}"


def prepare_scenes(args):
    """Generates the scenes (gen_scenes.py) and the batch bodies, and warms the service up."""
    gen = [sys.executable, os.path.join(HERE, "gen_scenes.py"), "--url", args.url, "--out", args.out]
    if args.quick:
        gen += ["--mix", "128", "--cy", "64"]
    print("== generating scenes: " + " ".join(gen[1:]), flush=True)
    subprocess.run(gen, check=True, stdout=subprocess.DEVNULL)
    scenes = json.load(open(os.path.join(args.out, "scenes.json")))
    print(f"   {scenes['distinct_bodies']} distinct scenes; mix shares "
          + ", ".join(f"{b} {v['scenes']} ({v['plan_ms_mean']} ms)" for b, v in scenes["mix"]["shares"].items())
          + f"; Cy-like {scenes['cy']['scenes']} ({scenes['cy']['plan_ms_mean']} ms)", flush=True)

    mix, cy = os.path.join(args.out, "mix.jsonl"), os.path.join(args.out, "cy.jsonl")
    mix_b, cy_b = os.path.join(args.out, "mix-batch.jsonl"), os.path.join(args.out, "cy-batch.jsonl")
    with open(cy) as f, open(cy_b, "w") as g:
        lines = [l.strip() for l in f if l.strip()]
        for i in range(0, len(lines) - 15, 16):
            g.write('{"requests":[' + ",".join(lines[i:i + 16]) + "]}\n")

    print("== warm-up (not reported)", flush=True)
    wrk(args.url, mix, "/v1/plan", 16, 3, args.max_requests, 0, args.token)
    return scenes, mix, cy, mix_b, cy_b


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--pid", type=int, help="the service's process id, for CPU and memory figures")
    ap.add_argument("--out", default=os.path.join(HERE, "out"))
    ap.add_argument("--seconds", type=float, default=15, help="length of each measured run")
    ap.add_argument("--max-requests", type=int, default=200_000, help="cap of requests of each run")
    ap.add_argument("--max-wait", type=float, default=300, help="seconds to wait for compilers to finish")
    ap.add_argument("--overload-factors", default="4", help="comma-separated multiples of capacity to offer")
    ap.add_argument("--capacity", type=float, help="plans/s to overload from (default: what mix-c64 measured)")
    ap.add_argument("--quick", action="store_true", help="3-second runs and fewer scenes: a smoke test")
    ap.add_argument("--only", help="comma-separated run names")
    ap.add_argument("--token", default=os.environ.get("VIAPOINT_API_TOKEN", ""))
    ap.add_argument("--fairness-connections", default="200",
                    help="comma-separated connection counts of the retry-fairness runs")
    ap.add_argument("--fairness-seconds", type=float, default=30, help="length of each retry-fairness run")
    ap.add_argument("--fairness-body", default=os.path.join(os.path.dirname(HERE), "examples", "cz_left.json"),
                    help="the scene of the retry-fairness runs (default: the slowest example)")
    args = ap.parse_args()
    u = urllib.parse.urlsplit(args.url)
    if u.hostname not in LOOPBACK:
        sys.exit(f"refusing to load {u.hostname}: the load test targets loopback only")
    args.url = args.url.rstrip("/")
    if args.quick:
        args.seconds = 3
    os.makedirs(args.out, exist_ok=True)
    proc = Process(args.pid) if args.pid else None

    only = set(args.only.split(",")) if args.only else None
    # The retry-fairness runs post one example: no scenes to generate.
    scenes, mix, cy, mix_b, cy_b = None, None, None, None, None
    if not only or only - {"retry-fairness"}:
        scenes, mix, cy, mix_b, cy_b = prepare_scenes(args)

    runs = [("mix-c1", mix, "/v1/plan", 1, 1), ("cy-c1", cy, "/v1/plan", 1, 1), ("mix-c16", mix, "/v1/plan", 16, 1),
            ("mix-c64", mix, "/v1/plan", 64, 1), ("cy-c64", cy, "/v1/plan", 64, 1),
            ("mix-batch16", mix_b, "/v1/plan/batch", 4, 16), ("cy-batch16", cy_b, "/v1/plan/batch", 4, 16)]
    rows = []
    for name, bodies, path, conns, per in runs:
        if only and name not in only:
            continue
        rows.append(measure(args, proc, name, bodies, path, conns, args.seconds, per))

    if not only or "overload" in only:
        base = next((r for r in rows if r["name"] == "mix-c64"), None)
        capacity = args.capacity or (base["plans_per_s"] if base else None)
        if not capacity:
            sys.exit("overload needs a capacity: run mix-c64 with it, or give --capacity")
        ready = json.loads(get(args.url + "/readyz"))
        places = ready["workers"] + ready["queue"]
        for factor in [float(f) for f in args.overload_factors.split(",")]:
            target = factor * capacity
            # Closed loop, paced: each connection waits ~delay after an answer.
            # Admitted requests (about 1/factor of them) wait about
            # places/capacity in the queue; shed ones return at once.
            conns = 128
            while True:
                delay_ms = 1000 * (conns / target - (1 / factor) * places / capacity)
                if delay_ms >= 2 or conns >= 512:
                    break
                conns *= 2
            name = "overload" if factor == 4 else f"overload-x{factor:g}"
            row = measure(args, proc, name, mix, "/v1/plan", conns, args.seconds, 1, max(1, round(delay_ms)))
            row["overload"] = {"factor": factor, "capacity_plans_per_s": capacity, "target_per_s": target,
                               "offered_x_capacity": row["offered_per_s"] / capacity, "places": places,
                               "queue_drain_at_capacity_ms": 1000 * places / capacity}
            print(f"   offered {row['offered_per_s']:.0f}/s = {row['overload']['offered_x_capacity']:.1f} × capacity "
                  f"({capacity:.0f} plans/s); admission holds {places}; draining them at capacity takes "
                  f"{row['overload']['queue_drain_at_capacity_ms']:.0f} ms", flush=True)
            rows.append(row)

    fair = []
    if not only or "retry-fairness" in only:
        if args.quick:
            args.fairness_seconds = 5
        for conns in [int(c) for c in args.fairness_connections.split(",")]:
            fair.append(fairness(args, proc, conns))

    result = {"machine": machine(), "url": args.url, "scenes": scenes, "runs": rows, "retry_fairness": fair}
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(result, f, indent=2, default=str)
    md = markdown(rows, result["machine"]) + (fairness_markdown(fair) if fair else "")
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(md)
    print("\n== summary (also in " + os.path.join(args.out, "summary.md") + ")\n" + md)
    if not all(all(r["checks"].values()) for r in rows):
        sys.exit("some checks failed: see above")


if __name__ == "__main__":
    main()
