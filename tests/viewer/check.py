"""The browser viewer (`GET /viewer`) in headless Chromium against the real
service, run by .ci/viewer-check.

    check.py BINARY OUT_DIR [--docs DOCS_DIR]

Starts BINARY (`viapoint serve`) on free ports, once without and once with
`--api-token`, and drives Debian's Chromium through its chromedriver
(selenium; no browser is downloaded). For every built-in example it checks:
no console errors; pixels of the figure and of the obstacle where they
project on the canvas (and background elsewhere); the page's list and the
timeline's marks of the answer's corrections, inserted keyframes and
unresolved collisions against an answer this script asks the service for
itself; a click on a candidate's ghost shows that candidate's divergence;
the viewer's spline, forward kinematics and divergence against the
service's own numbers. Then: playback, scrubbing, speed and the
original/corrected toggle; forward kinematics at a known posture against
POST /v1/mobility; a shareable URL; with a token: the page stays open, the
plan fails with 401 until the token is entered, then works, also with a
custom skeleton pasted in and a request dropped on the page; a small glTF
file dropped on the page opens through loadGltf. A screenshot of each
example is saved in OUT_DIR; with --docs, the Cy and Cz ones are also
written, reduced, into DOCS_DIR.
"""

import argparse
import json
import math
import secrets
import sys
import time
from pathlib import Path

from PIL import Image
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

from common import (FAILED, HEIGHT, PASSED, ROOT, WIDTH, Viapoint, block, browser, canvas_rect, check, console,
                    is_background, is_figure, is_obstacle, screenshot, share, wait_state)
import first_use

# ---------------------------------------------------------------- checks


def check_pixels(d, name):
    """The canvas shows the figure and each obstacle: at probe points on them
    (limbs' midpoints, points along each obstacle's axis) where the scene's
    first surface along the camera ray is an opaque figure limb or that
    obstacle (not hidden behind another), the pixels have its colour."""
    # Ghosts hidden: their lines cross everything. (They are checked by clicks.)
    d.execute_script("document.getElementById('ghosts').click()")
    wait_state(d)
    img = screenshot(d)
    d.execute_script("document.getElementById('ghosts').click()")
    left, top, w, h = canvas_rect(d)
    probes = d.execute_script(
        """const v = viapointViewer, p = v.probes();
           const at = (q) => { const s = v.project(q); return Object.assign(s, { hit: v.hitAt(s.x, s.y) }); };
           return { figure: p.figure.map(at), obstacles: p.obstacles.map(o => o.map(at)) }"""
    )

    def inside(s):
        return s["visible"] and 3 <= s["x"] <= w - 3 and 3 <= s["y"] <= h - 3

    fig = [s for s in probes["figure"] if inside(s) and s["hit"] and s["hit"]["kind"] == "figure"]
    missed = [s["hit"]["name"] for s in fig if share(block(img, left + s["x"], top + s["y"]), is_figure) < 0.3]
    check(len(fig) >= 4 and not missed,
          f"{name}: the figure is drawn where its limbs show ({len(fig) - len(missed)}/{len(fig)} unhidden limb probes"
          + (f"; not at {missed})" if missed else ")"))
    ids = d.execute_script("return (viapointViewer.state.request.obstacles || []).map(o => o.id)")
    for oid, pts in zip(ids, probes["obstacles"]):
        pts = [s for s in pts if inside(s) and s["hit"] and s["hit"] == {"kind": "obstacle", "name": oid}]
        hits = sum(1 for s in pts if share(block(img, left + s["x"], top + s["y"]), is_obstacle) >= 0.3)
        check(len(pts) >= 2 and hits >= 0.8 * len(pts),
              f"{name}: obstacle {oid} is drawn along its axis ({hits}/{len(pts)} unhidden probes)")
    # Away from everything (the canvas's top corners): background, so the
    # colour tests above are not satisfied everywhere.
    corners = block(img, left + 8, top + 8, 4) + block(img, left + w - 9, top + 8, 4)
    check(share(corners, is_background) > 0.9, f"{name}: background in the canvas's corners")
    check(share(corners, is_figure) == 0 and share(corners, is_obstacle) == 0, f"{name}: no figure or obstacle colour there")
    wait_state(d)
    return screenshot(d)


