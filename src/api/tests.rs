//! The request contract, end to end through `Engine`: malformed JSON, NaN,
//! contract violations with their paths, unknown names, defaults, the
//! deadline cutoff, clamping, roots, conventions and output rates.

use super::*;

fn problem(body: &str) -> Problem {
    Engine::default().plan_bytes(body.as_bytes()).unwrap_err()
}

const KF: &str = r#""keyframes":[{"time":0,"pose":{"r_elbow":[10,0]}},{"time":1,"pose":{}}]"#;

#[test]
fn malformed_json_is_400() {
    assert_eq!(problem("{\"keyframes\": [").status, 400);
    assert_eq!(problem("not json").status, 400);
}

#[test]
fn nan_and_infinity_are_422_with_a_path() {
    let p = problem(r#"{"keyframes":[{"time":NaN,"pose":{}},{"time":1,"pose":{}}]}"#);
    assert_eq!(p.status, 422, "{p:?}");
    assert!(p.errors[0].path.starts_with("keyframes[0]"), "{p:?}");
    let p = problem(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1e999,0]}},{"time":1,"pose":{}}]}"#);
    assert_eq!(p.status, 422, "{p:?}");
    let p = problem(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[-Infinity,0]}},{"time":1,"pose":{}}]}"#);
    assert_eq!(p.status, 422, "{p:?}");
}

