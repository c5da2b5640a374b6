#!/usr/bin/env python3
"""Consistency checks of deploy/ against the code and the README.

    python3 deploy/check.py BASE.yaml PRODUCTION.yaml

BASE.yaml and PRODUCTION.yaml are `kustomize build` output of
deploy/kubernetes/base and deploy/kubernetes/overlays/production (the schema
validation is kubernetes-validate's job, in .ci/deploy-check). This script
checks what no schema knows:

- deploy/Dockerfile builds with the README's cargo command, copies the
  binary Cargo.toml names from target/release/, listens on the port of the
  service's default bind (src/service/settings.rs) on every interface, and
  probes a health route the router really serves without a token; its base
  image's Rust is at least Cargo.toml's rust-version; it runs as a numeric
  non-root user; its .dockerignore keeps what the build reads;
- the manifests agree with the image and the service: the same port, probe
  paths that exist (readiness /readyz, liveness /healthz), only environment
  variables the service reads, a termination grace that covers preStop plus
  the service's shutdown grace, the hardening the issue asks for, selectors
  that match, the HPA on the Deployment, a PDB that leaves a pod serving;
- the production overlay logs JSON and takes the API token from a Secret.

Each failure is printed with what to change; the exit code is the count.
Only the standard library and PyYAML are needed.
"""

import fnmatch
import os
import re
import shlex
import sys
import tomllib

import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
failures = []


def check(ok, what):
    print(("ok    " if ok else "FAIL  ") + what)
    if not ok:
        failures.append(what)
    return ok


def read(path):
    with open(os.path.join(ROOT, path)) as f:
        return f.read()


# --- what the code says ------------------------------------------------------

def service_facts():
    settings = read("src/service/settings.rs")
    envs = set(re.findall(r'env\s*=\s*"(VIAPOINT_[A-Z_]+)"', settings))
    bind = re.search(r'env\s*=\s*"VIAPOINT_BIND",\s*default_value\s*=\s*"([^"]+)"', settings)
    grace = re.search(r'env\s*=\s*"VIAPOINT_SHUTDOWN_GRACE_MS",\s*default_value_t\s*=\s*([\d_]+)', settings)
    drain = re.search(r'env\s*=\s*"VIAPOINT_SHUTDOWN_DRAIN_MS",\s*default_value_t\s*=\s*([\d_]+)', settings)
    app = read("src/service/app.rs")
    routes = {m.group(2): m.group(3) == "true" for m in re.finditer(
        r'Route\s*\{\s*method:\s*Method::(\w+),\s*path:\s*"([^"]+)",.*?authenticated:\s*(true|false)', app)}
    cargo = tomllib.loads(read("Cargo.toml"))
    bins = [b["name"] for b in cargo.get("bin", [])] or [cargo["package"]["name"]]
    return {
        "envs": envs,
        "default_bind": bind.group(1) if bind else None,
        "grace_ms": int(grace.group(1).replace("_", "")) if grace else None,
        "drain_ms": int(drain.group(1).replace("_", "")) if drain else 0,
        "routes": routes,  # path -> needs the token
        "bin": bins[0],
        "rust_version": cargo["package"].get("rust-version"),
        "subcommands": {m.lower() for m in re.findall(r"^\s{4}(\w+)[\s({]", read("src/main.rs").split("enum Command")[1].split("\n}")[0], re.M)},
    }


def readme_cargo_commands():
    """`cargo build`/`cargo run` commands in README.md's code blocks, as flag lists."""
    text = read("README.md")
    blocks = re.findall(r"```(?:sh|bash|console)?\n(.*?)```", text, re.S)
    found = []
    for block in blocks:
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            m = re.match(r"cargo (build|run)\b(.*)", line)
            if m:
                flags = shlex.split(m.group(2))
                if "--" in flags:
                    flags = flags[:flags.index("--")]
                found.append((m.group(1), flags))
    return found


# --- the Dockerfile ------------------------------------------------------------

