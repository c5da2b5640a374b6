"""The viewer as a first-time user meets it (run by check.py):

- /viewer opened bare shows a hint in the 3D view with the examples, and a
  click on one plans it;
- the timeline has a time axis labelled in seconds;
- a click on a candidate's dot, at the screen position the page itself
  computes, selects that candidate: 10 of 10, among the ghosts drawn by
  default (the chosen one, the most stable valid ones and those passed over
  for their path) and then with *all candidates* on;
- the ghosts drawn by default are that few, and *all candidates* draws all;
- the panel names the limb of each number (the task limb's distance, the
  reason's limb when it is another);
- Space plays and pauses;
- ten fresh loads of ?example=cy_right, each screenshot taken on the page's
  drawn signal (body[data-drawn]), none blank: figure and obstacle colours
  in the 3D view;
- a glTF export of Cy dropped on the page is framed by the camera.
"""

import base64
import math
import subprocess
import tempfile
import time
from pathlib import Path

from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys

from common import ROOT, canvas_rect, check, console, is_background, is_figure, is_obstacle, screenshot, share, wait_state

CLICKS = 10
LOADS = 10


def hint_test(d, svc):
    d.get(f"{svc.base}/viewer")
    wait_state(d)
    hint = d.execute_script(
        """const h = document.getElementById('hint'), r = h.getBoundingClientRect(), v = document.getElementById('view').getBoundingClientRect();
           return { hidden: h.hidden, text: h.textContent, inside: r.left >= v.left && r.right <= v.right && r.top >= v.top && r.bottom <= v.bottom,
                    examples: [...h.querySelectorAll('button[data-example]')].map(b => b.dataset.example) }"""
    )
    listed = svc.json("/viewer/examples")["examples"]
    check(not hint["hidden"] and hint["inside"] and "example" in hint["text"] and hint["examples"] == listed,
          f"opened bare, the 3D view shows a hint with the {len(hint['examples'])} examples")
    d.find_element(By.CSS_SELECTOR, "#hint button[data-example=cy_right]").click()
    st = wait_state(d)
    hidden = d.execute_script("return document.getElementById('hint').hidden")
    check(st == "ready" and hidden and d.current_url.endswith("/viewer?example=cy_right"), "a click on an example in the hint plans it; the hint goes")


def timeline_test(d):
    labels = d.execute_script("return viapointViewer.timelineLabels()")
    span = d.execute_script("return viapointViewer.state.span")
    steps = [b["t"] - a["t"] for a, b in zip(labels, labels[1:])]
    check(len(labels) >= 3 and all(l["text"].endswith(" s") for l in labels) and labels[0]["t"] <= span[0] + 1e-9
          and max(steps) - min(steps) < 1e-9,
          f"the timeline's axis is labelled in seconds: {', '.join(l['text'] for l in labels)}")


def dots(d):
    return d.execute_script("return viapointViewer.state.ghosts.map((g, i) => viapointViewer.candidateDot(i))")


def separated(pts, w, h, room):
    """Drawn dots inside the canvas with no other drawn dot within `room` pixels, most room first."""
    out = []
    for i, s in enumerate(pts):
        if not (s["drawn"] and s["visible"] and 10 < s["x"] < w - 10 and 10 < s["y"] < h - 10):
            continue
        near = min((math.hypot(p["x"] - s["x"], p["y"] - s["y"]) for j, p in enumerate(pts) if j != i and p["drawn"]), default=math.inf)
        if near >= room:
            out.append((near, i))
    return [i for _, i in sorted(out, reverse=True)]