#[test]
fn contract_violations_name_the_field() {
    let cases = [
        (
            r#"{"keyframes":[{"time":0,"pose":{"r_knuckle":[1]}},{"time":1,"pose":{}}]}"#,
            "keyframes[0].pose.r_knuckle",
            "unknown joint",
        ),
        (
            r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1]}},{"time":1,"pose":{}}]}"#,
            "keyframes[0].pose.r_elbow",
            "needs 2 angles",
        ),
        (r#"{"keyframes":[{"time":1,"pose":{}},{"time":0.5,"pose":{}}]}"#, "keyframes[1].time", "strictly increase"),
        (
            r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[170,0]}},{"time":1,"pose":{}}]}"#,
            "keyframes[0].pose.r_elbow[0]",
            "outside the limits",
        ),
        (&format!(r#"{{{KF},"options":{{"caution":2}}}}"#), "options.caution", "0 to 1"),
        (&format!(r#"{{{KF},"optionz":{{}}}}"#), "optionz", "unknown field `optionz`"),
        (&format!(r#"{{{KF},"options":{{"frams":3}}}}"#), "options.frams", "unknown field `frams`"),
        (&format!(r#"{{{KF},"skeleton":"giant"}}"#), "skeleton", "unknown skeleton"),
        (
            &format!(r#"{{{KF},"obstacles":[{{"id":"a","shape":{{"type":"cone","radius":1}},"position":[0,0,0]}}]}}"#),
            "obstacles[0].shape.type",
            "unknown variant",
        ),
    ];
    for (body, path, reason) in cases {
        let p = problem(body);
        assert_eq!(p.status, 422, "{body}: {p:?}");
        assert_eq!(p.errors[0].path, path, "{body}: {p:?}");
        assert!(p.errors[0].reason.contains(reason), "{body}: {p:?}");
    }
}

#[test]
fn unknown_names_suggest_the_closest() {
    let cases = [
        (
            r#"{"keyframes":[{"time":0,"pose":{"r_sholder":[1,2,3]}},{"time":1,"pose":{}}]}"#.to_string(),
            "keyframes[0].pose.r_sholder",
            "unknown joint 'r_sholder' in skeleton 'adult-50th'; did you mean 'r_shoulder'?",
        ),
        (
            format!(r#"{{{KF},"skeleton":"adult-50"}}"#),
            "skeleton",
            "unknown skeleton 'adult-50'; built-in: adult-50th (or send a skeleton object); did you mean \
             'adult-50th'?",
        ),
        (
            format!(r#"{{{KF},"skeleton":"giant"}}"#),
            "skeleton",
            "unknown skeleton 'giant'; built-in: adult-50th (or send a skeleton object)",
        ),
    ];
    for (body, path, reason) in cases {
        let p = problem(&body);
        assert_eq!((p.status, p.errors[0].path.as_str(), p.errors[0].reason.as_str()), (422, path, reason));
    }
    let engine = Engine::default();
    let mobility = |body: &str| engine.mobility_bytes(body.as_bytes()).unwrap_err().errors[0].reason.clone();
    assert_eq!(
        mobility(r#"{"arm":"rigth","point":"hand"}"#),
        "unknown arm 'rigth'; this skeleton has: right, left; did you mean 'right'?"
    );
    assert_eq!(
        mobility(r#"{"arm":"right","point":"hnd"}"#),
        "unknown point 'hnd'; use \"hand\" or \"elbow\"; did you mean 'hand'?"
    );
}

#[test]
fn absent_options_are_the_core_defaults() {
    let engine = Engine::default();
    let o = engine.options(OptionsSpec::default(), Convention::Gltf, Instant::now()).unwrap();
    assert_eq!(format!("{o:?}"), format!("{:?}", Options::default()));
}

#[test]
fn a_cutoff_caps_the_deadline_then_refuses() {
    let cutoff = Arc::new(Cutoff::default());
    let engine = Engine::new(Limits::default(), Some(Duration::from_secs(10))).with_cutoff(cutoff.clone());
    let now = Instant::now();
    let free = engine.options(OptionsSpec::default(), Convention::Gltf, now).unwrap();
    assert_eq!(free.deadline, Some(now + Duration::from_secs(10)));
    cutoff.set(now + Duration::from_secs(3));
    cutoff.set(now + Duration::from_secs(60));
    let capped = engine.clone().options(OptionsSpec::default(), Convention::Gltf, now).unwrap();
    assert_eq!(capped.deadline, Some(now + Duration::from_secs(3)), "the first cutoff holds, for every clone");
    let short = OptionsSpec { deadline_ms: Some(5), ..OptionsSpec::default() };
    assert_eq!(engine.options(short, Convention::Gltf, now).unwrap().deadline, Some(now + Duration::from_millis(5)));
    let late = Engine::default().with_cutoff(Arc::new(Cutoff::default()));
    late.cutoff.set(Instant::now());
    let p = late.plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap_err();
    assert_eq!((p.status, p.title.as_str()), (503, "Shutting down"));
}

#[test]
fn angles_beyond_a_limit_are_clamped_on_request_with_a_warning_each() {
    let body = |clamp: &str| {
        format!(
            r#"{{"keyframes":[{{"time":0,"pose":{{"r_elbow":[-10,0]}}}},{{"time":1,"pose":{{"r_elbow":[30,95]}}}}]{clamp}}}"#
        )
    };
    // Without the option: a 422 that names the option.
    let p = problem(&body(""));
    assert_eq!(p.errors[0].path, "keyframes[0].pose.r_elbow[0]");
    assert!(p.errors[0].reason.contains("clamp_to_limits"), "{p:?}");
    let plan = Engine::default().plan_bytes(body(r#","options":{"clamp_to_limits":true}"#).as_bytes()).unwrap();
    // Echoed at the limits used: flexion 0 (of −10), pronation 80 (of 95).
    assert_eq!(plan.keyframes[0].pose.0, vec![("r_elbow".to_string(), vec![0.0, 0.0])]);
    assert_eq!(plan.keyframes[1].pose.0, vec![("r_elbow".to_string(), vec![30.0, 80.0])]);
    let w: Vec<_> =
        plan.warnings.iter().filter(|w| w.kind == crate::core::plan::WarningKind::ClampedToLimits).collect();
    assert_eq!(w.len(), 2, "{:?}", plan.warnings);
    assert_eq!(
        (w[0].keyframe, w[0].joint.as_deref(), w[0].dof.as_deref()),
        (Some(0), Some("r_elbow"), Some("flexion"))
    );
    assert_eq!((w[0].angle, w[0].limit), (Some(-10.0), Some(0.0)));
    assert_eq!(
        (w[1].keyframe, w[1].dof.as_deref(), w[1].angle, w[1].limit),
        (Some(1), Some("pronation"), Some(95.0), Some(80.0))
    );
    assert!(w[0].message.starts_with("keyframes[0].pose.r_elbow[0]: -10°"), "{}", w[0].message);
    // The same plan as the clamped angles sent outright.
    let outright = Engine::default()
        .plan_bytes(br#"{"keyframes":[{"time":0,"pose":{"r_elbow":[0,0]}},{"time":1,"pose":{"r_elbow":[30,80]}}]}"#)
        .unwrap();
    assert_eq!(serde_json::to_value(&plan.keyframes).unwrap(), serde_json::to_value(&outright.keyframes).unwrap());
    // Non-finite angles are still errors, clamping or not.
    let p = Engine::default()
        .plan_bytes(
            br#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1e999,0]}},{"time":1,"pose":{}}],"options":{"clamp_to_limits":true}}"#,
        )
        .unwrap_err();
    assert_eq!(p.status, 422);
}

#[test]
fn roots_are_all_or_none_and_validated() {
    let kf = |a: &str, b: &str| format!(r#"{{"keyframes":[{{"time":0,"pose":{{}}{a}}},{{"time":1,"pose":{{}}{b}}}]}}"#);
    let p = problem(&kf(r#","root":{"position":[0,0,0]}"#, ""));
    assert_eq!(p.errors[0].path, "keyframes[1].root");
    assert!(p.errors[0].reason.contains("keyframes[0] has"), "{p:?}");
    let p = problem(&kf(r#","root":{"position":[0,2e4,0]}"#, r#","root":{"position":[0,0,0],"rotation":[0,0,0,2]}"#));
    let paths: Vec<&str> = p.errors.iter().map(|e| e.path.as_str()).collect();
    assert_eq!(paths, ["keyframes[0].root.position[1]", "keyframes[1].root.rotation"]);
    assert!(p.errors[1].reason.contains("unit norm"), "{p:?}");
    let p = problem(&kf(r#","root":{"position":[0,0,0],"scale":1}"#, ""));
    assert_eq!(p.errors[0].path, "keyframes[0].root.scale");
    // Given: echoed on input keyframes exactly, as sent.
    let plan = Engine::default()
        .plan_bytes(
            kf(r#","root":{"position":[1,0,2]}"#, r#","root":{"position":[3,0,2],"rotation":[0,0.01,0,1]}"#).as_bytes(),
        )
        .unwrap();
    let roots: Vec<_> = plan.keyframes.iter().map(|k| k.root.unwrap()).collect();
    assert_eq!(roots[0], RootOut { position: [1.0, 0.0, 2.0], rotation: [0.0, 0.0, 0.0, 1.0] });
    assert_eq!(roots[1], RootOut { position: [3.0, 0.0, 2.0], rotation: [0.0, 0.01, 0.0, 1.0] });
}

#[test]
fn a_convention_checks_numbers_in_its_own_terms() {
    let obstacle = r#"{"id":"box","shape":{"type":"box","half_extents":[10,-5,20]},"position":[0,1e7,0]}"#;
    let body = format!(
        r#"{{"convention":"unreal","keyframes":[{{"time":0,"pose":{{}},"root":{{"position":[0,0,"x"]}}}},{{"time":1,"pose":{{}}}}],"obstacles":[{obstacle}]}}"#
    );
    assert_eq!(problem(&body).errors[0].path, "keyframes[0].root.position[2]", "shapes first");
    let body = format!(
        r#"{{"convention":"unreal","keyframes":[{{"time":0,"pose":{{}}}},{{"time":1,"pose":{{}}}}],"obstacles":[{obstacle}],"options":{{"clearance":150}}}}"#
    );
    let p = problem(&body);
    let got: Vec<(&str, &str)> = p.errors.iter().map(|e| (e.path.as_str(), e.reason.as_str())).collect();
    // The client's own component indices, unit and values.
    assert_eq!(
        got,
        [
            ("obstacles[0].position[1]", "must be a finite number of centimetres within ±1000000, got 10000000"),
            ("obstacles[0].shape.half_extents[1]", "must be a finite size in centimetres > 0 and ≤ 1000000, got -5"),
        ]
    );
    let body = r#"{"convention":"unreal","keyframes":[{"time":0,"pose":{}},{"time":1,"pose":{}}],"options":{"clearance":150}}"#;
    assert_eq!(problem(body).errors[0].reason, "must be 0 to 100 centimetres, got 150");
    let body = r#"{"convention":"maya","keyframes":[{"time":0,"pose":{}},{"time":1,"pose":{}}]}"#;
    let p = problem(body);
    assert_eq!(p.errors[0].path, "convention");
    assert!(p.errors[0].reason.contains("`gltf`, `unity`, `unreal`"), "{p:?}");
}

#[test]
fn an_output_rate_has_its_bounds_and_its_own_frame_limit() {
    let body = |rate: &str, t1: f64| {
        format!(
            r#"{{"keyframes":[{{"time":0,"pose":{{}}}},{{"time":{t1},"pose":{{}}}}],"options":{{"output_rate_hz":{rate}}}}}"#
        )
    };
    assert_eq!(problem(&body("0", 1.0)).errors[0].path, "options.output_rate_hz");
    assert_eq!(problem(&body("5000", 1.0)).errors[0].path, "options.output_rate_hz");
    // 30 s at 90 Hz: 2701 frames, over the 2000 of `frames` but within the output limit.
    let engine = Engine::default();
    let scene = engine.scene(parse_json(body("90", 30.0).as_bytes()).unwrap(), Instant::now()).unwrap();
    assert_eq!(scene.options.output_rate_hz, Some(90.0));
    let p = problem(&body("1000", 30.0));
    assert!(p.errors[0].reason.contains("30001 frames; the limit is 20000"), "{p:?}");
    // A rate under one frame interval over the clip: a 422 at the rate, not an empty bake.
    for (rate, t1) in [("0.000001", 1.0), ("30", 1e-9), ("5e-324", 1.0)] {
        let p = problem(&body(rate, t1));
        assert_eq!(p.errors[0].path, "options.output_rate_hz", "{rate} Hz over {t1} s: {p:?}");
        assert!(p.errors[0].reason.contains("less than one frame interval"), "{p:?}");
    }
}

#[test]
fn a_valid_request_plans() {
    let p = Engine::default().plan_bytes(format!("{{{KF}}}").as_bytes()).unwrap();
    assert_eq!(p.status, crate::core::plan::Verdict::CollisionFree);
    assert_eq!(p.keyframes.len(), 2);
}
