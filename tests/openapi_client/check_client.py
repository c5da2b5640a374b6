"""Plans every example through a Python client generated from openapi.yaml
by openapi-python-client (called by .ci/openapi-client): each answer must be
a 200 that the generated models parse into a `Plan` (or, for the mobility
example, a `MobilityResponse`), with the status and keyframes of the raw
JSON, and a bad request a 422 parsed into a `Problem`.

    python check_client.py GENERATED_DIR BASE_URL EXAMPLES_DIR
"""

import glob
import json
import os
import sys

generated, base_url, examples = sys.argv[1], sys.argv[2], sys.argv[3]
sys.path.insert(0, generated)

from client import AuthenticatedClient  # noqa: E402
from client.api.planning import mobility, plan  # noqa: E402
from client.models import MobilityRequest, MobilityResponse, Plan, PlanRequest, Problem  # noqa: E402

api = AuthenticatedClient(base_url=base_url, token="none-configured", timeout=60.0)
failures = []
files = sorted(glob.glob(os.path.join(examples, "*.json")))
for path in files:
    name = os.path.basename(path)
    body = json.load(open(path))
    if "keyframes" not in body:  # a /v1/mobility example
        r = mobility.sync_detailed(client=api, body=MobilityRequest.from_dict(body))
        if int(r.status_code) != 200 or not isinstance(r.parsed, MobilityResponse):
            failures.append(f"{name}: mobility HTTP {int(r.status_code)}, parsed {type(r.parsed).__name__}")
        else:
            print(f"ok      {name}: mobility, ellipsoid {r.parsed.to_dict().get('ellipsoid')}")
        continue
    try:
        request = PlanRequest.from_dict(body)
    except Exception as e:  # the generated model refuses one of our own examples
        failures.append(f"{name}: PlanRequest.from_dict: {e!r}")
        continue
    r = plan.sync_detailed(client=api, body=request)
    if r.status_code != 200:
        failures.append(f"{name}: HTTP {int(r.status_code)}: {r.content[:300]!r}")
        continue
    raw = json.loads(r.content)
    if not isinstance(r.parsed, Plan):
        failures.append(f"{name}: the answer did not parse into Plan: {type(r.parsed).__name__}")
        continue
    parsed = r.parsed.to_dict()
    if parsed["status"] != raw["status"] or len(parsed["keyframes"]) != len(raw["keyframes"]):
        failures.append(f"{name}: Plan says {parsed['status']}/{len(parsed['keyframes'])}, the JSON {raw['status']}/{len(raw['keyframes'])}")
        continue
    print(f"ok      {name}: {raw['status']}, {len(raw['keyframes'])} keyframes, {len(raw['corrections'])} correction(s)")

# A request the service refuses (a NaN-free but reversed keyframe order): a 422 Problem.
bad = {"keyframes": [{"time": 1, "pose": {}}, {"time": 0, "pose": {}}]}
r = plan.sync_detailed(client=api, body=PlanRequest.from_dict(bad))
if int(r.status_code) != 422 or not isinstance(r.parsed, Problem):
    failures.append(f"reversed keyframes: HTTP {int(r.status_code)}, parsed {type(r.parsed).__name__}")
else:
    print(f"ok      reversed keyframes: 422 at {r.parsed.errors[0].path if r.parsed.errors else '?'}")

if failures:
    print("\n".join(["FAIL    " + f for f in failures]))
    # The client holds no threads; exit plainly.
    sys.exit(1)
print(f"openapi client: {len(files)} examples and one refusal, all as the schema says")