def dockerfile(path="deploy/Dockerfile"):
    """Instructions as (keyword, argument text, stage name), continuations joined."""
    lines, buf = [], ""
    for raw in read(path).splitlines():
        s = raw.strip()
        if not buf and (not s or s.startswith("#")):
            continue
        if buf and s.startswith("#"):
            continue  # a comment inside a continued instruction
        if s.endswith("\\"):
            buf += s[:-1] + " "
            continue
        lines.append(buf + s)
        buf = ""
    args, stages, out, stage = {}, [], [], None
    for line in lines:
        kw, _, rest = line.partition(" ")
        kw = kw.upper()
        if kw == "ARG" and stage is None:
            name, _, default = rest.partition("=")
            args[name.strip()] = default.strip()
        if kw == "FROM":
            rest = re.sub(r"\$\{(\w+)\}", lambda m: args.get(m.group(1), m.group(0)), rest)
            m = re.match(r"(\S+)(?:\s+AS\s+(\S+))?", rest, re.I)
            stage = m.group(2) or str(len(stages))
            stages.append((stage, m.group(1)))
        out.append((kw, rest.strip(), stage))
    return out, stages


def exec_form(text):
    import json
    return json.loads(text) if text.startswith("[") else shlex.split(text)


def check_dockerfile(facts):
    print("== deploy/Dockerfile against README.md, Cargo.toml and the service")
    ins, stages = dockerfile()
    check(len(stages) >= 2, f"multi-stage build ({len(stages)} stages: {', '.join(s for s, _ in stages)})")
    build_stage, build_image = stages[0]
    runtime_stage, runtime_image = stages[-1]
    check(runtime_stage != build_stage and "rust" not in runtime_image,
          f"the runtime stage ({runtime_image}) is not the Rust build image")

    # Rust version of the build image.
    m = re.match(r"rust:(\d+)\.(\d+)", build_image)
    want = facts["rust_version"]
    if check(bool(m), f"build stage uses an official rust image with a version ({build_image})") and want:
        have = (int(m.group(1)), int(m.group(2)))
        need = tuple(int(x) for x in want.split(".")[:2])
        check(have >= need, f"build image Rust {have[0]}.{have[1]} >= Cargo.toml rust-version {want}")

    # The cargo command, against the README's.
    runs = [rest for kw, rest, st in ins if kw == "RUN" and st == build_stage and "cargo " in rest]
    check(len(runs) == 1, "exactly one RUN with cargo in the build stage")
    cargo_cmd = re.search(r"cargo\s+build((?:\s+--?[\w-]+)*)", runs[0] if runs else "")
    docker_flags = cargo_cmd.group(1).split() if cargo_cmd else []
    readme = readme_cargo_commands()
    release = [(verb, flags) for verb, flags in readme if "--release" in flags]
    if check(bool(release), "README.md has a `cargo build --release` or `cargo run --release` command"):
        readme_flags = set(release[0][1])
        check(bool(cargo_cmd) and readme_flags <= set(docker_flags),
              f"Dockerfile builds with the README's flags: README {sorted(readme_flags)}, Dockerfile {docker_flags}")
        extra = set(docker_flags) - readme_flags
        ci = read(".ci/run")
        check(all(f == "--locked" and "--locked" in ci for f in extra),
              f"the Dockerfile's extra cargo flags {sorted(extra) or '[]'} are only --locked, which CI uses too")

    # The binary's path.
    target = f"target/release/{facts['bin']}"
    check(bool(runs) and target in runs[0], f"the build step takes the binary from {target} (Cargo.toml's [[bin]])")
    for doc in ("README.md", "docs/service.md"):
        named = set(re.findall(r"target/release/([\w-]+)", read(doc)))
        check(named <= {facts["bin"]}, f"{doc} names the binary target/release/{facts['bin']} (found {sorted(named) or 'none'})")
    dest = re.search(re.escape(target) + r"\s+(\S+)", runs[0]) if runs else None
    copies = [rest for kw, rest, st in ins if kw == "COPY" and st == runtime_stage and "--from=" in rest]
    entry = [exec_form(rest) for kw, rest, st in ins if kw == "ENTRYPOINT" and st == runtime_stage]
    if check(bool(dest) and len(copies) == 1, "the runtime stage copies the one built binary"):
        src, dst = copies[0].split()[-2:]
        check(src == dest.group(1), f"it copies what the build step installed ({src})")
        check(bool(entry) and entry[-1][0] == dst, f"ENTRYPOINT runs the copied binary ({dst})")
    cmd = [exec_form(rest) for kw, rest, st in ins if kw == "CMD" and st == runtime_stage]
    check(bool(cmd) and cmd[-1][0] in facts["subcommands"], f"CMD is a subcommand of the binary ({cmd[-1] if cmd else None})")

    # Port, bind and health check.
    default = facts["default_bind"]
    check(default is not None and default.startswith("127.0.0.1:"), f"the service's default bind is loopback ({default})")
    port = default.rsplit(":", 1)[1] if default else None
    check(bool(default) and default in read("README.md"), f"README.md states the default bind {default}")
    envs = {}
    for kw, rest, st in ins:
        if kw == "ENV" and st == runtime_stage:
            for item in shlex.split(rest):
                k, _, v = item.partition("=")
                envs[k] = v
    check(envs.get("VIAPOINT_BIND") == f"0.0.0.0:{port}",
          f"ENV VIAPOINT_BIND listens on every interface on the default port ({envs.get('VIAPOINT_BIND')})")
    unknown = {k for k in envs if k.startswith("VIAPOINT_")} - facts["envs"]
    check(not unknown, f"every VIAPOINT_* in the Dockerfile is a setting of the service (unknown: {sorted(unknown)})")
    exposed = [rest.split("/")[0] for kw, rest, st in ins if kw == "EXPOSE" and st == runtime_stage]
    check(exposed == [port], f"EXPOSE {exposed} is the service's port {port}")
    health = [rest for kw, rest, st in ins if kw == "HEALTHCHECK" and st == runtime_stage]
    url = re.search(r"http://(127\.0\.0\.1|localhost):(\d+)(/[\w./-]*)", health[0]) if health else None
    if check(bool(url), "HEALTHCHECK asks the service over loopback"):
        check(url.group(2) == port, f"HEALTHCHECK port {url.group(2)} is the service's {port}")
        check(facts["routes"].get(url.group(3)) is False,
              f"HEALTHCHECK path {url.group(3)} is a route the service serves without a token")
        tool = exec_form(health[0].split("CMD", 1)[1].strip())[0]
        installs = " ".join(rest for kw, rest, st in ins if kw == "RUN" and st == runtime_stage)
        check(tool in installs, f"the runtime stage installs the health check's tool ({tool})")

    # User.
    users = [rest for kw, rest, st in ins if kw == "USER" and st == runtime_stage]
    uid = users[-1].split(":")[0] if users else ""
    check(uid.isdigit() and int(uid) != 0, f"USER is a numeric non-root uid ({users[-1] if users else None})")

    # Build context.
    ignore = [l.strip() for l in read("deploy/Dockerfile.dockerignore").splitlines() if l.strip() and not l.startswith("#")]
    check({"target", ".git"} <= set(ignore), "Dockerfile.dockerignore leaves out target/ and .git")
    needed = ["Cargo.toml", "Cargo.lock", "src/main.rs", "openapi.yaml"]
    needed += [p for p in ("build.rs", "proto", "data", "benches") if os.path.exists(os.path.join(ROOT, p))]
    dropped = [p for p in needed if any(fnmatch.fnmatch(p, pat) or p.startswith(pat.rstrip("/") + "/") for pat in ignore)]
    check(not dropped, f"the build context keeps what cargo reads ({', '.join(needed)}; dropped: {dropped})")
    return {"port": port, "uid": int(uid) if uid.isdigit() else None}


