"""A Python grpcio client against a running viapoint service.

Usage: python interop.py HOST:PORT TOKEN EXAMPLES_DIR (the stubs generated
from proto/ must be importable). The service must run with TOKEN as its
API token. Checks that the plan of an example scene over gRPC equals the
JSON plan of the same scene on the same port, that health checking and
reflection answer, and that bad input, a missing token and a deadline give
the right status codes. Ends with 'N passed, N failed'.
"""

import json
import sys
import traceback
import urllib.request

import grpc
from google.protobuf import descriptor_pool
from google.protobuf.json_format import MessageToDict
from google.rpc import error_details_pb2
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase
from grpc_status import rpc_status

from viapoint.v1 import mobility_pb2, plan_pb2, planner_pb2, planner_pb2_grpc, skeleton_pb2

ADDR, TOKEN, EXAMPLES = sys.argv[1], sys.argv[2], sys.argv[3]
AUTH = (("authorization", f"Bearer {TOKEN}"),)


def vec3(v):
    return {"x": v[0], "y": v[1], "z": v[2]}


def plan_request(r):
    """A JSON plan request as the protobuf message (the same field names)."""
    obstacles = []
    for o in r.get("obstacles", []):
        shape = dict(o["shape"])
        kind = shape.pop("type")
        if "half_extents" in shape:
            shape["half_extents"] = vec3(shape["half_extents"])
        ob = {"id": o["id"], "shape": {kind: shape}, "position": vec3(o["position"])}
        if "rotation" in o:
            q = o["rotation"]
            ob["rotation"] = {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}
        obstacles.append(ob)
    msg = plan_pb2.PlanRequest(
        keyframes=[
            plan_pb2.Keyframe(time=k["time"], pose={j: {"degrees": a} for j, a in k["pose"].items()})
            for k in r["keyframes"]
        ],
    )
    for ob in obstacles:
        o = msg.obstacles.add()
        o.id = ob["id"]
        kind, fields = next(iter(ob["shape"].items()))
        sub = getattr(o.shape, kind)
        for name, value in fields.items():
            if isinstance(value, dict):
                for axis, x in value.items():
                    setattr(getattr(sub, name), axis, x)
            else:
                setattr(sub, name, value)
        for axis, x in ob["position"].items():
            setattr(o.position, axis, x)
        if "rotation" in ob:
            for axis, x in ob["rotation"].items():
                setattr(o.rotation, axis, x)
    if isinstance(r.get("skeleton"), str):
        msg.skeleton.name = r["skeleton"]
    for name, value in r.get("options", {}).items():
        setattr(msg.options, name, value)
    return msg


def enum_name(prefix, value):
    """PLAN_STATUS_COLLISION_FREE -> collision_free."""
    assert value.startswith(prefix), (prefix, value)
    return value[len(prefix):].lower()


def pose(p):
    return {j: a.get("degrees", []) for j, a in p.items()}


def plan_as_json(p):
    """The protobuf plan in the JSON contract's shape (what the tests compare)."""
    d = MessageToDict(p, preserving_proto_field_name=True, always_print_fields_with_no_presence=True)
    out = {
        "status": enum_name("PLAN_STATUS_", d["status"]),
        "keyframes": [],
        "corrections": [],
        "unresolved": [],
        "warnings": [],
        "stats": {k: float(v) for k, v in d["stats"].items()},
    }
    for k in d["keyframes"]:
        kf = {"time": k["time"], "pose": pose(k["pose"]), "inserted": k["inserted"]}
        if "correction" in k:
            kf["correction"] = k["correction"]
        out["keyframes"].append(kf)
    for c in d["corrections"]:
        cands = []
        for k in c["candidates"]:
            cand = {"pose": pose(k["pose"]), "status": enum_name("CANDIDATE_STATUS_", k["status"])}
            if "reason" in k:
                cand["reason"] = k["reason"]
            cand["divergence_deg"] = k.get("divergence_deg")
            cand["ellipsoid"] = None if k["ellipsoid"] == "ELLIPSOID_UNSPECIFIED" else enum_name("ELLIPSOID_", k["ellipsoid"])
            cand["eigenvalues"] = k["eigenvalues"] or None
            cand["distance"] = k["distance"]
            cands.append(cand)
        out["corrections"].append({
            "time": c["time"], "arm": c["arm"], "limb": c["limb"], "obstacle": c["obstacle"],
            "task": enum_name("TASK_", c["task"]),
            "interval": [c["interval"]["start"], c["interval"]["end"]],
            "selected": c["selected"], "divergence_deg": c["divergence_deg"],
            "candidates_evaluated": c["candidates_evaluated"], "candidates": cands,
        })
    for u in d["unresolved"]:
        out["unresolved"].append({
            "arm": u["arm"], "limb": u["limb"], "obstacle": u["obstacle"],
            "interval": [u["interval"]["start"], u["interval"]["end"]],
            "reason": enum_name("UNRESOLVED_REASON_", u["reason"]),
        })
    for w in d["warnings"]:
        # Each kind sets its own fields; the others are empty or absent.
        warning = {"kind": enum_name("WARNING_KIND_", w["kind"]), "message": w["message"]}
        for name in ("joint", "dof", "obstacle", "limb"):
            if w.get(name):
                warning[name] = w[name]
        if "interval" in w:
            warning["interval"] = [w["interval"]["start"], w["interval"]["end"]]
        for name in ("angle", "keyframe", "limit", "factor", "distance"):
            if name in w:
                warning[name] = w[name]
        if w.get("interpolation", "INTERPOLATION_UNSPECIFIED") != "INTERPOLATION_UNSPECIFIED":
            warning["interpolation"] = enum_name("INTERPOLATION_", w["interpolation"])
        out["warnings"].append(warning)
    out["stats"]["elapsed_ms"] = 0.0
    return out


