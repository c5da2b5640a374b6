// A gRPC-Web client against a running viapoint service: Connect's gRPC-Web
// transport from npm (@connectrpc/connect-node), over HTTP/1.1 as a browser
// sends it, on the service's one port.
//
// Usage: node client.mjs HOST:PORT TOKEN EXAMPLES_DIR DESCRIPTORS
// (DESCRIPTORS: a FileDescriptorSet of proto/, e.g. from `buf build`; the
// service must run with TOKEN as its API token). The messages are built at
// run time from the descriptors, no code generation.
//
// Checks that each plan over gRPC-Web, turned back into the JSON contract's
// shape by the rules of docs/grpc.md ("How the protobuf maps to the JSON
// contract"), equals the JSON plan of the same request on the same port,
// whole; the same for mobility; the skeleton list; INVALID_ARGUMENT with
// the JSON path; UNAUTHENTICATED without the token. Ends with
// "N passed, N failed" and a non-zero exit status on any failure.

import { readFileSync } from "node:fs";
import { join } from "node:path";
import { Code, ConnectError, createClient } from "@connectrpc/connect";
import { createGrpcWebTransport } from "@connectrpc/connect-node";
import { createFileRegistry, fromBinary, fromJson, toJson } from "@bufbuild/protobuf";
import { FileDescriptorSetSchema } from "@bufbuild/protobuf/wkt";

const [addr, token, examples, descriptors] = process.argv.slice(2);
if (!descriptors) {
  console.error("usage: node client.mjs HOST:PORT TOKEN EXAMPLES_DIR DESCRIPTORS");
  process.exit(2);
}
const registry = createFileRegistry(fromBinary(FileDescriptorSetSchema, readFileSync(descriptors)));
const schema = (name) => registry.getMessage(`viapoint.v1.${name}`);
const planner = registry.getService("viapoint.v1.Planner");
const client = createClient(planner, createGrpcWebTransport({ baseUrl: `http://${addr}`, httpVersion: "1.1" }));
const auth = { headers: { authorization: `Bearer ${token}` } };
// Protobuf JSON with the .proto's field names (which are the JSON
// contract's) and every implicit field written, as docs/grpc.md assumes.
const protoJson = (name, message) => toJson(schema(name), message, { useProtoFieldName: true, alwaysEmitImplicit: true });

// ---------------------------------------------------------------- JSON -> protobuf JSON

const v3 = ([x, y, z]) => ({ x, y, z });
const quat = ([x, y, z, w]) => ({ x, y, z, w });
const poseIn = (pose) => Object.fromEntries(Object.entries(pose).map(([j, a]) => [j, { degrees: a }]));

function shapeIn({ type, ...fields }) {
  const f = { ...fields };
  if (f.half_extents) f.half_extents = v3(f.half_extents);
  if (f.points) f.points = f.points.map(v3);
  if (f.vertices) f.vertices = f.vertices.map(v3);
  if (f.indices) f.indices = f.indices.map(([i, j, k]) => ({ i, j, k }));
  return { [type]: f };
}

/** A JSON plan request in protobuf JSON (examples name their skeleton). */
function planRequestIn(r) {
  const out = {
    keyframes: r.keyframes.map((k) => ({
      time: k.time,
      pose: poseIn(k.pose),
      ...(k.root ? { root: { position: v3(k.root.position), ...(k.root.rotation ? { rotation: quat(k.root.rotation) } : {}) } } : {}),
    })),
    obstacles: (r.obstacles ?? []).map((o) => ({
      id: o.id,
      shape: shapeIn(o.shape),
      position: v3(o.position),
      ...(o.rotation ? { rotation: quat(o.rotation) } : {}),
    })),
  };
  if (r.skeleton !== undefined) out.skeleton = { name: r.skeleton };
  if (r.options) out.options = r.options;
  if (r.convention) out.convention = `CONVENTION_${r.convention.toUpperCase()}`;
  return out;
}

// ---------------------------------------------------------------- protobuf JSON -> JSON

const arr3 = (v) => [v.x, v.y, v.z];
const arr4 = (q) => [q.x, q.y, q.z, q.w];
const interval = (i) => [i.start, i.end];
const poseOut = (m) => Object.fromEntries(Object.entries(m).map(([j, a]) => [j, a.degrees]));
const rotationsOut = (m) => Object.fromEntries(Object.entries(m).map(([j, q]) => [j, arr4(q)]));
const rootOut = (r) => ({ position: arr3(r.position), rotation: arr4(r.rotation) });
/** `PLAN_STATUS_COLLISION_FREE` -> `collision_free`; an `…_UNSPECIFIED` -> undefined. */
const enumOut = (value, prefix) => (value.endsWith("_UNSPECIFIED") ? undefined : value.slice(prefix.length + 1).toLowerCase());
/** 64-bit integers are strings in protobuf JSON. */
const int64 = (s) => Number(s);
/** Drops the keys whose value is undefined (absent in the JSON contract). */
const present = (o) => Object.fromEntries(Object.entries(o).filter(([, v]) => v !== undefined));
const nonEmpty = (s) => (s === "" ? undefined : s);