# --- the manifests -------------------------------------------------------------

def load(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d]


def one(docs, kind):
    found = [d for d in docs if d.get("kind") == kind]
    return found[0] if len(found) == 1 else None


def env_of(container):
    return {e["name"]: e for e in container.get("env", [])}


def check_manifests(label, docs, facts, image):
    print(f"== {label}: Kubernetes objects against the image and the service")
    dep = one(docs, "Deployment")
    if not check(dep is not None, "one Deployment"):
        return None
    spec, pod = dep["spec"], dep["spec"]["template"]
    pod_labels = pod["metadata"].get("labels", {})
    selector = spec["selector"]["matchLabels"]
    check(selector.items() <= pod_labels.items(), f"the Deployment's selector {selector} matches its pods")
    check("replicas" not in spec, "the Deployment leaves the replica count to the HPA")
    ru = spec.get("strategy", {}).get("rollingUpdate", {})
    check(spec.get("strategy", {}).get("type") == "RollingUpdate" and str(ru.get("maxUnavailable")) == "0",
          "rolling updates never take a pod away before its replacement is ready (maxUnavailable 0)")
    containers = pod["spec"]["containers"]
    c = containers[0]
    psc, csc = pod["spec"].get("securityContext", {}), c.get("securityContext", {})
    check(psc.get("runAsNonRoot") is True or csc.get("runAsNonRoot") is True, "runAsNonRoot")
    uid = csc.get("runAsUser", psc.get("runAsUser"))
    check(uid == image["uid"], f"runAsUser {uid} is the image's USER {image['uid']}")
    check(csc.get("readOnlyRootFilesystem") is True, "read-only root filesystem")
    check(csc.get("allowPrivilegeEscalation") is False, "no privilege escalation")
    check("ALL" in csc.get("capabilities", {}).get("drop", []), "all capabilities dropped")
    check(pod["spec"].get("automountServiceAccountToken") is False, "no service-account token mounted (the service calls no API)")

    ports = {p.get("name"): p["containerPort"] for p in c.get("ports", [])}
    check(list(ports.values()) == [int(image["port"])], f"containerPort {list(ports.values())} is the image's port {image['port']}")

    def probe_ok(probe, path):
        get = (probe or {}).get("httpGet", {})
        port = get.get("port")
        port = ports.get(port, port)
        return get.get("path") == path and port == int(image["port"]) and facts["routes"].get(path) is False

    check(probe_ok(c.get("readinessProbe"), "/readyz"), "readiness probe: GET /readyz on the service port, no token needed")
    check(probe_ok(c.get("livenessProbe"), "/healthz"), "liveness probe: GET /healthz on the service port, no token needed")

    env = env_of(c)
    unknown = set(env) - facts["envs"]
    check(not unknown, f"every environment variable is a setting of the service (unknown: {sorted(unknown)})")
    bind = env.get("VIAPOINT_BIND", {}).get("value", "0.0.0.0:" + str(image["port"]))
    check(bind == f"0.0.0.0:{image['port']}", f"VIAPOINT_BIND {bind} listens on every interface on the service port")
    fmt = env.get("VIAPOINT_LOG_FORMAT", {}).get("value", "pretty")
    check(fmt in ("pretty", "json"), f"VIAPOINT_LOG_FORMAT is pretty or json ({fmt})")
    for name in ("VIAPOINT_QUEUE", "VIAPOINT_SHUTDOWN_GRACE_MS", "VIAPOINT_SHUTDOWN_DRAIN_MS"):
        if name in env:
            check(str(env[name].get("value", "")).isdigit(), f"{name} is a number ({env[name].get('value')})")
    workers = env.get("VIAPOINT_WORKERS", {}).get("valueFrom", {}).get("resourceFieldRef", {})
    if workers:
        check(workers.get("resource") == "limits.cpu" and str(workers.get("divisor")) == "1",
              "VIAPOINT_WORKERS follows the CPU limit in whole CPUs")

    res = c.get("resources", {})
    for kind in ("requests", "limits"):
        check({"cpu", "memory"} <= set(res.get(kind, {})), f"resources.{kind} has cpu and memory")

    grace_ms = int(env.get("VIAPOINT_SHUTDOWN_GRACE_MS", {}).get("value", facts["grace_ms"]))
    pre = c.get("lifecycle", {}).get("preStop", {})
    pre_s = 0
    if "exec" in pre and pre["exec"]["command"][:1] == ["sleep"]:
        pre_s = int(pre["exec"]["command"][1])
    elif "sleep" in pre:
        pre_s = int(pre["sleep"]["seconds"])
    tgp = pod["spec"].get("terminationGracePeriodSeconds", 30)
    check(pre_s > 0, f"a preStop pause ({pre_s} s) lets endpoints drop the pod before SIGTERM")
    # The service's own shutdown: drain (not ready, still serving), then grace.
    drain_ms = int(env.get("VIAPOINT_SHUTDOWN_DRAIN_MS", {}).get("value", facts["drain_ms"]))
    own_s = (drain_ms + grace_ms) / 1000
    check(tgp >= pre_s + own_s + 1,
          f"terminationGracePeriodSeconds {tgp} covers preStop {pre_s} s + shutdown drain {drain_ms / 1000:g} s"
          f" + grace {grace_ms / 1000:g} s + 1 s to exit")
    check(tgp <= pre_s + own_s + 15,
          f"terminationGracePeriodSeconds {tgp} is not far longer than the service's own grace (a stuck pod would linger)")

    ann = pod["metadata"].get("annotations", {})
    check(ann.get("prometheus.io/scrape") == "true" and ann.get("prometheus.io/port") == str(image["port"])
          and ann.get("prometheus.io/path") == "/metrics" and "/metrics" in facts["routes"],
          "Prometheus scrape annotations name the service port and /metrics")

    svc = one(docs, "Service")
    if check(svc is not None, "one Service"):
        check(svc["spec"]["selector"].items() <= pod_labels.items(), "the Service selects the pods")
        tps = [p["targetPort"] for p in svc["spec"]["ports"]]
        check(all(ports.get(t, t) == int(image["port"]) for t in tps), f"the Service targets the container port ({tps})")

    hpa = one(docs, "HorizontalPodAutoscaler")
    if check(hpa is not None, "one HorizontalPodAutoscaler"):
        ref = hpa["spec"]["scaleTargetRef"]
        check(ref["kind"] == "Deployment" and ref["name"] == dep["metadata"]["name"], "the HPA scales the Deployment")
        cpu = [m for m in hpa["spec"].get("metrics", []) if m.get("resource", {}).get("name") == "cpu"]
        check(bool(cpu), "the HPA scales on CPU")
        check(hpa["spec"].get("minReplicas", 1) >= 2, f"the HPA keeps at least 2 pods ({hpa['spec'].get('minReplicas')})")

    pdb = one(docs, "PodDisruptionBudget")
    if check(pdb is not None, "one PodDisruptionBudget"):
        check(pdb["spec"]["selector"]["matchLabels"].items() <= pod_labels.items(), "the PDB selects the pods")
        mu = pdb["spec"].get("maxUnavailable")
        ma = pdb["spec"].get("minAvailable")
        lo = hpa["spec"].get("minReplicas", 1) if hpa else 1
        check((mu is not None and int(mu) < lo) or (ma is not None and int(ma) < lo),
              f"the PDB lets a drain proceed while a pod keeps serving (maxUnavailable {mu}, minAvailable {ma}, min pods {lo})")
    return {"dep": dep, "container": c}