def check_lists(d, name, answer):
    items = d.execute_script(
        """return [...document.querySelectorAll('#corrections li.correction')].map(li =>
             ({ index: +li.dataset.index, time: +li.dataset.time, obstacle: li.dataset.obstacle, text: li.textContent }))"""
    )
    cs = answer["corrections"]
    check(len(items) == len(cs), f"{name}: the page lists {len(items)} correction(s), the answer has {len(cs)}")
    for it, c in zip(items, cs):
        same = (
            it["time"] == c["time"]
            and it["obstacle"] == c["obstacle"]
            and c["limb"] in it["text"]
            and f"via #{c['selected']}" in it["text"]
        )
        check(same, f"{name}: correction #{it['index']} listed with its TCol {c['time']:.3f} s, {c['limb']} ↔ {c['obstacle']}, via #{c['selected']}")
    reasons = d.execute_script("return [...document.querySelectorAll('#unresolved li.unresolved')].map(li => li.dataset.reason)")
    check(reasons == [u["reason"] for u in answer["unresolved"]], f"{name}: unresolved listed {reasons}")
    warnings = d.execute_script("return [...document.querySelectorAll('#warnings li.warning')].map(li => li.textContent)")
    check(len(warnings) == len(answer["warnings"])
          and all(f"{w['joint']}.{w['dof']}" in t and f"{w['angle']:.2f}°" in t for w, t in zip(answer["warnings"], warnings)),
          f"{name}: warnings listed {warnings}")

    # The timeline (the playhead moved to the start, off the marks): a TCol mark (yellow) on each correction's interval bar
    # (blue), a diamond (orange) at each inserted keyframe, red over each
    # unresolved interval.
    d.execute_script("const r = document.getElementById('scrub'); r.value = r.min; r.dispatchEvent(new Event('input'))")
    wait_state(d)
    img = screenshot(d)
    left, top, w, h = canvas_rect(d, "timeline")
    rows = d.execute_script("return viapointViewer.timelineRows()")
    x = lambda t: left + d.execute_script("return viapointViewer.timelineX(arguments[0])", t)
    for k, c in enumerate(cs):
        tcol = block(img, x(c["time"]), top + rows["corrections"] + 8, 1)
        yellow = share(tcol, lambda p: p[0] > 180 and p[1] > 160 and p[2] < 90)
        mid = (c["interval"][0] + c["interval"][1]) / 2
        # Away from the TCol mark and the label text at the bar's start; an
        # interval of one sample is a bar under the mark.
        if x(c["interval"][1]) - x(c["interval"][0]) > 12:
            probe_t = mid if abs(x(mid) - x(c["time"])) > 4 else c["interval"][1] - 0.01
            bar = block(img, x(probe_t), top + rows["corrections"] + 5, 1)
            blue = share(bar, lambda p: p[2] > 120 and p[2] > p[0] + 50)
        else:
            blue, bar = 1.0, [None] * 9
        check(yellow > 0.5 and blue > 0.5, f"{name}: timeline marks correction #{k}'s TCol and interval"
              + ("" if yellow > 0.5 and blue > 0.5 else f" (TCol {tcol[4]}, bar {bar[4]})"))
    for kf in answer["keyframes"]:
        if kf["inserted"]:
            dia = block(img, x(kf["time"]), top + rows["keys"], 1)
            check(share(dia, lambda p: p[0] > 200 and 100 < p[1] < 190 and p[2] < 60) > 0.5, f"{name}: timeline marks the keyframe inserted at {kf['time']:.3f} s")
    for u in answer["unresolved"]:
        mid = (u["interval"][0] + u["interval"][1]) / 2
        red = block(img, x(mid), top + rows["unresolved"], 1)
        check(share(red, lambda p: p[0] > 180 and p[1] < 110 and p[2] < 110) > 0.5, f"{name}: timeline marks the unresolved {u['limb']} ↔ {u['obstacle']}")
    for wn in answer["warnings"]:
        mid = (wn["interval"][0] + wn["interval"][1]) / 2
        amber = block(img, x(mid), top + rows["warnings"], 1)
        check(share(amber, lambda p: p[0] > 150 and 90 < p[1] < 170 and p[2] < 60) > 0.5,
              f"{name}: timeline marks the warning on {wn['joint']}.{wn['dof']}")