function planOut(p) {
  return present({
    status: enumOut(p.status, "PLAN_STATUS"),
    keyframes: p.keyframes.map((k) =>
      present({
        time: k.time,
        pose: poseOut(k.pose),
        inserted: k.inserted,
        correction: k.correction,
        root: k.root && rootOut(k.root),
        rotations: Object.keys(k.rotations).length ? rotationsOut(k.rotations) : undefined,
      }),
    ),
    corrections: p.corrections.map((c) => ({
      time: c.time,
      arm: c.arm,
      limb: c.limb,
      obstacle: c.obstacle,
      task: enumOut(c.task, "TASK"),
      interval: interval(c.interval),
      selected: c.selected,
      divergence_deg: c.divergence_deg,
      candidates_evaluated: c.candidates_evaluated,
      candidates: c.candidates.map((k) =>
        present({
          pose: poseOut(k.pose),
          status: enumOut(k.status, "CANDIDATE_STATUS"),
          reason: k.reason,
          divergence_deg: k.divergence_deg ?? null,
          ellipsoid: enumOut(k.ellipsoid, "ELLIPSOID") ?? null,
          eigenvalues: k.eigenvalues.length ? k.eigenvalues : null,
          distance: k.distance,
        }),
      ),
    })),
    unresolved: p.unresolved.map((u) => ({
      arm: u.arm,
      limb: u.limb,
      obstacle: u.obstacle,
      interval: interval(u.interval),
      reason: enumOut(u.reason, "UNRESOLVED_REASON"),
    })),
    warnings: p.warnings.map((w) =>
      present({
        kind: enumOut(w.kind, "WARNING_KIND"),
        message: w.message,
        joint: nonEmpty(w.joint),
        dof: nonEmpty(w.dof),
        interval: w.interval && interval(w.interval),
        angle: w.angle,
        keyframe: w.keyframe,
        limit: w.limit,
        obstacle: nonEmpty(w.obstacle),
        factor: w.factor,
        limb: nonEmpty(w.limb),
        interpolation: enumOut(w.interpolation, "INTERPOLATION"),
        distance: w.distance,
      }),
    ),
    frames: p.frames.length
      ? p.frames.map((f) =>
          present({
            time: f.time,
            pose: poseOut(f.pose),
            rotations: Object.keys(f.rotations).length ? rotationsOut(f.rotations) : undefined,
            root: f.root && rootOut(f.root),
            extra: f.extra || undefined,
          }),
        )
      : undefined,
    stats: {
      elapsed_ms: 0,
      candidates_evaluated: int64(p.stats.candidates_evaluated),
      collision_queries: int64(p.stats.collision_queries),
      iterations: int64(p.stats.iterations),
    },
  });
}

function mobilityOut(m) {
  const rows = (r) => r.map((row) => row.values);
  return present({
    dofs: m.dofs,
    inertia: rows(m.inertia),
    jacobian: rows(m.jacobian),
    mobility: rows(m.mobility),
    eigenvalues: m.eigenvalues,
    eigenvectors: m.eigenvectors.map(arr3),
    ellipsoid: enumOut(m.ellipsoid, "ELLIPSOID"),
    preferred_axis: arr3(m.preferred_axis),
    plane_normal: m.plane_normal && arr3(m.plane_normal),
    positions: { shoulder: arr3(m.positions.shoulder), elbow: arr3(m.positions.elbow), point: arr3(m.positions.point) },
  });
}

// ---------------------------------------------------------------- checks

/** Deep equality of JSON values; numbers by value (-0 equals 0, as in JSON). */
function same(a, b, path = "$") {
  if (typeof a === "number" && typeof b === "number") {
    if (a !== b) throw new Error(`${path}: ${a} vs ${b}`);
    return;
  }
  if (Array.isArray(a) || Array.isArray(b)) {
    if (!Array.isArray(a) || !Array.isArray(b) || a.length !== b.length) {
      throw new Error(`${path}: ${JSON.stringify(a)?.slice(0, 120)} vs ${JSON.stringify(b)?.slice(0, 120)}`);
    }
    a.forEach((x, i) => same(x, b[i], `${path}[${i}]`));
    return;
  }
  if (a && b && typeof a === "object" && typeof b === "object") {
    const ka = Object.keys(a).sort();
    const kb = Object.keys(b).sort();
    if (ka.join() !== kb.join()) throw new Error(`${path}: keys ${ka} vs ${kb}`);
    ka.forEach((k) => same(a[k], b[k], `${path}.${k}`));
    return;
  }
  if (a !== b) throw new Error(`${path}: ${JSON.stringify(a)} vs ${JSON.stringify(b)}`);
}