def check_production(docs):
    print("== production overlay")
    dep = one(docs, "Deployment")
    c = dep["spec"]["template"]["spec"]["containers"][0]
    env = env_of(c)
    check(env.get("VIAPOINT_LOG_FORMAT", {}).get("value") == "json", "JSON logs")
    tok = env.get("VIAPOINT_API_TOKEN", {})
    check("value" not in tok and "secretKeyRef" in tok.get("valueFrom", {}), "the API token comes from a Secret, not a literal")
    check(not any(d.get("kind") == "Secret" for d in docs), "no Secret (and so no token) is committed")
    image = c["image"]
    check("/" in image and ":" in image.rsplit("/", 1)[1] and not image.endswith(":latest"),
          f"the image is pinned to a registry and tag ({image})")
    namespaced = [d for d in docs if d["kind"] != "Namespace"]
    check(all(d["metadata"].get("namespace") for d in namespaced), "every object is in the overlay's namespace")


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    facts = service_facts()
    image = check_dockerfile(facts)
    base, prod = load(sys.argv[1]), load(sys.argv[2])
    check_manifests("base", base, facts, image)
    check_manifests("production", prod, facts, image)
    check_production(prod)
    print(f"\n{len(failures)} failed" if failures else "\nall deploy checks passed")
    sys.exit(min(len(failures), 100))


if __name__ == "__main__":
    main()