def check_numbers(d, name, answer):
    checks = d.execute_script("return viapointViewer.state.checks")
    sp = checks.get("spline")
    check(sp is not None and sp["frames"] == len(answer.get("frames", [None] * 20)) and sp["maxDeg"] < 1e-6,
          f"{name}: the viewer's spline meets the answer's {sp and sp['frames']} frames (max {sp and sp['maxDeg']:.1e}°)")
    if answer["corrections"]:
        fk = checks.get("fk")
        check(fk is not None and fk["maxMetres"] < 1e-9, f"{name}: forward kinematics at the via point as /v1/mobility's ({fk and fk['maxMetres']:.1e} m)")
        dv = checks.get("divergence")
        c = answer["corrections"][0]
        check(dv is not None and dv["index"] == c["selected"] and abs(dv["viewer"] - c["divergence_deg"]) < 1e-6,
              f"{name}: the via point's divergence recomputed from /v1/mobility and the obstacle, {dv and dv['viewer']:.4f}° vs {c['divergence_deg']:.4f}°")


def click_candidate(d, name, answer, valid):
    """Clicks the dot of a valid (or a discarded) candidate of correction 0, not the selected one, and checks the panel."""
    c = answer["corrections"][0]
    left, top, w, h = canvas_rect(d)
    # Discarded candidates are drawn only with "all candidates" on.
    every = d.execute_script("return document.getElementById('all-ghosts').checked")
    if not valid and not every:
        d.find_element(By.ID, "all-ghosts").click()
        wait_state(d)
    pts = d.execute_script("return viapointViewer.state.ghosts.map((g, i) => viapointViewer.candidateDot(i))")
    # The dot farthest from any other, inside the canvas: a click on it is
    # unambiguous (the page picks the nearest dot within 10 px). Candidates
    # whose task points coincide (within half a pixel: the grid's swivels and
    # elbow branches of one target) are one dot; it counts when every one of
    # them is of the kind wanted, and the click may show any of them.
    def dist(a, b):
        return math.hypot(a["x"] - b["x"], a["y"] - b["y"])

    chosen, room, group = None, 2.0, []
    for i, cand in enumerate(c["candidates"]):
        if (cand["status"] == "valid") != valid or i == c["selected"]:
            continue
        s = pts[i]
        if not (s["drawn"] and s["visible"] and 20 < s["x"] < w - 20 and 20 < s["y"] < h - 20):
            continue
        same = [j for j, p in enumerate(pts) if p["drawn"] and dist(p, s) < 0.5]
        if c["selected"] in same or any((c["candidates"][j]["status"] == "valid") != valid for j in same):
            continue
        nearest = min((dist(p, s) for j, p in enumerate(pts) if p["drawn"] and j not in same), default=math.inf)
        if nearest > room:
            chosen, room, group = i, nearest, same
    if chosen is None:
        return check(False, f"{name}: a {'valid' if valid else 'discarded'} candidate's dot stands apart to be clicked")
    canvas = d.find_element(By.ID, "view")
    s = pts[chosen]
    ActionChains(d).move_to_element_with_offset(canvas, round(s["x"] - w / 2), round(s["y"] - h / 2)).click().perform()
    wait_state(d)
    panel = d.execute_script("const p = document.getElementById('candidate'); return {index: p.dataset.index, divergence: p.dataset.divergence, status: p.dataset.status, text: p.textContent}")
    picked = int(panel["index"]) if panel["index"] is not None else -1
    if picked in group:
        chosen = picked
    cand = c["candidates"][chosen]
    check(panel["index"] == str(chosen) and panel["status"] == cand["status"],
          f"{name}: clicking {cand['status']} candidate #{chosen}'s dot shows its diagnostics")
    if cand["divergence_deg"] is not None:
        check(float(panel["divergence"]) == cand["divergence_deg"] and f"{cand['divergence_deg']:.3f}°" in panel["text"],
              f"{name}: it shows its divergence {cand['divergence_deg']:.3f}°")
        dv = d.execute_script("return viapointViewer.state.checks.divergence")
        check(dv["index"] == chosen and abs(dv["viewer"] - cand["divergence_deg"]) < 1e-6,
              f"{name}: its divergence recomputed from /v1/mobility is {dv['viewer']:.4f}°")
    else:
        check(cand["reason"] in panel["text"] and "—" in panel["text"], f"{name}: it shows its reason ({cand['reason'][:40]}…) and no divergence")
    if not valid and not every:
        d.find_element(By.ID, "all-ghosts").click()
        wait_state(d)
    return True


