openapi: 3.1.0
jsonSchemaDialect: https://json-schema.org/draft/2020-12/schema
info:
  title: viapoint
  version: 0.1.0
  summary: Collision-free keyframe animation of human arms, the way people move.
  description: |
    viapoint turns a sparse keyframe animation of a human figure into a
    collision-free one. A client posts a skeleton, keyframes and an obstacle
    scene; viapoint interpolates the keyframes with a clamped C2 cubic
    spline, finds where the arms hit something, and inserts intermediate
    keyframes ("via points") chosen by the mobility model of Nebel,
    "Realistic collision avoidance of upper limbs based on neuroscience
    models" (Eurographics 2000): the posture least sensitive to
    perturbations towards the obstacle. It answers with the augmented
    keyframe list and, for every correction, the diagnostics of every
    candidate posture it weighed.

    **Units and conventions.** Metres, seconds, kilograms. Every joint angle
    and every divergence in a request or response is in **degrees**.
    Matrices (inertia, Jacobian, mobility) are in SI units with joint angles
    in radians, as arrays of rows. World frame: right-handed, +Y up, the
    figure faces +Z, +X is the figure's left (glTF). Quaternions are
    `[x, y, z, w]`.

    **Fields left out.** What the service assumes for an optional field it
    is not sent is in the field's description ("When absent, …") and in
    `x-when-absent`, never in a schema `default`: generated clients send a
    default (or make the field required), and a field's value when absent
    may depend on the request (a length's on its `convention`). Sending the
    `x-when-absent` value means the same as leaving the field out.

    **gRPC.** The same port answers gRPC (HTTP/2 cleartext) with the same
    contract, field for field: `proto/viapoint/v1/*.proto`, service
    `viapoint.v1.Planner` (see `docs/grpc.md`).

    **Determinism.** The same request gives the same response, bit for bit,
    on the same build — except `stats.elapsed_ms`, the one wall-clock
    number of a plan.

    **Unresolved is not an error.** An animation that cannot be fully
    corrected is a 200 with `status: "unresolved"` and the reasons. Errors
    are for requests that cannot be understood.

    **Errors** are RFC 9457 problem details (`application/problem+json`)
    everywhere, including unknown routes (404) and methods (405), and
    requests that are not HTTP/1.1 at all (400 `bad-http-request`, 431
    `headers-too-large`, 414 `uri-too-long`, answered before any route).
    Contract violations (422) list the JSON path and reason of every bad
    field in `errors`.

    **JSON, exactly.** A key appears at most once in any object of a
    request (pose maps included); a duplicate is a 422 naming its path.
    `null` is accepted only where a schema lists it (a joint's `parent`);
    elsewhere it is a 422: leave an optional field out to take its default.

    **Capacity.** Plans compute on a bounded worker pool (one worker per
    core by default) behind a bounded queue; when both are full a request
    waits in a bounded waiting room, served in arrival order, for at most
    `--max-wait-ms`; past the room or the wait the answer is 503 with a
    `Retry-After` estimated from the line ahead. Each plan has a compute deadline
    (`--deadline-ms`, 10 s by default; `options.deadline_ms` can lower it);
    a plan that reaches it answers `unresolved` with reason `deadline`.

    **Memory.** Array sizes are counted against the limits while a body is
    first read, before anything is built. An answer may return at most
    `--max-answer-frames` sampled frames (frames × scenes with
    `include_frames`; more is a 422 before planning) and
    `--max-answer-bytes` bytes (422 `answer-too-large`; a batch's results
    share it in request order). Bodies and answers
    in flight share one budget (`--max-inflight-bytes`); past it the answer
    is 503 `overloaded` at once.

    **Shutdown.** On SIGTERM, `/readyz` turns 503 while the service keeps
    serving for `--shutdown-drain-ms`; then it stops accepting and answers
    every admitted request within `--shutdown-grace-ms`: plans get the
    grace's remainder as their deadline, and a request that cannot start
    or finish in time is a 503 `shutting-down`.

    **Compression.** JSON answers of 1 KiB or more, the streamed batch
    answer (still item by item), BVH and glTF files are encoded in gzip,
    br or zstd (`Content-Encoding`) as `Accept-Encoding` accepts them (of
    equal q-values zstd first, then br, then gzip). Limits
    count the answer before compression. Request bodies of `POST /v1/*` may
    be sent with `Content-Encoding: gzip`, `br` or `zstd` (one coding): the
    body-size limit counts the inflated bytes, so a body that inflates
    past it is a 413, read no further than the limit; any other coding is
    a 415 whose `Accept-Encoding` header names the three.

    **Connections.** A kept-alive connection waiting for its next request
    stays open for `--keep-alive-timeout-ms` (120 s by default) without a
    byte, which HTTP/1.1 answers state as `Keep-Alive: timeout=<seconds>`;
    a client pool should drop idle connections before that; over HTTP/2 a
    client's pings count as bytes, and the service pings a peer silent for
    `--http2-keep-alive-interval-ms` (30 s), closing the connection if no
    answer comes within as long again. A request head
    must arrive in full within `--header-timeout-ms` (10 s) of its first
    byte, or the connection is closed without an answer.

    **Authentication** is off by default. With `--api-token`, every `/v1/*`
    route needs `Authorization: Bearer <token>`; `/healthz`, `/readyz`,
    `/metrics` and `/openapi.yaml` stay open.

    **Request ids.** Send `x-request-id` (1–128 visible ASCII characters)
    to have it in the service's logs; otherwise one is generated. Either
    way it is echoed in the response. On `/v1/*` an id outside that schema
    is a 400 (`bad-request-id`); the operations routes, which do not
    declare the header, replace it with a generated one.
  license:
    name: Apache-2.0
    identifier: Apache-2.0
servers:
  - url: http://127.0.0.1:8080
    description: The default bind address of `viapoint serve`.
tags:
  - name: planning
    description: Plans and the mobility model.
  - name: skeletons
    description: The built-in figures.
  - name: operations
    description: Health, readiness, metrics and this document; never authenticated.

paths:
  /v1/plan:
    post:
      tags: [planning]
      operationId: plan
      summary: Make one keyframe animation collision-free.
      description: |
        Interpolates the keyframes, detects collisions of the arms with the
        obstacles (and with the body, unless `self_collision` is false),
        and inserts via points until the animation is collision-free, no
        candidate is valid, `max_keyframes_inserted` is reached, or the
        deadline passes. Input keyframes are never changed, dropped or moved.

        The `Accept` header chooses the answer (docs/engines.md): JSON (the
        default, also for `*/*`), `model/gltf-binary` (a binary glTF 2.0
        scene: the figure as a skin, limb capsules and obstacles as meshes,
        the `corrected` and `original` motions as animations, via points as
        marker nodes) or `application/x-bvh` (the corrected motion as BVH).
        Files are sampled from the planner's spline at `rate_hz`; the plan's
        status is in the `x-viapoint-status` header. Accepting none of the
        three is a 406.

        A glTF scene as the body (`Content-Type: model/gltf-binary`, a
        `.glb` with a skinned rig, its animation and the obstacles as mesh
        nodes marked `"extras": {"viapoint": "obstacle"}` or named in
        `obstacles`, each the sphere, box, cylinder or capsule its mesh
        is to within 2% of its smallest half-size, else the mesh's convex
        hull) is planned as a
        rig (docs/engines.md, "Your own rig"): the figure is `adult-50th`'s
        placed and sized by the rig's bones through the bone map `map`,
        the keyframes are the animation's at its keyframe times (or
        `times`), and the answer is the same file with an animation named
        `corrected` added (only the corrected arms' bone rotations differ
        from the original's), a node per via point (marked
        `"extras": {"viapoint": "via point"}`), the JSON plan in its `extras.viapoint_plan` (the figure in `extras.viapoint_figure`)
        and the status in `x-viapoint-status`. Options may stand in the
        scene's `extras.viapoint_options` or in the query, one parameter
        per option (`clearance=0.02`), the query's over the file's. Such a body is answered only as
        `model/gltf-binary` (another `Accept` is a 406).
      security:
        - {}
        - bearer: []
      parameters:
        - $ref: '#/components/parameters/RequestId'
        - name: rate_hz
          in: query
          required: false
          description: >-
            Frame rate of a glTF or BVH answer, Hz (30 when left out; above
            0, at most 1000, at least one frame interval over the animation,
            and at most 20 000 samples over it). Only with a glTF or BVH
            `Accept`; a 422 with a JSON answer, and when given twice. (No
            schema `default`: a
            generated client would send it with every request, JSON ones
            too.)
          schema:
            type: number
            exclusiveMinimum: 0
            maximum: 1000
        - name: map
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the bone map from the rig's
            bones to the figure's joints, `adult-50th` (its own joint names,
            when left out), `mixamo`, `rigify`, `cmu`, `unity` (bones named
            as Unity's HumanBodyBones), `vrm` (the bones a VRM avatar's own
            humanoid extension names by node index, VRM 0.x or 1.0), or a
            bone map object as JSON text (docs/engines.md). A 422 with a
            JSON body.
          schema:
            type: string
        - name: animation
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the name of the animation to
            plan (its first when left out). A 422 with a JSON body.
          schema:
            type: string
        - name: times
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: keyframe times, seconds,
            comma-separated (the animation's own keyframe times when left
            out). A 422 with a JSON body.
          schema:
            type: string
        - name: obstacles
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: mesh nodes to plan as
            obstacles, by their names, comma-separated (`Pole,Table`),
            besides the nodes marked `"extras": {"viapoint": "obstacle"}`.
            A name no node has, or a node without a mesh, is a 422 at
            `obstacles[k]`; a 422 with a JSON body.
          schema:
            type: string
        - name: frames
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `frames`, as
            a JSON request's `options.frames` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `frames`. A 422
            with a JSON body.
          schema:
            type: integer
            description: A count of samples.
            minimum: 2
        - name: clearance
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `clearance`, as
            a JSON request's `options.clearance` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `clearance`. A 422
            with a JSON body.
          schema:
            type: number
            description: Metres (centimetres under `unreal`).
            minimum: 0
        - name: proximity
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `proximity`, as
            a JSON request's `options.proximity` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `proximity`. A 422
            with a JSON body.
          schema:
            type: number
            description: Metres (centimetres under `unreal`).
        - name: divergence_limit_deg
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `divergence_limit_deg`, as
            a JSON request's `options.divergence_limit_deg` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `divergence_limit_deg`. A 422
            with a JSON body.
          schema:
            type: number
            minimum: 0
            maximum: 90
        - name: max_keyframes_inserted
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `max_keyframes_inserted`, as
            a JSON request's `options.max_keyframes_inserted` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `max_keyframes_inserted`. A 422
            with a JSON body.
          schema:
            type: integer
            description: A count of via points.
            minimum: 0
        - name: self_collision
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `self_collision`, as
            a JSON request's `options.self_collision` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `self_collision`. A 422
            with a JSON body.
          schema:
            type: boolean
        - name: caution
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `caution`, as
            a JSON request's `options.caution` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `caution`. A 422
            with a JSON body.
          schema:
            type: number
            description: A dimensionless weight.
            minimum: 0
            maximum: 1
        - name: deadline_ms
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `deadline_ms`, as
            a JSON request's `options.deadline_ms` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `deadline_ms`. A 422
            with a JSON body.
          schema:
            type: integer
            minimum: 1
        - name: include_frames
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `include_frames`, as
            a JSON request's `options.include_frames` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `include_frames`. A 422
            with a JSON body.
          schema:
            type: boolean
        - name: include_candidates
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `include_candidates`, as
            a JSON request's `options.include_candidates` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `include_candidates`. A 422
            with a JSON body.
          schema:
            type: boolean
        - name: output_rate_hz
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `output_rate_hz`, as
            a JSON request's `options.output_rate_hz` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `output_rate_hz`. A 422
            with a JSON body.
          schema:
            type: number
            exclusiveMinimum: 0
            maximum: 1000
        - name: clamp_to_limits
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `clamp_to_limits`, as
            a JSON request's `options.clamp_to_limits` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `clamp_to_limits`. A 422
            with a JSON body.
          schema:
            type: boolean
        - name: include_positions
          in: query
          required: false
          description: >-
            With a glTF scene as the body only: the plan option `include_positions`, as
            a JSON request's `options.include_positions` takes it (and in its unit),
            over the scene's `extras.viapoint_options`; a value that does
            not read or breaks the option's rule is a 422 at `include_positions`. A 422
            with a JSON body.
          schema:
            type: boolean
      requestBody:
        description: >-
          JSON, or a binary glTF 2.0 scene with a rig (`model/gltf-binary`);
          optionally sent with `Content-Encoding` gzip, br or zstd (the size
          limit counts the inflated bytes).
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PlanRequest'
            examples:
              cy_right:
                summary: Right arm reaching past a vertical cylinder (examples/cy_right.json)
                value:
                  skeleton: adult-50th
                  keyframes:
                    - time: 0
                      pose: { r_shoulder: [20, 20, 0], r_elbow: [30, 0] }
                    - time: 1
                      pose: { r_shoulder: [60, -20, 40], r_elbow: [60, 0] }
                  obstacles:
                    - id: Cy
                      shape: { type: cylinder, radius: 0.04, half_height: 0.5 }
                      position: [-0.2, 0.987, 0.4015]
              with_options:
                summary: A ball in the path, with options
                value:
                  keyframes:
                    - time: 0
                      pose: { r_shoulder: [0, 10, 0], r_elbow: [20, 0] }
                    - time: 1
                      pose: { r_shoulder: [80, 10, 0], r_elbow: [30, 0] }
                  obstacles:
                    - id: Ball
                      shape: { type: sphere, radius: 0.05 }
                      position: [-0.3, 1.05, 0.45]
                  options:
                    frames: 40
                    clearance: 0.01
                    max_keyframes_inserted: 4
                    include_candidates: false
                    deadline_ms: 2000
              engine:
                summary: As a game engine sends it — Unreal axes and centimetres, the figure walking and turning, an angle clamped, frames baked at 30 Hz
                value:
                  convention: unreal
                  keyframes:
                    - time: 0
                      pose: { r_shoulder: [0, 10, 0], r_elbow: [-5, 0] }
                      root: { position: [0, 0, 0] }
                    - time: 1
                      pose: { r_shoulder: [80, 10, 0], r_elbow: [30, 0] }
                      root: { position: [2, -5, 0], rotation: [0, 0, -0.043619387365336, 0.999048221581858] }
                  obstacles:
                    - id: Cy
                      shape: { type: cylinder, radius: 4, half_height: 20 }
                      position: [45, 30, 100]
                  options:
                    max_keyframes_inserted: 2
                    clamp_to_limits: true
                    output_rate_hz: 30
                    clearance: 0.5
                    include_candidates: false
          model/gltf-binary:
            schema:
              description: >-
                A binary glTF 2.0 file (.glb): a skin (the rig), an
                animation, obstacles as mesh nodes marked
                `"extras": {"viapoint": "obstacle"}`; every accessor is
                bounds-checked and the file is limited by `--max-body-bytes`.
              type: string
              contentMediaType: model/gltf-binary
      responses:
        '200':
          description: The plan (also when `status` is `unresolved`).
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
            x-viapoint-status:
              description: The plan's `status` (`collision_free` or `unresolved`), on glTF and BVH answers.
              schema:
                type: string
                enum: [collision_free, unresolved]
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Plan'
              examples:
                corrected:
                  $ref: '#/components/examples/Plan'
            model/gltf-binary:
              schema:
                description: >-
                  A binary glTF 2.0 file (.glb), metres, +Y up, the figure
                  facing +Z; for a glTF scene sent as the body, that file with
                  the animation `corrected` added.
                type: string
                contentMediaType: model/gltf-binary
            application/x-bvh:
              schema:
                description: >-
                  BVH text: HIERARCHY from the skeleton (offsets in metres;
                  three rotation channels on every joint, the DOFs' first,
                  the others 0; the root three position channels more),
                  MOTION of the corrected animation at `rate_hz` (angles in
                  degrees).
                type: string
                contentMediaType: application/x-bvh
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '406':
          description: The `Accept` header allows none of JSON, `model/gltf-binary` and `application/x-bvh`.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '408':
          $ref: '#/components/responses/BodyTimeout'
        '413':
          $ref: '#/components/responses/TooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Invalid'
        '500':
          $ref: '#/components/responses/Internal'
        '503':
          $ref: '#/components/responses/Overloaded'

  /v1/plan/batch:
    post:
      tags: [planning]
      operationId: planBatch
      summary: Plan many scenes at once, in parallel.
      description: |
        Each element of `requests` is a plan request, validated and planned
        on its own and in parallel on the worker pool (a game server plans
        many characters per tick). Results come back in request order,
        each either `{"plan": ...}` or `{"error": problem}`: one bad scene
        does not fail the others. The batch takes one place in the
        admission queue; its items share the workers with other requests.
        Only an invalid envelope (not JSON, no `requests`, an empty batch,
        more than `--max-batch` scenes) fails the whole request.

        The answer is streamed: once the envelope is valid the status is
        200, and each result is sent as soon as it and every result before
        it are ready, so a client reading the body as it arrives gets the
        first results while later ones are still planned. The body has no
        `Content-Length` (chunked on HTTP/1.1); its JSON is the same, byte
        for byte, as if it were sent whole.

        The results share `--max-answer-bytes` in request order: a result
        that would pass what the results before it left is an
        `{"error": problem}` of type `answer-too-large` (422) instead, so
        the same request always gives the same results, whichever scene is
        planned first.
      security:
        - {}
        - bearer: []
      parameters:
        - $ref: '#/components/parameters/RequestId'
      requestBody:
        description: JSON, optionally sent with `Content-Encoding` gzip, br or zstd (the size limit counts the inflated bytes).
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BatchRequest'
            examples:
              two_scenes:
                summary: One valid scene, one with an unknown joint
                value:
                  requests:
                    - keyframes:
                        - time: 0
                          pose: { r_shoulder: [0, 10, 0], r_elbow: [20, 0] }
                        - time: 1
                          pose: { r_shoulder: [80, 10, 0], r_elbow: [30, 0] }
                      obstacles:
                        - id: Ball
                          shape: { type: sphere, radius: 0.05 }
                          position: [-0.3, 1.05, 0.45]
                    - keyframes:
                        - time: 0
                          pose: { r_knuckle: [10] }
                        - time: 1
                          pose: {}
      responses:
        '200':
          description: One result per request, in order.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/BatchResponse'
              examples:
                mixed:
                  summary: A plan and a problem
                  value:
                    results:
                      - plan:
                          status: collision_free
                          keyframes:
                            - { time: 0.0, pose: { r_shoulder: [0.0, 10.0, 0.0], r_elbow: [20.0, 0.0] }, inserted: false }
                            - { time: 1.0, pose: { r_shoulder: [80.0, 10.0, 0.0], r_elbow: [30.0, 0.0] }, inserted: false }
                          corrections: []
                          unresolved: []
                          warnings: []
                          stats: { elapsed_ms: 41.2, candidates_evaluated: 0, collision_queries: 120, iterations: 0 }
                      - error:
                          type: https://viapoint.dev/problems/invalid-request
                          title: Invalid request
                          status: 422
                          detail: "keyframes[0].pose.r_knuckle: unknown joint 'r_knuckle' in skeleton 'adult-50th'"
                          errors:
                            - path: keyframes[0].pose.r_knuckle
                              reason: unknown joint 'r_knuckle' in skeleton 'adult-50th'
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '408':
          $ref: '#/components/responses/BodyTimeout'
        '413':
          $ref: '#/components/responses/TooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Invalid'
        '500':
          $ref: '#/components/responses/Internal'
        '503':
          $ref: '#/components/responses/Overloaded'

  /v1/mobility:
    post:
      tags: [planning]
      operationId: mobility
      summary: The mobility of one arm posture (paper section 3.2, equations 1–8).
      description: |
        For the arm's DOFs (the shoulder's DOFs plus the elbow's flexion),
        the inertia matrix I(q), the Jacobian J of the task point, the
        mobility matrix W = J I⁺ Jᵀ, its eigen-decomposition and the
        ellipsoid it describes. The least mobile direction, v₁, is the
        direction in which the arm is most stable.
      security:
        - {}
        - bearer: []
      parameters:
        - $ref: '#/components/parameters/RequestId'
      requestBody:
        description: JSON, optionally sent with `Content-Encoding` gzip, br or zstd (the size limit counts the inflated bytes).
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MobilityRequest'
            examples:
              right_hand:
                summary: The right hand, arm raised forward (examples/mobility_right_hand.json)
                value:
                  skeleton: adult-50th
                  pose: { r_shoulder: [40, 20, 10], r_elbow: [70, 0] }
                  arm: right
                  point: hand
      responses:
        '200':
          description: The mobility model at that posture.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MobilityResponse'
              examples:
                right_hand:
                  $ref: '#/components/examples/Mobility'
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '408':
          $ref: '#/components/responses/BodyTimeout'
        '413':
          $ref: '#/components/responses/TooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Invalid'
        '500':
          $ref: '#/components/responses/Internal'
        '503':
          $ref: '#/components/responses/Overloaded'

  /v1/import/bvh:
    post:
      tags: [planning]
      operationId: importBvh
      summary: Keyframes for adult-50th from a BVH motion-capture clip.
      description: |
        The CLI's `viapoint import-bvh` over HTTP (docs/engines.md,
        "Importing a clip"): the clip's bones are mapped onto the built-in
        figure's joints by a bone map (`cmu`, `mixamo` or one of your own),
        and each mapped joint's rotation at each of `times` is split into
        its DOF angles, clamped into their limits (each clamp a
        `clamped_to_limits` warning). With `root`, each keyframe also has
        the figure's `root`, placed and turned as the clip's root bone (its
        position read in metres times `scale`). The keyframes, in glTF axes
        and metres, stand as they are in a plan request of the default
        `convention`.

        The clip travels as text in a JSON body, beside the map (an object)
        and the times: one content type for every route, and every field
        validated with its JSON path. A clip that is not BVH is a 422 at
        `bvh` naming the line. Bodies are limited like every other
        (`--max-body-bytes`); a clip may have at most 100 000 frames, each
        joint at most six channels (each axis's position and rotation
        once), every number within ±1e9, and `times` at most
        `--max-keyframes` entries, each within the ±10 000 s
        (`--max-abs-coordinate`) a plan accepts for keyframe times.
      security:
        - {}
        - bearer: []
      parameters:
        - $ref: '#/components/parameters/RequestId'
      requestBody:
        description: JSON, optionally sent with `Content-Encoding` gzip, br or zstd (the size limit counts the inflated bytes).
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ImportBvhRequest'
            examples:
              custom_map:
                summary: A two-bone clip in centimetres, a map of its own; the elbow bent past straight is clamped
                value:
                  bvh: |
                    HIERARCHY
                    ROOT Hips
                    {
                    	OFFSET 0 0 0
                    	CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
                    	JOINT RightArm
                    	{
                    		OFFSET -20 40 0
                    		CHANNELS 3 Zrotation Xrotation Yrotation
                    		JOINT RightForeArm
                    		{
                    			OFFSET -28 0 0
                    			CHANNELS 3 Zrotation Xrotation Yrotation
                    			End Site
                    			{
                    				OFFSET -25 0 0
                    			}
                    		}
                    	}
                    }
                    MOTION
                    Frames: 2
                    Frame Time: 0.5
                    0 95 0 0 0 0 0 0 0 0 0 0
                    0 95 10 0 0 45 0 0 0 0 0 -30
                  map:
                    root: Hips
                    bones: { r_shoulder: RightArm, r_elbow: RightForeArm }
                    rest_pose: { r_shoulder: [0, 90, 0] }
                  times: [0, 0.25, 0.5]
              with_root:
                summary: The same clip with the root, its hips walking 10 cm forward and turning 45° (centimetres, so scale 0.01)
                value:
                  bvh: |
                    HIERARCHY
                    ROOT Hips
                    {
                    	OFFSET 0 0 0
                    	CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
                    	JOINT RightArm
                    	{
                    		OFFSET -20 40 0
                    		CHANNELS 3 Zrotation Xrotation Yrotation
                    		JOINT RightForeArm
                    		{
                    			OFFSET -28 0 0
                    			CHANNELS 3 Zrotation Xrotation Yrotation
                    			End Site
                    			{
                    				OFFSET -25 0 0
                    			}
                    		}
                    	}
                    }
                    MOTION
                    Frames: 2
                    Frame Time: 0.5
                    0 95 0 0 0 0 0 0 0 0 0 0
                    0 95 10 0 0 45 0 0 0 0 0 -30
                  map:
                    root: Hips
                    bones: { r_shoulder: RightArm, r_elbow: RightForeArm }
                    rest_pose: { r_shoulder: [0, 90, 0] }
                  times: [0, 0.5]
                  root: true
                  scale: 0.01
      responses:
        '200':
          description: One keyframe per time, and the angles clamped.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ImportedClip'
        '400':
          $ref: '#/components/responses/BadRequest'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '408':
          $ref: '#/components/responses/BodyTimeout'
        '413':
          $ref: '#/components/responses/TooLarge'
        '415':
          $ref: '#/components/responses/UnsupportedMediaType'
        '422':
          $ref: '#/components/responses/Invalid'
        '500':
          $ref: '#/components/responses/Internal'
        '503':
          $ref: '#/components/responses/Overloaded'

  /v1/skeletons:
    get:
      tags: [skeletons]
      operationId: listSkeletons
      summary: The built-in skeletons, in the request format.
      security:
        - {}
        - bearer: []
      parameters:
        - $ref: '#/components/parameters/RequestId'
      responses:
        '200':
          description: Every built-in skeleton.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SkeletonList'
        '400':
          $ref: '#/components/responses/BadRequestId'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '500':
          $ref: '#/components/responses/Internal'

  /v1/skeletons/{name}:
    get:
      tags: [skeletons]
      operationId: getSkeleton
      summary: One built-in skeleton, in the request format.
      description: The answer can be edited and sent back as a request's `skeleton`.
      security:
        - {}
        - bearer: []
      parameters:
        - name: name
          in: path
          required: true
          description: The skeleton's name.
          schema:
            type: string
          example: adult-50th
        - $ref: '#/components/parameters/RequestId'
      responses:
        '200':
          description: The skeleton.
          headers:
            x-request-id:
              $ref: '#/components/headers/RequestId'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Skeleton'
        '400':
          $ref: '#/components/responses/BadRequestId'
        '401':
          $ref: '#/components/responses/Unauthorized'
        '404':
          description: No built-in skeleton has that name.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
              example:
                type: https://viapoint.dev/problems/unknown-skeleton
                title: Unknown skeleton
                status: 404
                detail: "there is no built-in skeleton 'giant'; built-in: adult-50th"
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '500':
          $ref: '#/components/responses/Internal'

  /healthz:
    get:
      tags: [operations]
      operationId: health
      summary: "Liveness: the process is up and answering."
      security: []
      responses:
        '200':
          description: Alive.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
              example: { status: ok }
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /readyz:
    get:
      tags: [operations]
      operationId: ready
      summary: "Readiness: takes new work unless shutting down; reports the pool."
      security: []
      responses:
        '200':
          description: Ready.
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Ready'
              example: { status: ready, workers: 2, busy: 1, queue: 64 }
        '405':
          $ref: '#/components/responses/MethodNotAllowed'
        '503':
          description: Shutting down (SIGTERM or Ctrl-C received); in-flight requests still finish.
          headers:
            Retry-After:
              $ref: '#/components/headers/RetryAfter'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
              example:
                type: https://viapoint.dev/problems/shutting-down
                title: Shutting down
                status: 503
                detail: the service is shutting down and takes no new work

  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics (OpenMetrics text).
      description: |
        - `viapoint_http_requests_total{method,route,status}` — requests answered; `route` is the path template (`unmatched` for 404s).
        - `viapoint_http_request_duration_seconds{route}` — histogram, seconds from request head to answer.
        - `viapoint_pool_workers`, `viapoint_pool_queue_capacity` — the pool's size.
        - `viapoint_pool_queue_depth` — admitted jobs (plans, batch items, mobility) waiting for a worker.
        - `viapoint_pool_busy_workers` — workers computing right now.
        - `viapoint_pool_rejected_total` — requests answered 503 because the pool was full.
        - `viapoint_plans_total{outcome}` — plans (batch items count one each) by outcome: `collision_free`, `unresolved`, `invalid`, `failed`.
        - `viapoint_plan_unresolved_total{reason}` — collisions left unresolved, by reason (`deadline`, ...).
        - `viapoint_plan_candidates_evaluated_total` — candidate postures the planner evaluated.
        - `viapoint_grpc_requests_total{method,code}` — gRPC calls answered, whoever answered them (also tonic's refusals of undecodable or oversized messages and unknown methods, health, reflection), by method path (`unknown` for made-up ones) and status code name.
      security: []
      responses:
        '200':
          description: The metrics.
          content:
            application/openmetrics-text:
              schema:
                type: string
              example: |
                # HELP viapoint_pool_busy_workers Workers computing right now.
                # TYPE viapoint_pool_busy_workers gauge
                viapoint_pool_busy_workers 1
                # EOF
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

  /openapi.yaml:
    get:
      tags: [operations]
      operationId: openapi
      summary: This document.
      security: []
      responses:
        '200':
          description: The OpenAPI 3.1 description of the service.
          content:
            application/yaml:
              schema:
                type: string
        '405':
          $ref: '#/components/responses/MethodNotAllowed'

components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
      description: |
        Required on `/v1/*` only when the service runs with `--api-token`
        (`VIAPOINT_API_TOKEN`); off by default.

  parameters:
    RequestId:
      name: x-request-id
      in: header
      required: false
      description: Your id for this request (1–128 visible ASCII characters), logged and echoed; generated when absent. An id outside this schema is refused with 400 `bad-request-id` (the answer carries a generated id).
      schema:
        type: string
        minLength: 1
        maxLength: 128
        pattern: '^[!-~]+$'
      example: tick-1042/npc-7

  headers:
    RequestId:
      description: The request's id (the client's `x-request-id`, or a generated UUID).
      schema:
        type: string
    RetryAfter:
      description: Seconds to wait before retrying (for a full pool, the time the requests waiting ahead should take to be admitted, 1–60 s).
      schema:
        type: integer
        minimum: 1

  responses:
    BadRequest:
      description: The body is not JSON (or could not be read), or `x-request-id` is outside its schema (`bad-request-id`).
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/malformed-json
            title: Malformed JSON
            status: 400
            detail: 'the body is not valid JSON: EOF while parsing a list at line 1 column 15'
    BadRequestId:
      description: '`x-request-id` is outside its schema (empty, over 128 characters, or not visible ASCII).'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/bad-request-id
            title: Bad request id
            status: 400
            detail: x-request-id must be 1 to 128 visible ASCII characters; got 129 bytes
    Unauthorized:
      description: Authentication is on and the bearer token is missing or wrong.
      headers:
        WWW-Authenticate:
          description: '`Bearer`.'
          schema:
            type: string
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/unauthorized
            title: Unauthorized
            status: 401
            detail: 'this endpoint needs an `Authorization: Bearer <token>` header with the service''s API token'
    MethodNotAllowed:
      description: The path exists but not with this method; `Allow` lists the methods that do.
      headers:
        Allow:
          description: The methods of this path.
          schema:
            type: string
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/method-not-allowed
            title: Method not allowed
            status: 405
            detail: DELETE is not allowed here; the Allow header lists the methods that are
    BodyTimeout:
      description: The body did not arrive within `--body-timeout-ms`.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/body-timeout
            title: Request timeout
            status: 408
            detail: the request body did not arrive in time; send it in one go
    TooLarge:
      description: >-
        The body is over `--max-body-bytes` (8 MiB by default); a body sent
        with a `Content-Encoding` counts its inflated bytes, and reading
        stops at the limit.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          examples:
            plain:
              value:
                type: https://viapoint.dev/problems/body-too-large
                title: Body too large
                status: 413
                detail: the request body is over the limit of 8388608 bytes; split the work (e.g. fewer scenes per batch)
            inflated:
              value:
                type: https://viapoint.dev/problems/body-too-large
                title: Body too large
                status: 413
                detail: the request body, inflated from gzip, is over the limit of 8388608 bytes (the limit counts the inflated bytes; reading stopped there); split the work (e.g. fewer scenes per batch)
    UnsupportedMediaType:
      description: >-
        The body is not declared as JSON (`Content-Type` must be
        `application/json` or `application/*+json`; type `unsupported-media-type`),
        or its `Content-Encoding` is not one coding of gzip, br and zstd
        (type `unsupported-encoding`; the `Accept-Encoding` header then
        names the three).
      headers:
        Accept-Encoding:
          description: With `unsupported-encoding`, the codings of request bodies the service inflates.
          schema:
            type: string
            example: gzip, br, zstd
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          examples:
            media-type:
              value:
                type: https://viapoint.dev/problems/unsupported-media-type
                title: Unsupported media type
                status: 415
                detail: 'the body must be JSON, sent with `Content-Type: application/json` (`POST /v1/plan` also takes a glTF scene as `model/gltf-binary`); got `text/plain`'
            encoding:
              value:
                type: https://viapoint.dev/problems/unsupported-encoding
                title: Unsupported content encoding
                status: 415
                detail: the body's Content-Encoding `deflate` is not one the service inflates; send it as gzip, br, zstd, one coding only, or uncompressed without a Content-Encoding
    Invalid:
      description: |
        Valid JSON that breaks the contract: NaN or infinite numbers,
        unknown fields, joints, arms or skeletons, wrong DOF counts,
        unsorted times, angles outside the limits in an input keyframe, bad
        shapes, cyclic skeletons, sizes over the limits, a duplicate key in
        any object, `null` where the schema has none, an answer over the
        frames or bytes limit (`answer-too-large`). `errors` names every
        bad field by its JSON path (at most 50).
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          examples:
            wrong_dof_count:
              summary: Two DOFs, one angle
              value:
                type: https://viapoint.dev/problems/invalid-request
                title: Invalid request
                status: 422
                detail: 'keyframes[0].pose.r_elbow: joint ''r_elbow'' has 2 DOFs (flexion, pronation), so it needs 2 angles; got 1'
                errors:
                  - path: keyframes[0].pose.r_elbow
                    reason: joint 'r_elbow' has 2 DOFs (flexion, pronation), so it needs 2 angles; got 1
            unknown_joint_and_unsorted_times:
              summary: Several fields at once
              value:
                type: https://viapoint.dev/problems/invalid-request
                title: Invalid request
                status: 422
                detail: 2 fields break the contract; see errors
                errors:
                  - path: keyframes[0].pose.r_knuckle
                    reason: unknown joint 'r_knuckle' in skeleton 'adult-50th'
                  - path: keyframes[1].time
                    reason: 'times must strictly increase: 0.5 follows 1'
    Internal:
      description: A bug (e.g. a panic while planning). Nothing internal is sent; the detail is logged with the request id. Other requests are unaffected.
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/internal
            title: Internal error
            status: 500
            detail: the request could not be completed; it has been logged and did not affect other requests
    Overloaded:
      description: Every worker is busy and the admission queue and waiting room are full, or no place came within the longest wait (`overloaded`; `Retry-After` is the line's estimated time, 1–60 s), or the service is shutting down and this request could not be started or finished within its shutdown grace period (`shutting-down`). Retry after `Retry-After` seconds (on another instance when shutting down).
      headers:
        Retry-After:
          $ref: '#/components/headers/RetryAfter'
      content:
        application/problem+json:
          schema:
            $ref: '#/components/schemas/Problem'
          example:
            type: https://viapoint.dev/problems/overloaded
            title: Overloaded
            status: 503
            detail: every worker is busy and the queue and waiting room are full, or no place came within the longest wait; retry after 1 s

  examples:
    Plan:
      summary: One correction, two of its candidates shown
      value:
        status: collision_free
        keyframes:
          - time: 0.0
            pose: { r_shoulder: [0.0, 10.0, 0.0], r_elbow: [20.0, 0.0] }
            inserted: false
          - time: 0.5263157894736842
            pose:
              thorax: [0.0, 0.0, 0.0]
              neck: [0.0, 0.0, 0.0]
              r_shoulder: [-24.353691281222567, 10.448658975047277, -6.991326916031511]
              r_elbow: [119.2526972489686, 0.0]
              r_wrist: [0.0, 0.0]
              l_shoulder: [0.0, 0.0, 0.0]
              l_elbow: [0.0, 0.0]
              l_wrist: [0.0, 0.0]
            inserted: true
            correction: 0
          - time: 1.0
            pose: { r_shoulder: [80.0, 10.0, 0.0], r_elbow: [30.0, 0.0] }
            inserted: false
        corrections:
          - time: 0.5263157894736842
            arm: right
            limb: r_forearm
            obstacle: Ball
            task: hand
            interval: [0.47368421052631576, 0.5789473684210527]
            selected: 1
            divergence_deg: 39.423290883741636
            candidates_evaluated: 2
            candidates:
              - pose: { r_shoulder: [12.83994031598304, 11.725313833654909, -1.0051620852003575], r_elbow: [68.26007945137513, 0.0], r_wrist: [0.0, 0.0] }
                status: collides
                reason: r_forearm within 0.0009 m of Ball (clearance 0.005 m)
                divergence_deg: null
                ellipsoid: null
                eigenvalues: null
                distance: -0.05152371229816391
              - pose: { r_shoulder: [-24.353691281222567, 10.448658975047277, -6.991326916031511], r_elbow: [119.2526972489686, 0.0], r_wrist: [0.0, 0.0] }
                status: valid
                divergence_deg: 39.423290883741636
                ellipsoid: axis
                eigenvalues: [0.3777878940352615, 2.935983514362228, 3.4273615484188684]
                distance: 0.07928018711932482
        unresolved: []
        warnings:
          - kind: limit_overshoot
            message: "the interpolated motion leaves the limits [-60, 180]° of r_shoulder.flexion between the keyframes at 0.5263157894736842 s and 1 s, reaching -62.520°"
            joint: r_shoulder
            dof: flexion
            interval: [0.5263157894736842, 1.0]
            angle: -62.52
        stats:
          elapsed_ms: 155.6
          candidates_evaluated: 36
          collision_queries: 272
          iterations: 1
    Mobility:
      summary: The right hand at shoulder [40, 20, 10]°, elbow [70, 0]°
      value:
        dofs: [r_shoulder.flexion, r_shoulder.abduction, r_shoulder.rotation, r_elbow.flexion]
        inertia:
          - [0.4183526210264964, 0.031953990830284454, -0.04486579865653975, 0.10796800403506586]
          - [0.031953990830284454, 0.382523025067623, -0.12631043448790966, -0.020259467557274678]
          - [-0.04486579865653975, -0.12631043448790966, 0.06998717403580594, 0.0]
          - [0.10796800403506586, -0.020259467557274678, 0.0, 0.07925867812499994]
        jacobian:
          - [0.0, -0.5221593519365352, 0.4130633866900779, 0.17917154534967855]
          - [0.6723699197465592, 0.08240154481737154, -0.16499078996031422, 0.4167554871565132]
          - [0.11744527253693637, -0.06914310586469456, 0.03726347466023814, -0.14084538069083144]
        mobility:
          - [3.3424569389789585, -0.23188204140482382, -0.08553726396178629]
          - [-0.23188204140482382, 2.6607951950746576, -0.8237129559129509]
          - [-0.08553726396178629, -0.8237129559129509, 0.7283985485008628]
        eigenvalues: [0.41609819723825797, 2.8881909368973564, 3.4273615484188644]
        eigenvectors:
          - [0.05499774961711925, 0.3489778097368709, 0.9355157592730916]
          - [0.3749392003546587, 0.8611503537392063, -0.34327928031305494]
          - [0.9254165783983243, -0.3696411186084367, 0.08348412938661998]
        ellipsoid: axis
        preferred_axis: [0.05499774961711925, 0.3489778097368709, 0.9355157592730916]
        positions:
          shoulder: [-0.2, 1.4249999999999998, 0.0]
          elbow: [-0.32483735231386907, 1.1622560967065716, 0.22046831234759456]
          point: [-0.30756757725683725, 1.3075547274630634, 0.6723699197465592]

  schemas:
    # ----------------------------------------------------------------- basics
    Vec3:
      description: A point or vector, metres (centimetres under the `unreal` convention) unless said otherwise.
      type: array
      items: { type: number }
      minItems: 3
      maxItems: 3
    Quaternion:
      description: A rotation as a unit quaternion `[x, y, z, w]`, dimensionless, in the request's convention; normalised on input when its norm is within 1% of 1, otherwise rejected.
      type: array
      items: { type: number }
      minItems: 4
      maxItems: 4
    Interval:
      description: '`[t_start, t_end]`, seconds.'
      type: array
      items: { type: number }
      minItems: 2
      maxItems: 2
    Matrix:
      description: A matrix as an array of rows, in SI units with joint angles in radians; each use names its unit.
      type: array
      items:
        type: array
        items: { type: number }
    Pose:
      description: |
        Joint angles in **degrees**: one array per joint, one angle per DOF
        in the joint's declared order (`r_shoulder: [flexion, abduction,
        rotation]`). In a request, a joint missing from a pose is at rest
        (all angles 0); every angle must be within the DOF's limits.
      type: object
      additionalProperties:
        type: array
        items: { type: number }
      example: { r_shoulder: [40, 20, 10], r_elbow: [70, 0] }

    # --------------------------------------------------------------- requests
    PlanRequest:
      description: A keyframe animation and an obstacle scene. Unknown fields are rejected.
      type: object
      additionalProperties: false
      required: [keyframes]
      properties:
        convention:
          description: |
            The axes and length unit of every world-space number of the
            request and its answer (obstacles, roots, `clearance`,
            `proximity`, distances, rotations): `gltf` — right-handed, +Y
            up, the figure faces +Z, metres; `unity` — left-handed, +Y up,
            the figure faces +Z (its left is −X), metres; `unreal` —
            left-handed, +Z up, the figure faces +X (its left is −Y),
            centimetres. Joint angles and an inline skeleton are not
            converted (a skeleton is always glTF axes and metres).
            When absent, `gltf`.
          enum: [gltf, unity, unreal]
          x-when-absent: gltf
        skeleton:
          description: A built-in skeleton's name (see `GET /v1/skeletons`) or a full skeleton; `adult-50th` when absent.
          oneOf:
            - type: string
              example: adult-50th
            - $ref: '#/components/schemas/Skeleton'
        keyframes:
          description: At least two keyframes (at most `--max-keyframes`, 256 by default), times strictly increasing.
          type: array
          minItems: 2
          items:
            $ref: '#/components/schemas/Keyframe'
        obstacles:
          description: The scene (at most `--max-obstacles`, 64 by default); none when absent.
          type: array
          items:
            $ref: '#/components/schemas/Obstacle'
        options:
          $ref: '#/components/schemas/Options'
    Keyframe:
      type: object
      additionalProperties: false
      required: [time, pose]
      properties:
        time:
          description: Seconds.
          type: number
        pose:
          $ref: '#/components/schemas/Pose'
        root:
          $ref: '#/components/schemas/Root'
    Root:
      description: |
        The figure's root transform: where its own frame (the root joint's
        parent frame) stands in the world and how it is turned, in the
        request's convention. In a request, every keyframe has one or none
        has (the figure then stands at the world origin); between keyframes
        the position moves linearly and the rotation by slerp. In an answer
        both fields are always present.
      type: object
      additionalProperties: false
      required: [position]
      properties:
        position:
          description: World position, metres (centimetres under `unreal`).
          $ref: '#/components/schemas/Vec3'
        rotation:
          description: Orientation, a unit quaternion; identity when absent.
          $ref: '#/components/schemas/Quaternion'
    Rotations:
      description: Local rotation of each joint relative to its parent (the product of its DOF rotations), a unit quaternion `[x, y, z, w]` per joint, in the request's convention.
      type: object
      additionalProperties:
        $ref: '#/components/schemas/Quaternion'
    Obstacle:
      type: object
      additionalProperties: false
      required: [id, shape, position]
      properties:
        id:
          description: Unique id, echoed in corrections and unresolved collisions.
          type: string
        shape:
          $ref: '#/components/schemas/Shape'
        position:
          description: The shape's local origin in the world frame, metres (centimetres under `unreal`).
          $ref: '#/components/schemas/Vec3'
        rotation:
          description: Orientation of the local frame, a unit quaternion; identity when absent.
          $ref: '#/components/schemas/Quaternion'
    Shape:
      description: Obstacle geometry in its local frame, in the request's convention; every size in metres (centimetres under `unreal`). A cylinder's or capsule's axis is the local up axis (Y; Z under `unreal`). Collision geometry is parry3d's.
      oneOf:
        - title: cylinder
          description: Solid cylinder along local up (Y; Z under `unreal`), total height 2·half_height.
          type: object
          additionalProperties: false
          required: [type, radius, half_height]
          properties:
            type: { const: cylinder }
            radius: { type: number, exclusiveMinimum: 0, description: Metres. }
            half_height: { type: number, exclusiveMinimum: 0, description: Metres. }
        - title: sphere
          type: object
          additionalProperties: false
          required: [type, radius]
          properties:
            type: { const: sphere }
            radius: { type: number, exclusiveMinimum: 0, description: Metres. }
        - title: box
          type: object
          additionalProperties: false
          required: [type, half_extents]
          properties:
            type: { const: box }
            half_extents:
              description: Half extents along local X, Y, Z, metres.
              $ref: '#/components/schemas/Vec3'
        - title: capsule
          description: Capsule along local up (Y; Z under `unreal`); `half_height` is that of the inner segment (as in parry).
          type: object
          additionalProperties: false
          required: [type, radius, half_height]
          properties:
            type: { const: capsule }
            radius: { type: number, exclusiveMinimum: 0, description: Metres. }
            half_height: { type: number, minimum: 0, description: Metres. }
        - title: convex
          description: The convex hull of the points (at most `--max-mesh-vertices`).
          type: object
          additionalProperties: false
          required: [type, points]
          properties:
            type: { const: convex }
            points:
              type: array
              items: { $ref: '#/components/schemas/Vec3' }
        - title: mesh
          description: |
            Triangle mesh (at most `--max-mesh-vertices` vertices and
            `--max-mesh-triangles` triangles); a limb wholly inside a closed
            mesh counts as colliding.
          type: object
          additionalProperties: false
          required: [type, vertices, indices]
          properties:
            type: { const: mesh }
            vertices:
              type: array
              items: { $ref: '#/components/schemas/Vec3' }
            indices:
              description: Triangles as `[i, j, k]` vertex indices.
              type: array
              items:
                type: array
                items: { type: integer, minimum: 0 }
                minItems: 3
                maxItems: 3
      discriminator:
        propertyName: type
    Options:
      description: Planner options; every field optional. Unknown fields are rejected.
      type: object
      additionalProperties: false
      properties:
        frames:
          description: Number of samples over the animation, first and last keyframe included (2 to `--max-frames`, 2000 by default). When absent, `20`.
          type: integer
          minimum: 2
          x-when-absent: 20
        clearance:
          description: Metres a limb must stay away from an obstacle (0 to 1; centimetres, 0 to 100, under `unreal`). 0.005 m when absent, in the request's unit (0.5 cm under `unreal`); no schema `default`, since a client sending the metre value under `unreal` would ask for 0.005 cm.
          type: number
          minimum: 0
        proximity:
          description: Metres (centimetres under `unreal`); a candidate's task extremity must pass within this distance of the obstacle (above `clearance`, at most 2 m). 0.1 m when absent (10 cm under `unreal`; no schema `default`, as for `clearance`).
          type: number
        divergence_limit_deg:
          description: Degrees (0 to 90); the search stops at the first valid candidate at or under it whose path clears, and takes it. The looser the limit, the sooner it stops (the plan's speed knob; a limit the arm cannot meet searches in full). Absent = the most stable candidate, as in the paper.
          type: number
          minimum: 0
          maximum: 90
        max_keyframes_inserted:
          description: Number of via points inserted at most (up to `--max-inserted`, 32 by default). When absent, `8`.
          type: integer
          minimum: 0
          x-when-absent: 8
        self_collision:
          description: Check the arm against the rest of the body. When absent, `true`.
          type: boolean
          x-when-absent: true
        caution:
          description: Dimensionless weight, 0 to 1. 1 = the paper's cautious stability criterion; lower values, down to 0, blend in the shortest inertia-weighted path. When absent, `1`.
          type: number
          minimum: 0
          maximum: 1
          x-when-absent: 1
        deadline_ms:
          description: Milliseconds of compute for this plan, capped by the server's `--deadline-ms`; past it the plan answers `unresolved` with reason `deadline`.
          type: integer
          minimum: 1
        include_frames:
          description: Include the sampled frames of the final animation. When absent, `false`.
          type: boolean
          x-when-absent: false
        include_candidates:
          description: Include every candidate weighed in each correction. When absent, `true`.
          type: boolean
          x-when-absent: true
        output_rate_hz:
          description: |
            Frames per second (above 0, at most 1000, and at least one frame
            interval over the animation: rate × span ≥ 1) at which the answer's
            `frames` bake the final motion, each with every joint's local
            rotation, checked to keep `clearance` when played back with
            linear interpolation of the angles or slerp of the rotations
            (extra frames are inserted where needed; docs/contract.md §8).
            At most `--max-output-frames` frames (20000 by default),
            separate from `frames`. Every via posture is then on this frame
            grid, so playback at the rate passes through it exactly: TCol is
            moved to the nearest frame strictly between the first and last
            keyframes, by half a frame at most (a correction's `time` minus
            the centre of its `interval`). Absent — no baking.
          type: number
          exclusiveMinimum: 0
          maximum: 1000
        clamp_to_limits:
          description: Clamp input angles beyond a DOF's limits to the limit, each with a `clamped_to_limits` warning, instead of rejecting the request (422). When absent, `false`.
          type: boolean
          x-when-absent: false
        include_positions:
          description: >-
            Add `positions` to every keyframe and frame of the answer: each
            joint's origin and each arm's hand and elbow points, in world
            coordinates of the request's convention and unit, the root
            placement applied (docs/engines.md "World positions").
            When absent, `false`.
          type: boolean
          x-when-absent: false
    BatchRequest:
      type: object
      additionalProperties: false
      required: [requests]
      properties:
        requests:
          description: |
            Plan requests (1 to `--max-batch`, 256 by default). Each is
            validated on its own: an invalid one yields an `error` result
            and does not fail the batch. Only the rules of the whole body
            fail it with 422: no `null` outside a joint's `parent`, no
            duplicate key, array sizes within the limits, the frames of
            the answer within `--max-answer-frames`.
          type: array
          minItems: 1
          items:
            description: A plan request (see `PlanRequest`). Read on its own, so an item that is not a valid `PlanRequest` — not even an object — is answered with its own `error` result, not a 422 of the batch.
            not:
              type: 'null'
    MobilityRequest:
      type: object
      additionalProperties: false
      required: [arm, point]
      properties:
        skeleton:
          description: A built-in skeleton's name or a full skeleton; `adult-50th` when absent.
          oneOf:
            - type: string
            - $ref: '#/components/schemas/Skeleton'
        pose:
          $ref: '#/components/schemas/Pose'
        arm:
          description: The arm's name in the skeleton (`right`, `left` for `adult-50th`).
          type: string
        point:
          description: The task point whose mobility is asked.
          enum: [hand, elbow]
        convention:
          description: >-
            The axes and unit of the answer's world-space numbers (the
            Jacobian, the mobility matrix, the eigenvectors and axes, the
            positions; and the inertia's length unit); `gltf` when absent.
            Joint angles are not converted.
          enum: [gltf, unity, unreal]

    ImportBvhRequest:
      description: A BVH clip, the bone map onto `adult-50th` and the times to take keyframes at. Unknown fields are rejected.
      type: object
      additionalProperties: false
      required: [bvh, map, times]
      properties:
        bvh:
          description: The BVH file's text (HIERARCHY and MOTION; at most 100 000 frames).
          type: string
          minLength: 1
        map:
          description: A built-in bone map's name (`cmu` or `mixamo`, both with the T-pose offset) or a map of your own.
          oneOf:
            - enum: [cmu, mixamo]
            - $ref: '#/components/schemas/BoneMap'
        times:
          description: Seconds from the clip's first frame, strictly increasing, within the clip (1 to `--max-keyframes`, 256 by default); one keyframe each.
          type: array
          minItems: 1
          items: { type: number }
        root:
          description: Also give each keyframe its `root`, the figure placed and turned as the clip's root bone (glTF axes, metres). When absent, `false`.
          type: boolean
          x-when-absent: false
        scale:
          description: The clip's length unit in metres, for the root's position (1 for metres, 0.01 for centimetres as Mixamo writes, 0.056444 for CMU's); only with `root` (a 422 without it), 1 when absent. No schema `default`, which a client would send without `root` too.
          type: number
          exclusiveMinimum: 0
          maximum: 100
    BoneMap:
      description: How a clip's bones drive the figure's joints (docs/engines.md, "Importing a clip").
      type: object
      additionalProperties: false
      required: [bones]
      properties:
        root:
          description: The clip's root bone (a namespace prefix such as `mixamorig:` is ignored); its motion becomes the keyframes' `root`, or is dropped. When absent, `Hips`.
          type: string
          x-when-absent: Hips
        bones:
          description: A viapoint joint (with DOFs) → the clip's bone that drives it.
          type: object
          additionalProperties: { type: string }
        rest_pose:
          description: The figure's angles, degrees, per joint (one per DOF), that match the clip's rest (every channel 0); joints left out are at 0.
          type: object
          additionalProperties:
            type: array
            items: { type: number }
        source_rotation:
          description: The rotation from the clip's frame to viapoint's (+Y up, facing +Z), a unit quaternion; identity when absent.
          $ref: '#/components/schemas/Quaternion'

    # --------------------------------------------------------------- skeleton
    Skeleton:
      description: |
        A tree of rotational joints (0–3 DOFs each) carrying rigid limbs,
        and the arms the planner corrects. A joint's local rotation is the
        product of its DOF rotations in declared order; its world transform
        is parent · Translate(offset) · R. All angles 0 is the rest pose.
        Custom skeletons are validated (unique names, one root, no cycles,
        arms made of real joints and limbs, sizes within the limits).
      type: object
      additionalProperties: false
      required: [name, joints, limbs]
      properties:
        name: { type: string }
        note: { type: string, description: 'Free text, e.g. the sources of the numbers.' }
        joints:
          type: array
          items: { $ref: '#/components/schemas/Joint' }
        limbs:
          type: array
          items: { $ref: '#/components/schemas/Limb' }
        arms:
          type: array
          items: { $ref: '#/components/schemas/Arm' }
    Joint:
      type: object
      additionalProperties: false
      required: [name, parent, offset]
      properties:
        name: { type: string }
        parent:
          description: The parent joint; `null` for the root.
          type: [string, 'null']
        offset:
          description: Origin in the parent's frame at rest, metres.
          $ref: '#/components/schemas/Vec3'
        dofs:
          type: array
          maxItems: 3
          items: { $ref: '#/components/schemas/Dof' }
        note: { type: string }
    Dof:
      type: object
      additionalProperties: false
      required: [name, axis, min, max]
      properties:
        name: { type: string, description: 'Unique within the joint, e.g. `flexion`.' }
        axis:
          description: Rotation axis in the joint's frame, dimensionless (normalised on input; not zero).
          $ref: '#/components/schemas/Vec3'
        min: { type: number, description: 'Lower limit, degrees.' }
        max: { type: number, description: 'Upper limit, degrees.' }
    Limb:
      type: object
      additionalProperties: false
      required: [name, joint, start, end, radius, mass, com]
      properties:
        name: { type: string }
        joint: { type: string, description: The joint that carries it. }
        start:
          description: Segment start in the carrying joint's frame, metres.
          $ref: '#/components/schemas/Vec3'
        end:
          description: Segment end in the carrying joint's frame, metres.
          $ref: '#/components/schemas/Vec3'
        radius: { type: number, description: 'Collision capsule radius, metres.' }
        mass: { type: number, description: Kilograms. }
        com: { type: number, description: Centre of mass as a fraction of the way from start to end. }
        inertia:
          description: Inertia about the centre of mass; `rod` when absent.
          oneOf:
            - enum: [rod, cylinder, point]
            - description: 3×3 tensor about the centre of mass in the carrying joint's frame, kg·m².
              type: array
              minItems: 3
              maxItems: 3
              items:
                type: array
                items: { type: number }
                minItems: 3
                maxItems: 3
        note: { type: string }
    Arm:
      type: object
      additionalProperties: false
      required: [name, shoulder, elbow, upper, lower]
      properties:
        name: { type: string }
        shoulder: { type: string, description: Shoulder joint. }
        elbow: { type: string, description: Elbow joint; its first DOF is the flexion the mobility model uses. }
        wrist: { type: string, description: Wrist joint (optional; frozen at the pose's angles). }
        upper: { type: string, description: Upper-arm limb. }
        lower: { type: string, description: Forearm limb. }
        hand: { type: string, description: Hand limb (optional; rigidly attached to the forearm). }
    SkeletonList:
      type: object
      additionalProperties: false
      required: [skeletons]
      properties:
        skeletons:
          type: array
          items: { $ref: '#/components/schemas/Skeleton' }

    # -------------------------------------------------------------- responses
    Plan:
      description: The answer of `POST /v1/plan`.
      type: object
      additionalProperties: false
      required: [status, keyframes, corrections, unresolved, warnings, stats]
      properties:
        status:
          description: '`collision_free` only if the final spline is clear in continuous time; otherwise `unresolved` (see `unresolved`).'
          enum: [collision_free, unresolved]
        keyframes:
          description: Input and inserted keyframes in time order; input keyframes echo exactly the joints they gave.
          type: array
          items: { $ref: '#/components/schemas/PlanKeyframe' }
        corrections:
          type: array
          items: { $ref: '#/components/schemas/Correction' }
        unresolved:
          description: Collisions left in the final animation.
          type: array
          items: { $ref: '#/components/schemas/Unresolved' }
        warnings:
          description: Things an animator must know, e.g. the spline overshooting a DOF limit between keyframes.
          type: array
          items: { $ref: '#/components/schemas/Warning' }
        frames:
          description: The final motion baked at `output_rate_hz` (with rotations, and any extra frames); without it, the detection samples when `include_frames` is set; absent otherwise.
          type: array
          items: { $ref: '#/components/schemas/Frame' }
        stats:
          $ref: '#/components/schemas/Stats'
    PlanKeyframe:
      type: object
      additionalProperties: false
      required: [time, pose, inserted]
      properties:
        time: { type: number, description: Seconds. }
        pose: { $ref: '#/components/schemas/Pose' }
        inserted: { type: boolean, description: Whether the planner inserted it (a via point). }
        correction: { type: integer, minimum: 0, description: 'Index into `corrections` of the correction that made it (inserted keyframes only).' }
        root:
          description: The figure's root transform when the request placed it — as given for an input keyframe, interpolated for an inserted one.
          $ref: '#/components/schemas/Root'
        rotations:
          description: Local rotation of each joint of `pose` (with `output_rate_hz`).
          $ref: '#/components/schemas/Rotations'
        positions:
          description: World positions of the posed figure (with `include_positions`).
          $ref: '#/components/schemas/WorldPositions'
    WorldPositions:
      description: >-
        World positions of one posed figure (`options.include_positions`):
        the pose as the answer writes it (joints it does not name at rest),
        the root placement at its time applied, in the request's convention
        and unit.
      type: object
      additionalProperties: false
      required: [joints, arms]
      properties:
        joints:
          description: Every joint's origin by name, metres (centimetres under `unreal`).
          type: object
          additionalProperties:
            $ref: '#/components/schemas/Vec3'
        arms:
          description: Each arm's task points by arm name.
          type: object
          additionalProperties:
            $ref: '#/components/schemas/ArmPoints'
    ArmPoints:
      description: An arm's task points in the world, metres (centimetres under `unreal`).
      type: object
      additionalProperties: false
      required: [hand, elbow]
      properties:
        hand:
          description: The distal end of the hand limb (of the forearm for an arm without a hand), metres (centimetres under `unreal`).
          $ref: '#/components/schemas/Vec3'
        elbow:
          description: The elbow joint's origin, metres (centimetres under `unreal`).
          $ref: '#/components/schemas/Vec3'
    Correction:
      description: One correction — the dominant collision and the candidates weighed for it.
      type: object
      additionalProperties: false
      required: [time, arm, limb, obstacle, task, interval, selected, divergence_deg, candidates, candidates_evaluated]
      properties:
        time: { type: number, description: 'TCol, seconds: the centre of the collision interval, where the via point goes; with `output_rate_hz`, moved to the nearest frame of that rate (by half a frame at most).' }
        arm: { type: string }
        limb: { type: string, description: The task limb (the intersected limb whose extremity is nearest the obstacle). }
        obstacle: { type: string, description: "The obstacle's id, or the body limb's name for a self-collision." }
        task: { enum: [hand, elbow], description: The extremity kept clear. }
        interval: { $ref: '#/components/schemas/Interval' }
        selected: { type: integer, minimum: 0, description: 'Index into `candidates` of the chosen posture.' }
        divergence_deg: { type: number, minimum: 0, maximum: 90, description: 'Divergence of the chosen posture, degrees.' }
        candidates_evaluated:
          type: integer
          minimum: 0
          description: "Number of candidate postures generated and checked for this correction, also with `include_candidates: false` (with `divergence_limit_deg`, up to the first acceptable one)."
        candidates:
          description: "Every candidate weighed (empty with `include_candidates: false`)."
          type: array
          items: { $ref: '#/components/schemas/Candidate' }
    Candidate:
      type: object
      additionalProperties: false
      required: [pose, status, divergence_deg, ellipsoid, eigenvalues, distance]
      properties:
        pose:
          description: The arm's joints at this candidate, degrees.
          $ref: '#/components/schemas/Pose'
        status:
          enum: [valid, collides, joint_limit, too_far, path_collides]
          description: "`valid`: within limits, clear, within proximity, and — for it and every candidate more stable than the chosen one — its insertion keeps the path clear; `path_collides`: valid by itself, but inserted it leaves the arm touching the obstacle between its neighbouring keyframes, makes a new collision, or swings the interpolated arm further outside a DOF's limits than before (the reason gives limb, distance and time, or the DOF and how far)."
        reason: { type: string, description: "Why it was discarded, for a person; lengths in the request's unit (metres, centimetres under `unreal`), each a number followed by `m` or `cm`." }
        divergence_deg:
          description: Angle between the preferred axis (or plane) of the mobility ellipsoid and the direction to the obstacle, degrees (0–90); `null` unless the posture is valid by itself (`valid` or `path_collides`).
          type: [number, 'null']
        ellipsoid:
          description: Shape of the mobility ellipsoid; `null` unless the posture is valid by itself (`valid` or `path_collides`).
          enum: [axis, plane, sphere, null]
        eigenvalues:
          description: Eigenvalues of W, ascending, 1/kg; `null` unless the posture is valid by itself (`valid` or `path_collides`).
          oneOf:
            - type: 'null'
            - type: array
              items: { type: number }
              minItems: 3
              maxItems: 3
        distance: { type: number, description: 'Signed distance of the task limb to the obstacle, metres (centimetres under `unreal`; negative = penetration).' }
    Unresolved:
      type: object
      additionalProperties: false
      required: [arm, limb, obstacle, interval, reason]
      properties:
        arm: { type: string }
        limb: { type: string }
        obstacle: { type: string, description: Obstacle id or body limb. }
        interval: { $ref: '#/components/schemas/Interval' }
        reason:
          description: |
            `no_valid_candidate`: every candidate collided, broke a limit or
            was too far; `keyframe_collides`: an input keyframe itself
            collides (input keyframes are never altered); `not_correctable`:
            the correction would have to alter an input keyframe;
            `limit_reached`: `max_keyframes_inserted` was reached;
            `deadline`: the compute deadline passed.
          enum: [no_valid_candidate, keyframe_collides, not_correctable, limit_reached, deadline]
    Warning:
      description: Something an animator or integrator must know; `message` says it for a person, the other fields per `kind`.
      oneOf:
        - title: limit_overshoot
          description: The interpolated motion leaves a DOF's limits between two keyframes.
          type: object
          additionalProperties: false
          required: [kind, message, joint, dof, interval, angle]
          properties:
            kind: { const: limit_overshoot }
            message: { type: string }
            joint: { type: string }
            dof: { type: string }
            interval: { $ref: '#/components/schemas/Interval' }
            angle: { type: number, description: 'Worst angle reached, degrees.' }
        - title: clamped_to_limits
          description: An input angle beyond its DOF's limits was clamped (`clamp_to_limits`), or, in a BVH import, an angle of the clip.
          type: object
          additionalProperties: false
          required: [kind, message, keyframe, joint, dof, angle, limit]
          properties:
            kind: { const: clamped_to_limits }
            message: { type: string }
            keyframe: { type: integer, minimum: 0, description: 'Index of the input keyframe (of the time, in a BVH import).' }
            joint: { type: string }
            dof: { type: string }
            angle: { type: number, description: 'The angle given, degrees.' }
            limit: { type: number, description: 'The limit used instead, degrees.' }
        - title: units_suspect
          description: No obstacle is within the arms' reach but one would be in the other unit, or (under `unreal`) every obstacle is under 5 cm across.
          type: object
          additionalProperties: false
          required: [kind, message, obstacle, factor]
          properties:
            kind: { const: units_suspect }
            message: { type: string }
            obstacle: { type: string }
            factor: { type: number, description: 'Dimensionless ratio: what one of the request''s length units would have to be, in the convention''s unit (0.01 under a metres convention, 100 under `unreal`).' }
        - title: playback_clearance
          description: Baked frames played back with `interpolation` are not certified to keep `clearance` between two frames, even with extra frames (or, without `limb`, the deadline stopped the check).
          type: object
          additionalProperties: false
          required: [kind, message, interpolation, interval]
          properties:
            kind: { const: playback_clearance }
            message: { type: string }
            interpolation: { enum: [linear, slerp] }
            interval: { $ref: '#/components/schemas/Interval' }
            limb: { type: string }
            obstacle: { type: string, description: Obstacle id or body limb. }
            distance: { type: number, description: 'Smallest signed distance found, metres (centimetres under `unreal`).' }
      discriminator:
        propertyName: kind
    Frame:
      type: object
      additionalProperties: false
      required: [time, pose]
      properties:
        time: { type: number, description: Seconds. }
        pose: { $ref: '#/components/schemas/Pose' }
        rotations:
          description: Local rotation of every joint with DOFs (baked frames).
          $ref: '#/components/schemas/Rotations'
        root:
          description: The figure's root transform, when the request placed it.
          $ref: '#/components/schemas/Root'
        extra:
          description: Off the rate's grid, inserted so that playback between its neighbours keeps the clearance; absent for grid frames (so never false).
          type: boolean
        positions:
          description: World positions of the posed figure (with `include_positions`).
          $ref: '#/components/schemas/WorldPositions'
    Stats:
      type: object
      additionalProperties: false
      required: [elapsed_ms, candidates_evaluated, collision_queries, iterations]
      properties:
        elapsed_ms:
          description: |
            Wall-clock milliseconds the plan took on its worker. The one
            non-deterministic number of a response: set it to 0 before
            comparing two answers.
          type: number
          minimum: 0
        candidates_evaluated: { type: integer, minimum: 0, description: Number of candidate postures built and checked. }
        collision_queries: { type: integer, minimum: 0, description: Number of exact distance queries. }
        iterations: { type: integer, minimum: 0, description: Number of correction loop iterations. }
    BatchResponse:
      type: object
      additionalProperties: false
      required: [results]
      properties:
        results:
          description: One per request, in request order.
          type: array
          items:
            oneOf:
              - type: object
                additionalProperties: false
                required: [plan]
                properties:
                  plan: { $ref: '#/components/schemas/Plan' }
              - type: object
                additionalProperties: false
                required: [error]
                properties:
                  error: { $ref: '#/components/schemas/Problem' }
    MobilityResponse:
      description: >-
        The mobility model at one posture (SI units, joint angles in
        radians), its world-space numbers in the request's convention:
        world axes as the convention's, lengths in its unit (L: metres, or
        centimetres under `unreal`). W = J I⁺ Jᵀ holds in every convention.
      type: object
      additionalProperties: false
      required: [dofs, inertia, jacobian, mobility, eigenvalues, eigenvectors, ellipsoid, preferred_axis, positions]
      properties:
        dofs:
          description: '`joint.dof` names in matrix order (n of them: the shoulder''s DOFs plus the elbow''s flexion).'
          type: array
          items: { type: string }
        inertia:
          description: I(q), n×n, kg·m² per rad² (kg·cm² under `unreal`).
          $ref: '#/components/schemas/Matrix'
        jacobian:
          description: J, 3×n, metres per radian (centimetres under `unreal`), world axes.
          $ref: '#/components/schemas/Matrix'
        mobility:
          description: W = J I⁺ Jᵀ, 3×3, 1/kg, world axes.
          $ref: '#/components/schemas/Matrix'
        eigenvalues:
          description: Of W, ascending, 1/kg.
          type: array
          items: { type: number }
          minItems: 3
          maxItems: 3
        eigenvectors:
          description: Unit vectors; `eigenvectors[i]` belongs to `eigenvalues[i]`; the sign makes the largest-magnitude component positive.
          type: array
          items: { $ref: '#/components/schemas/Vec3' }
          minItems: 3
          maxItems: 3
        ellipsoid:
          description: '`axis` (a preferred axis v₁), `plane` (a preferred plane of v₁, v₂) or `sphere`.'
          enum: [axis, plane, sphere]
        preferred_axis:
          description: v₁, the least mobile (most stable) direction, unit vector.
          $ref: '#/components/schemas/Vec3'
        plane_normal:
          description: v₃, unit vector, only for a plane.
          $ref: '#/components/schemas/Vec3'
        positions:
          type: object
          additionalProperties: false
          required: [shoulder, elbow, point]
          properties:
            shoulder: { $ref: '#/components/schemas/Vec3', description: 'Shoulder joint origin, world frame, metres (centimetres under `unreal`).' }
            elbow: { $ref: '#/components/schemas/Vec3', description: 'Elbow joint origin, world frame, metres (centimetres under `unreal`).' }
            point: { $ref: '#/components/schemas/Vec3', description: 'The task point, world frame, metres (centimetres under `unreal`).' }
    ImportedClip:
      type: object
      additionalProperties: false
      required: [keyframes, warnings]
      properties:
        keyframes:
          description: One per time asked, in the request's shape (the mapped joints' angles, degrees; `root` with `root`).
          type: array
          items:
            $ref: '#/components/schemas/Keyframe'
        warnings:
          description: A `clamped_to_limits` warning per angle clamped into its limits (`keyframe` is the index of its time).
          type: array
          items:
            $ref: '#/components/schemas/Warning'
    Health:
      type: object
      additionalProperties: false
      required: [status]
      properties:
        status: { const: ok }
    Ready:
      type: object
      additionalProperties: false
      required: [status, workers, busy, queue]
      properties:
        status: { const: ready }
        workers: { type: integer, minimum: 1, description: Number of workers of the pool. }
        busy: { type: integer, minimum: 0, description: Number of workers computing now. }
        queue: { type: integer, minimum: 0, description: 'Number of requests the admission queue holds beyond the workers (its capacity, `--queue`).' }
    Problem:
      description: RFC 9457 problem details.
      type: object
      additionalProperties: false
      required: [type, title, status, detail]
      properties:
        type: { type: string, format: uri, description: 'Names the problem type, e.g. `https://viapoint.dev/problems/invalid-request`.' }
        title: { type: string, description: Short summary of the type. }
        status: { type: integer, minimum: 400, maximum: 599, description: The HTTP status code. }
        detail: { type: string, description: 'What went wrong and what to do about it, for a person.' }
        errors:
          description: Validation problems only; one entry per bad field found in one pass (at most 50) — the first shape mistake of each top-level field that does not read, and every broken rule of the fields that do (docs/contract.md §6).
          type: array
          items:
            type: object
            additionalProperties: false
            required: [path, reason]
            properties:
              path: { type: string, description: 'JSON path of the field, e.g. `keyframes[2].pose.r_elbow`; `$` for the whole body.' }
              reason: { type: string, description: What is wrong and what would be right. }