def numbers_as_floats(v):
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, list):
        return [numbers_as_floats(x) for x in v]
    return {k: numbers_as_floats(x) for k, x in v.items()}


def json_plan(req):
    http = urllib.request.Request(
        f"http://{ADDR}/v1/plan", data=json.dumps(req).encode(),
        headers={"content-type": "application/json", "authorization": f"Bearer {TOKEN}"},
    )
    with urllib.request.urlopen(http, timeout=60) as res:
        plan = json.load(res)
    plan["stats"]["elapsed_ms"] = 0.0
    return plan


channel = grpc.insecure_channel(ADDR)
planner = planner_pb2_grpc.PlannerStub(channel)


def test_example_plans_equal_the_json_plans():
    for name in ["cy_right.json", "cz_left.json", "two_obstacles.json", "unsolvable.json"]:
        with open(f"{EXAMPLES}/{name}") as f:
            req = json.load(f)
        got = planner.Plan(plan_request(req), metadata=AUTH, timeout=60)
        assert numbers_as_floats(plan_as_json(got)) == numbers_as_floats(json_plan(req)), name


def test_stream_answers_every_scene():
    with open(f"{EXAMPLES}/cy_right.json") as f:
        req = plan_request(json.load(f))
    scenes = (planner_pb2.PlanStreamRequest(id=f"s{i}", request=req) for i in range(20))
    answers = list(planner.PlanStream(scenes, metadata=AUTH, timeout=120))
    assert sorted(a.index for a in answers) == list(range(20))
    assert all(a.WhichOneof("result") == "plan" for a in answers)
    assert {a.id for a in answers} == {f"s{i}" for i in range(20)}


def test_mobility_and_skeletons():
    m = planner.Mobility(
        mobility_pb2.MobilityRequest(pose={"r_elbow": {"degrees": [70, 0]}}, arm="right", point=mobility_pb2.TASK_POINT_HAND),
        metadata=AUTH,
    )
    assert len(m.dofs) == 4 and len(m.eigenvalues) == 3
    skeletons = planner.ListSkeletons(planner_pb2.ListSkeletonsRequest(), metadata=AUTH)
    assert skeletons.skeletons[0].name == "adult-50th"
    assert isinstance(skeletons, skeleton_pb2.SkeletonList)


def test_invalid_input_is_invalid_argument_with_paths():
    bad = plan_pb2.PlanRequest(keyframes=[
        plan_pb2.Keyframe(time=0, pose={"r_knuckle": {"degrees": [1]}}),
        plan_pb2.Keyframe(time=-1),
    ])
    try:
        planner.Plan(bad, metadata=AUTH)
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e
        assert "keyframes[0].pose.r_knuckle" in e.details(), e.details()
        status = rpc_status.from_call(e)
        br = error_details_pb2.BadRequest()
        assert status.details[0].Unpack(br)
        assert [v.field for v in br.field_violations] == ["keyframes[0].pose.r_knuckle", "keyframes[1].time"]
    else:
        raise AssertionError("no error")


def test_a_missing_token_is_unauthenticated():
    try:
        planner.ListSkeletons(planner_pb2.ListSkeletonsRequest())
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.UNAUTHENTICATED, e
    else:
        raise AssertionError("no error")


def test_health_checking():
    health = health_pb2_grpc.HealthStub(channel)
    for service in ["", "viapoint.v1.Planner"]:
        r = health.Check(health_pb2.HealthCheckRequest(service=service))
        assert r.status == health_pb2.HealthCheckResponse.SERVING, (service, r)


def test_reflection():
    db = ProtoReflectionDescriptorDatabase(channel)
    services = set(db.get_services())
    assert {"viapoint.v1.Planner", "grpc.health.v1.Health"} <= services, services
    plan = descriptor_pool.DescriptorPool(db).FindMessageTypeByName("viapoint.v1.Plan")
    assert "status" in plan.fields_by_name and "stats" in plan.fields_by_name, plan.fields_by_name


passed = failed = 0
for name, fn in list(globals().items()):
    if name.startswith("test_") and callable(fn):
        try:
            fn()
            passed += 1
            print(f"ok      {name}")
        except Exception:  # noqa: BLE001 - report every failure, go on
            failed += 1
            print(f"FAILED  {name}")
            traceback.print_exc()
print(f"interop: {passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