def load_example(d, svc, name, reload=True):
    """Opens the example's shareable URL, or picks it in the page's list."""
    if reload or not d.current_url.startswith(svc.base + "/viewer"):
        d.get(f"{svc.base}/viewer?example={name}")
    else:
        d.execute_script(
            "const s = document.getElementById('example'); s.value = arguments[0]; s.dispatchEvent(new Event('change'))", name
        )
        # The change is seen at once: the page is loading until the answer is drawn.
    return wait_state(d)


def reference(svc, request, token=None):
    """The answer as the viewer asks for it (with the frames), asked for by this script."""
    body = json.loads(json.dumps(request))
    body.setdefault("options", {}).setdefault("include_frames", True)
    return svc.json("/v1/plan", body, token)


def examples_test(d, svc, out, docs):
    listed = svc.json("/viewer/examples")["examples"]
    on_disk = sorted(p.stem for p in (ROOT / "examples").glob("*.json") if not p.stem.startswith("mobility"))
    check(sorted(listed) == on_disk, f"/viewer/examples lists every plan request of examples/ ({len(listed)})")
    for name in listed:
        t0 = time.time()
        text = (ROOT / "examples" / f"{name}.json").read_bytes()
        status, served = svc.call(f"/viewer/examples/{name}.json")
        check(status == 200 and served == text, f"{name}: served byte for byte")
        # The golden answer (tests/it/golden.rs holds it byte for byte to this build).
        answer = json.loads((ROOT / "tests" / "golden" / f"{name}.json").read_text())
        st = load_example(d, svc, name, reload=False)
        check(st == "ready" and d.current_url.endswith(f"/viewer?example={name}"),
              f"{name}: the page loaded the example and its answer ({st})")
        errors = console(d)
        check(not errors, f"{name}: no console errors" + (f": {errors}" if errors else ""))
        img = check_pixels(d, name)
        img.save(out / f"{name}.png")
        if docs and name in ("cy_right", "cz_right"):
            left, top, w, h = canvas_rect(d)
            shot = img.crop((int(left), int(top), int(left + w), int(top + h)))
            shot = shot.resize((shot.width * 3 // 4, shot.height * 3 // 4), Image.LANCZOS)
            shot.quantize(colors=128, dither=Image.Dither.NONE).save(docs / f"viewer-{name.split('_')[0]}.png", optimize=True)
            if name == "cy_right":
                # The via point close up, without the ghosts: the ellipsoid,
                # its preferred axis and the segment to Cy.
                d.execute_script("document.getElementById('ghosts').click()")
                d.find_element(By.ID, "close-up").click()
                wait_state(d)
                shot = screenshot(d).crop((int(left), int(top), int(left + w), int(top + h)))
                shot = shot.resize((shot.width * 3 // 4, shot.height * 3 // 4), Image.LANCZOS)
                shot.quantize(colors=128, dither=Image.Dither.NONE).save(docs / "viewer-cy-via.png", optimize=True)
                d.execute_script("document.getElementById('ghosts').click(); viapointViewer.reframe()")
                wait_state(d)
        check_lists(d, name, answer)
        check_numbers(d, name, answer)
        if answer["corrections"]:
            click_candidate(d, name, answer, True)
            click_candidate(d, name, answer, False)
            errors = console(d)
            check(not errors, f"{name}: no console errors after the clicks" + (f": {errors}" if errors else ""))
        print(f"-- {name}: {time.time() - t0:.1f} s", flush=True)


def playback_test(d, svc):
    load_example(d, svc, "cy_right")
    st = lambda: d.execute_script("const s = viapointViewer.state; return {t: s.t, playing: s.playing, speed: s.speed, span: s.span}")
    hand = lambda: d.execute_script(
        "const v = viapointViewer.view; return v.figure.meshes.find(m => m.name === 'r_hand').position.toArray()"
    )
    d.execute_script("const s = document.getElementById('speed'); s.value = '0.5'; s.dispatchEvent(new Event('change'))")
    d.execute_script("const r = document.getElementById('scrub'); r.value = r.min; r.dispatchEvent(new Event('input'))")
    before = st()
    started = time.time()
    d.find_element(By.ID, "play").click()
    time.sleep(1.0)
    d.find_element(By.ID, "play").click()
    wall = time.time() - started
    after = st()
    played = after["t"] - before["t"]
    # The clock runs at half speed: at most half the wall time, and (frames
    # come slowly in a CPU-rendered browser) at least a little.
    check(after["speed"] == 0.5 and not after["playing"] and 0.1 < played <= 0.5 * wall + 0.05,
          f"play at 0.5×, then pause: the clock moved {played:.2f} s in {wall:.2f} s and stopped")
    t0 = after["t"]
    time.sleep(0.2)
    check(st()["t"] == t0, "paused: the clock stands still")
    # Scrub to the start: the hand is at the first keyframe's posture,
    # then to TCol: at the via point.
    d.execute_script("const r = document.getElementById('scrub'); r.value = 0; r.dispatchEvent(new Event('input'))")
    h0 = hand()
    tcol = d.execute_script("return viapointViewer.state.answer.corrections[0].time")
    d.execute_script("const r = document.getElementById('scrub'); r.value = arguments[0]; r.dispatchEvent(new Event('input'))", tcol)
    h1 = hand()
    check(st()["t"] == 0 or abs(st()["t"] - tcol) < 1e-3, "scrubbing sets the clock")
    check(math.dist(h0, h1) > 0.1, f"scrubbing moves the figure (the hand by {math.dist(h0, h1):.2f} m)")
    vis = lambda: d.execute_script("const v = viapointViewer.view; return [v.figure.group.visible, v.original.group.visible]")
    for mode, want in (("corrected", [True, False]), ("original", [False, True]), ("both", [True, True])):
        d.find_element(By.CSS_SELECTOR, f"input[name=motion][value={mode}]").click()
        check(vis() == want, f"motion '{mode}': corrected/original figures shown {vis()}")
    # At TCol the two motions differ: the original passes through Cy.
    d.find_element(By.CSS_SELECTOR, "input[name=motion][value=original]").click()
    ho = d.execute_script("return viapointViewer.view.original.meshes.find(m => m.name === 'r_hand').position.toArray()")
    d.find_element(By.CSS_SELECTOR, "input[name=motion][value=both]").click()
    check(math.dist(ho, h1) > 0.05, f"at TCol the original hand is {math.dist(ho, h1):.2f} m from the corrected one")
    # The shareable URL names the example.
    href = d.find_element(By.ID, "share").get_attribute("href")
    check(href.endswith("/viewer?example=cy_right") and d.current_url.endswith("/viewer?example=cy_right"), f"shareable link {href}")
    d.get(f"{svc.base}/viewer?example=no_such_scene")
    wait_state(d)
    text = d.find_element(By.ID, "error").text
    check("no_such_scene" in text and "cy_right" in text, "an unknown example is named, with the list")
    errors = console(d)
    check(not errors, "playback: no console errors" + (f": {errors}" if errors else ""))


def known_posture_test(d, svc):
    """The viewer's forward kinematics at examples/mobility_right_hand.json against POST /v1/mobility."""
    req = json.loads((ROOT / "examples" / "mobility_right_hand.json").read_text())
    m = svc.json("/v1/mobility", req)
    spec = svc.json("/v1/skeletons/adult-50th")
    mine = d.execute_script(
        """const M = viapointViewer.model, [spec, pose] = arguments;
           const sk = M.buildSkeleton(spec), f = M.forward(sk, M.poseVector(sk, pose)), arm = sk.arms.find(a => a.name === 'right');
           return { shoulder: f[arm.shoulder].p, elbow: f[arm.elbow].p, point: M.taskPoint(sk, f, arm, 'hand') }""",
        spec,
        req["pose"],
    )
    err = max(math.dist(mine[k], m["positions"][k]) for k in ("shoulder", "elbow", "point"))
    check(err < 1e-9, f"forward kinematics at a known posture: shoulder, elbow, hand within {err:.1e} m of /v1/mobility")


def minimal_gltf():
    """One triangle, lifted from y 1 m to 1.5 m over 1 s by a two-key animation: a glTF 2.0 file with its buffer inline."""
    import base64
    import struct

    pos = struct.pack("<9f", 0, 0, 0, 0.3, 0, 0, 0, 0.3, 0)
    times = struct.pack("<2f", 0, 1)
    moves = struct.pack("<6f", 0, 1, 0, 0, 1.5, 0)
    buf = pos + times + moves
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "tri"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 8},
            {"buffer": 0, "byteOffset": 44, "byteLength": 24},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [0.3, 0.3, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"},
        ],
        "animations": [
            {"channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}], "samplers": [{"input": 1, "output": 2}]}
        ],
    }


DROP = """const [text, name] = arguments;
          const dt = new DataTransfer();
          dt.items.add(new File([text], name, { type: 'application/octet-stream' }));
          window.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));"""


def token_test(d, binary, out):
    token = "viewer-" + secrets.token_hex(12)
    svc = Viapoint(binary, "--api-token", token)
    try:
        status, _ = svc.call("/viewer")
        st_asset, _ = svc.call("/viewer/assets/js/main.js")
        st_ex, _ = svc.call("/viewer/examples/cy_right.json")
        st_plan, _ = svc.call("/v1/plan", json.loads((ROOT / "examples" / "cy_right.json").read_text()))
        check(status == 200 and st_asset == 200 and st_ex == 200 and st_plan == 401,
              f"--api-token: /viewer, its files and examples open ({status}, {st_asset}, {st_ex}); /v1/plan 401 ({st_plan})")
        d.get(f"{svc.base}/viewer")
        d.execute_script("sessionStorage.clear()")
        d.get(f"{svc.base}/viewer?example=cy_right")
        wait_state(d)
        err = d.execute_script("const e = document.getElementById('error'); return [e.hidden, e.dataset.status, e.textContent]")
        check(err[0] is False and err[1] == "401" and "token" in err[2], f"without the token the page says so: {err[2][:60]!r}…")
        console(d, allow=("401",))  # the browser logs the refused request itself
        box = d.find_element(By.ID, "token")
        box.send_keys(token)
        d.execute_script("document.getElementById('token').dispatchEvent(new Event('change'))")
        d.execute_script("const s = document.getElementById('example'); s.value = 'cy_right'; s.dispatchEvent(new Event('change'))")
        st = wait_state(d)
        answer = reference(svc, json.loads((ROOT / "examples" / "cy_right.json").read_text()), token)
        check(st == "ready", "with the token entered, the example plans")
        check_lists(d, "token cy_right", answer)
        check_numbers(d, "token cy_right", answer)
        errors = console(d)
        check(not errors, "token: no console errors" + (f": {errors}" if errors else ""))

        # A custom skeleton, pasted in: the upper body and right arm of the
        # built-in figure, under another name.
        spec = svc.json("/v1/skeletons/adult-50th", token=token)
        keep_joints = {"pelvis", "thorax", "neck", "r_shoulder", "r_elbow", "r_wrist"}
        spec["name"] = "torso-right-arm"
        spec["joints"] = [j for j in spec["joints"] if j["name"] in keep_joints]
        spec["limbs"] = [l for l in spec["limbs"] if l["joint"] in keep_joints]
        spec["arms"] = [a for a in spec["arms"] if a["name"] == "right"]
        request = json.loads((ROOT / "examples" / "cy_right.json").read_text())
        request["skeleton"] = spec
        answer = reference(svc, request, token)
        d.find_element(By.CSS_SELECTOR, "#request-box summary").click()
        d.execute_script("document.getElementById('request').value = arguments[0]", json.dumps(request))
        d.find_element(By.ID, "plan").click()
        st = wait_state(d)
        drawn = d.execute_script("const s = viapointViewer.state; return [s.spec.name, viapointViewer.view.figure.meshes.length]")
        check(st == "ready" and drawn == ["torso-right-arm", len(spec["limbs"])],
              f"custom skeleton pasted: planned and drawn with its {drawn[1]} limbs")
        check(len(answer["corrections"]) >= 1, f"custom skeleton: the answer corrects ({len(answer['corrections'])})")
        check_pixels(d, "custom skeleton").save(out / "custom_skeleton_token.png")
        check_lists(d, "custom skeleton", answer)
        check_numbers(d, "custom skeleton", answer)
        if answer["corrections"]:
            click_candidate(d, "custom skeleton", answer, True)
        errors = console(d)
        check(not errors, "custom skeleton: no console errors" + (f": {errors}" if errors else ""))

        # A request dropped on the page: the unsolvable scene with a third
        # keyframe that makes the left elbow's spline overshoot its limit.
        request = json.loads((ROOT / "examples" / "unsolvable.json").read_text())
        k0, k1 = request["keyframes"]
        k0["pose"]["l_elbow"] = [60, 0]
        mid = {"time": 0.2, "pose": {"r_shoulder": [18, 10, 0], "r_elbow": [8, 0], "l_elbow": [0, 0]}}
        request["keyframes"] = [k0, mid, k1]
        answer = reference(svc, request, token)
        check(len(answer["warnings"]) == 1 and len(answer["unresolved"]) == 1, "the dropped scene has a warning and an unresolved collision")
        d.execute_script(DROP, json.dumps(request), "overshoot.json")
        st = wait_state(d)
        check(st == "ready", "a dropped request plans")
        check_lists(d, "dropped request", answer)
        d.execute_script(DROP, json.dumps(minimal_gltf()), "triangle.gltf")
        st = wait_state(d)
        g = d.execute_script("const g = viapointViewer.state.gltf; return g && [g.animations.length, g.duration, document.getElementById('status').textContent]")
        check(st == "ready" and g is not None and g[0] == 1 and abs(g[1] - 1) < 1e-6,
              f"a dropped glTF opens through loadGltf: {g and g[2]!r}")
        # Its animation runs on the viewer's clock: the triangle rises from 1 m to 1.5 m over 1 s.
        ys = []
        for t in (0.5, 1.0):
            d.execute_script("const r = document.getElementById('scrub'); r.value = arguments[0]; r.dispatchEvent(new Event('input'))", t)
            ys.append(d.execute_script("return viapointViewer.state.gltf.scene.getObjectByName('tri').position.y"))
        check(abs(ys[0] - 1.25) < 1e-6 and abs(ys[1] - 1.5) < 1e-6, f"the glTF's animation follows the slider: y {ys}")
        errors = console(d)
        check(not errors, "drops: no console errors" + (f": {errors}" if errors else ""))
    finally:
        check(svc.stop() == 0, "the service with a token stopped cleanly")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("out", type=Path)
    ap.add_argument("--docs", type=Path)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    d = browser()
    svc = Viapoint(args.binary)
    try:
        first_use.run(d, svc, args.out, args.binary)
        examples_test(d, svc, args.out, args.docs)
        playback_test(d, svc)
        known_posture_test(d, svc)
        token_test(d, args.binary, args.out)
    finally:
        check(svc.stop() == 0, "the service stopped cleanly")
        d.quit()
    print(f"viewer: {time.time() - started:.1f} s; screenshots in {args.out}")
    print(f"{len(PASSED)} passed, {len(FAILED)} failed")
    for f in FAILED:
        print("  failed: " + f)
    sys.exit(1 if FAILED else 0)


if __name__ == "__main__":
    main()