def declutter_test(d, name):
    c = d.execute_script("return viapointViewer.state.answer.corrections[0]")
    shown = d.execute_script("return viapointViewer.state.shownGhosts")
    path = [i for i, x in enumerate(c["candidates"]) if x["status"] == "path_collides"]
    check(c["selected"] in shown and set(path) <= set(shown) and len(shown) <= 1 + 5 + len(path) < len(c["candidates"]),
          f"{name}: {len(shown)} of {len(c['candidates'])} ghosts drawn by default: the chosen one, the best valid, the {len(path)} passed over for their path")
    d.find_element(By.ID, "all-ghosts").click()
    wait_state(d)
    n = d.execute_script("return viapointViewer.state.shownGhosts.length")
    check(n == len(c["candidates"]), f"{name}: 'all candidates' draws all {n}")
    d.find_element(By.ID, "all-ghosts").click()
    wait_state(d)


def click_some(d, want, every):
    """Clicks up to `want` dots that stand apart (2 px from any other drawn dot: the page picks the
    nearest, and a click lands within half a pixel), by the page's own projection; the candidates
    clicked and what each click selected."""
    if every:
        d.find_element(By.ID, "all-ghosts").click()
        wait_state(d)
    left, top, w, h = canvas_rect(d)
    canvas = d.find_element(By.ID, "view")
    pts = dots(d)
    done = []
    for i in separated(pts, w, h, 2)[:want]:
        s = pts[i]
        ActionChains(d).move_to_element_with_offset(canvas, round(s["x"] - w / 2), round(s["y"] - h / 2)).click().perform()
        wait_state(d)
        done.append((i, d.execute_script("return document.getElementById('candidate').dataset.index")))
    if every:
        d.find_element(By.ID, "all-ghosts").click()
        wait_state(d)
    return done


def click_test(d, svc):
    """CLICKS clicks on dots of the ghosts drawn by default, then with all on, over the examples as needed."""
    clicks = []
    for name in ("cy_right", "cz_right", "cx_right", "two_obstacles"):
        if len(clicks) >= CLICKS:
            break
        d.get(f"{svc.base}/viewer?example={name}")
        wait_state(d)
        for every in (False, True):
            clicks += [(name, i, p) for i, p in click_some(d, CLICKS - len(clicks), every)]
    hits = sum(1 for _, i, p in clicks if p == str(i))
    missed = [f"{n} #{i}→{p}" for n, i, p in clicks if p != str(i)]
    where = sorted({n for n, _, _ in clicks})
    check(len(clicks) == CLICKS and hits == CLICKS,
          f"a click on a candidate's dot selects it, {hits}/{len(clicks)} ({', '.join(where)})" + (f"; missed {missed}" if missed else ""))


def panel_test(d, name):
    """A candidate whose reason is about another limb than the task limb: the panel names both."""
    c = d.execute_script("return viapointViewer.state.answer.corrections[0]")
    task_limb = {"hand": "r_hand" if c["arm"] == "right" else "l_hand"}.get(c["task"])
    other = next((i for i, x in enumerate(c["candidates"])
                  if x.get("reason") and x["reason"].split(" within")[0].replace("on the path: ", "") not in (task_limb, None)), None)
    if other is None:
        return check(False, f"{name}: a candidate whose reason is about another limb")
    d.execute_script("viapointViewer.focusCandidate(arguments[0])", other)
    wait_state(d)
    p = d.execute_script("const p = document.getElementById('candidate'); return [p.dataset.taskLimb, p.dataset.reasonLimb, p.textContent]")
    reason_limb = c["candidates"][other]["reason"].split(" within")[0].replace("on the path: ", "")
    check(p[0] == task_limb and p[1] == reason_limb and f"({task_limb}, the task limb, to {c['obstacle']})" in p[2]
          and f"the reason is about {reason_limb}" in p[2],
          f"{name}: candidate #{other}'s panel names the task limb {p[0]} for its distance and {p[1]} for its reason")
    d.execute_script("viapointViewer.focusCandidate(arguments[0])", c["selected"])
    wait_state(d)