async function postJson(path, body) {
  const res = await fetch(`http://${addr}${path}`, {
    method: "POST",
    headers: { "content-type": "application/json", authorization: `Bearer ${token}` },
    body: JSON.stringify(body),
  });
  if (res.status !== 200) throw new Error(`${path}: HTTP ${res.status} ${await res.text()}`);
  const json = await res.json();
  if (json.stats) json.stats.elapsed_ms = 0;
  return json;
}

async function expectCode(code, call, check = () => {}) {
  try {
    await call();
  } catch (e) {
    const err = ConnectError.from(e);
    if (err.code !== code) throw new Error(`expected ${Code[code]}, got ${Code[err.code]}: ${err.rawMessage}`);
    check(err);
    return;
  }
  throw new Error(`expected ${Code[code]}, the call succeeded`);
}

const example = (name) => JSON.parse(readFileSync(join(examples, `${name}.json`), "utf8"));

/** The cylinder as a game engine sends it (tests/it/support/scenes.rs `engine_scene`). */
const engineScene = {
  convention: "unreal",
  keyframes: [
    { time: 0, pose: { r_shoulder: [0, 10, 0], r_elbow: [-5, 0] }, root: { position: [0, 0, 0] } },
    {
      time: 1,
      pose: { r_shoulder: [80, 10, 0], r_elbow: [30, 0] },
      root: { position: [2, -5, 0], rotation: [0, 0, -0.043619387365336, 0.999048221581858] },
    },
  ],
  obstacles: [{ id: "Cy", shape: { type: "cylinder", radius: 4, half_height: 20 }, position: [45, 30, 100] }],
  options: { max_keyframes_inserted: 2, clamp_to_limits: true, output_rate_hz: 4, clearance: 0.5 },
};

const checks = [];
const check = (name, f) => checks.push([name, f]);

check("the skeleton list over gRPC-Web", async () => {
  const list = await client.listSkeletons({}, auth);
  const names = list.skeletons.map((s) => s.name);
  if (!names.includes("adult-50th")) throw new Error(`skeletons: ${names}`);
});

for (const [name, request] of [
  ["cy_right", example("cy_right")],
  ["unsolvable", example("unsolvable")],
  ["engine scene (unreal, roots, clamp, 4 Hz frames)", engineScene],
]) {
  check(`plan of ${name} over gRPC-Web equals the JSON plan`, async () => {
    const message = fromJson(schema("PlanRequest"), planRequestIn(request));
    const answer = await client.plan(message, auth);
    const json = await postJson("/v1/plan", request);
    same(planOut(protoJson("Plan", answer)), json);
  });
}

check("mobility over gRPC-Web equals the JSON answer", async () => {
  const request = example("mobility_right_hand");
  const message = fromJson(schema("MobilityRequest"), {
    pose: poseIn(request.pose),
    arm: request.arm,
    point: `TASK_POINT_${request.point.toUpperCase()}`,
  });
  const answer = await client.mobility(message, auth);
  same(mobilityOut(protoJson("MobilityResponse", answer)), await postJson("/v1/mobility", request));
});

check("a bad request is INVALID_ARGUMENT with the JSON path", async () => {
  const bad = planRequestIn({ keyframes: [{ time: 0, pose: { r_knuckle: [1] } }, { time: 1, pose: {} }] });
  await expectCode(Code.InvalidArgument, () => client.plan(fromJson(schema("PlanRequest"), bad), auth), (err) => {
    if (!err.rawMessage.includes("keyframes[0].pose.r_knuckle")) throw new Error(`message: ${err.rawMessage}`);
  });
});

check("no token is UNAUTHENTICATED", async () => {
  await expectCode(Code.Unauthenticated, () => client.listSkeletons({}));
});

let passed = 0;
let failed = 0;
for (const [name, f] of checks) {
  try {
    await f();
    passed += 1;
    console.log(`ok   ${name}`);
  } catch (e) {
    failed += 1;
    console.log(`FAIL ${name}: ${e.stack ?? e}`);
  }
}
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
