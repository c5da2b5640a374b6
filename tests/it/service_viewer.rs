//! The viewer's routes over real HTTP: the page, its files and the examples
//! are served from the binary, open with or without `--api-token`, with
//! their content types; unknown files are 404 problems. (The page itself
//! is tested in a browser by `.ci/viewer-check`.)

use crate::support;

use crate::support::{example, example_names, expect_problem, TestServer};
use serde_json::{json, Value};

const TOKEN: &str = "viewer-test-token-0123456789";

async fn served(s: &TestServer, path: &str) -> (u16, String, Vec<u8>) {
    let res = s.get(path).await;
    let status = res.status().as_u16();
    let ct = res.headers().get("content-type").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    (status, ct, res.bytes().await.unwrap().to_vec())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_its_files_and_the_examples_are_served_open_even_with_a_token() {
    let s = TestServer::start(&["--api-token", TOKEN]).await;

    for path in ["/viewer", "/viewer/"] {
        let (status, ct, body) = served(&s, path).await;
        assert_eq!((status, ct.as_str()), (200, "text/html; charset=utf-8"), "{path}");
        let page = String::from_utf8(body).unwrap();
        assert!(page.contains("/viewer/assets/js/main.js"), "the page loads its script");
    }

    // Every file, byte for byte as in the repository.
    for (path, ct) in [
        ("js/main.js", "text/javascript; charset=utf-8"),
        ("js/page.js", "text/javascript; charset=utf-8"),
        ("js/feed.js", "text/javascript; charset=utf-8"),
        ("js/answer.js", "text/javascript; charset=utf-8"),
        ("js/camera.js", "text/javascript; charset=utf-8"),
        ("js/candidates.js", "text/javascript; charset=utf-8"),
        ("js/checks.js", "text/javascript; charset=utf-8"),
        ("js/playback.js", "text/javascript; charset=utf-8"),
        ("js/gltf.js", "text/javascript; charset=utf-8"),
        ("style.css", "text/css; charset=utf-8"),
        ("vendor/three/build/three.module.min.js", "text/javascript; charset=utf-8"),
        ("vendor/three/LICENSE", "text/plain; charset=utf-8"),
    ] {
        let (status, got_ct, body) = served(&s, &format!("/viewer/assets/{path}")).await;
        assert_eq!((status, got_ct.as_str()), (200, ct), "{path}");
        let file = std::fs::read(format!("{}/viewer/{path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        assert!(body == file, "{path} is served as committed");
    }
    let res = s.get("/viewer/assets/js/main.js").await;
    assert_eq!(res.headers()["cache-control"], "no-cache");
    assert_eq!(res.headers()["x-content-type-options"], "nosniff");

    let list: Value = s.get("/viewer/examples").await.json().await.unwrap();
    assert_eq!(list, json!({ "examples": example_names() }));
    for name in example_names() {
        let (status, ct, body) = served(&s, &format!("/viewer/examples/{name}.json")).await;
        assert_eq!((status, ct.as_str()), (200, "application/json"), "{name}");
        assert_eq!(String::from_utf8(body).unwrap(), example(&name), "{name} byte for byte");
    }

    // The API itself still needs the token the page sends.
    let res = s.post_json("/v1/plan", &support::example_value("cy_right")).await;
    assert_eq!(res.status(), 401);
    let res = s
        .json_request("/v1/plan", &support::example_value("cy_right"))
        .header("authorization", format!("Bearer {TOKEN}"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_files_and_examples_are_404_problems_and_other_methods_405() {
    let s = TestServer::start(&[]).await;
    for path in [
        "/viewer/assets/nope.js",
        "/viewer/assets/vendor/three/build/three.module.js",
        "/viewer/examples/cy_right",
        "/viewer/examples/mobility_right_hand.json",
        "/viewer/examples/..%2FCargo.toml",
    ] {
        let p = expect_problem(s.get(path).await, 404).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains("/viewer/") && detail.contains("the viewer is at /viewer"), "{path}: {p}");
    }
    let res = s.post_raw("/viewer", "application/json", "{}").await;
    assert_eq!(res.status(), 405);
    // HEAD of a GET route answers with the headers.
    let res = s.client.head(s.url("/viewer/assets/style.css")).send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "text/css; charset=utf-8");
    s.shutdown().await;
}