def space_test(d):
    d.execute_script("document.activeElement && document.activeElement.blur(); viapointViewer.state.playing = false")
    body = d.find_element(By.TAG_NAME, "body")
    t0 = d.execute_script("return viapointViewer.state.t")
    ActionChains(d).send_keys_to_element(body, Keys.SPACE).perform()
    on = d.execute_script("return viapointViewer.state.playing")
    time.sleep(0.5)
    ActionChains(d).send_keys_to_element(body, Keys.SPACE).perform()
    off, t1 = d.execute_script("return [viapointViewer.state.playing, viapointViewer.state.t]")
    check(on and not off and t1 != t0, f"Space plays (the clock moved {t1 - t0:+.2f} s) and Space pauses")


def loads_test(d, svc, out):
    """Fresh loads of the shareable URL; each screenshot on the drawn signal alone."""
    good, notes = 0, []
    for k in range(LOADS):
        d.get(f"{svc.base}/viewer?example=cy_right")
        # Waits for the signal only: no sleep, no extra frame.
        deadline = time.time() + 90
        while not d.execute_script("return document.body.dataset.drawn && document.body.dataset.state === 'ready'"):
            if time.time() > deadline:
                break
            time.sleep(0.02)
        img = screenshot(d)
        left, top, w, h = canvas_rect(d)
        view = img.crop((int(left), int(top), int(left + w), int(top + h))).resize((int(w) // 4, int(h) // 4))
        px = list(view.getdata())
        fig, obs, bg = share(px, is_figure), share(px, is_obstacle), share(px, is_background)
        if fig > 0.002 and obs > 0.0005 and bg < 0.995:
            good += 1
        else:
            notes.append(f"load {k}: figure {fig:.4f}, obstacle {obs:.4f}")
            img.save(out / f"blank_{k}.png")
    check(good == LOADS, f"screenshots on the drawn signal show the figure and the obstacle, {good}/{LOADS}" + (f" ({notes})" if notes else ""))


def gltf_test(d, svc, binary):
    with tempfile.TemporaryDirectory() as tmp:
        glb = Path(tmp) / "cy_right.glb"
        subprocess.run([binary, "plan", str(ROOT / "examples" / "cy_right.json"), "--gltf", str(glb)],
                       check=True, capture_output=True)
        data = base64.b64encode(glb.read_bytes()).decode()
    d.execute_script(
        """const bytes = Uint8Array.from(atob(arguments[0]), (c) => c.charCodeAt(0));
           const dt = new DataTransfer();
           dt.items.add(new File([bytes], 'cy_right.glb', { type: 'model/gltf-binary' }));
           window.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));""",
        data,
    )
    st = wait_state(d)
    framed = d.execute_script(
        """const g = viapointViewer.state.gltf, b = g && g.bounds(), v = viapointViewer.view;
           if (!b) return null;
           const corners = [];
           for (const x of [b.min[0], b.max[0]]) for (const y of [b.min[1], b.max[1]]) for (const z of [b.min[2], b.max[2]]) corners.push(viapointViewer.project([x, y, z]));
           const c = b.min.map((m, i) => (m + b.max[i]) / 2);
           return { corners, centre: viapointViewer.project(c), camera: v.camera.position.toArray(), c }"""
    )
    left, top, w, h = canvas_rect(d)
    ok = framed is not None and all(p["visible"] and -2 <= p["x"] <= w + 2 and -2 <= p["y"] <= h + 2 for p in framed["corners"])
    centred = framed is not None and abs(framed["centre"]["x"] - w / 2) < 0.1 * w and abs(framed["centre"]["y"] - h / 2) < 0.1 * h
    front = framed is not None and framed["camera"][2] > framed["c"][2]
    check(st == "ready" and ok and centred and front,
          "a dropped glTF export is framed: its bounds inside the view, centred, the camera in front of the figure")
    errors = console(d)
    check(not errors, "glTF: no console errors" + (f": {errors}" if errors else ""))


def run(d, svc, out, binary):
    hint_test(d, svc)
    timeline_test(d)
    declutter_test(d, "cy_right")
    panel_test(d, "cy_right")
    click_test(d, svc)
    space_test(d)
    errors = console(d)
    check(not errors, "first use: no console errors" + (f": {errors}" if errors else ""))
    loads_test(d, svc, out)
    gltf_test(d, svc, binary)
