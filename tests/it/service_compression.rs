//! Answer compression over a real socket: a JSON plan answer asked for
//! with `Accept-Encoding: gzip` comes back gzip-encoded and inflates to the
//! very answer sent without it; a client that accepts no gzip gets it as
//! it was; what gzip would break or barely shrink — a streamed batch,
//! gRPC-Web, a glTF file, a tiny answer — is never compressed.

use crate::support::{example_value, reference, scene, zero_elapsed, TestServer};
use flate2::read::GzDecoder;
use serde_json::{json, Value};
use std::io::Read;

fn gunzip(bytes: &[u8]) -> String {
    let mut out = String::new();
    GzDecoder::new(bytes).read_to_string(&mut out).expect("a gzip stream of UTF-8 text");
    out
}

fn header<'a>(res: &'a reqwest::Response, name: &str) -> Vec<&'a str> {
    res.headers().get_all(name).iter().map(|v| v.to_str().unwrap()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plan_answer_is_gzip_encoded_when_the_client_accepts_it() {
    let s = TestServer::start(&[]).await;
    let req = example_value("cy_right");
    let plain = s.json_request("/v1/plan", &req).send().await.unwrap();
    assert_eq!(plain.status(), 200);
    assert!(header(&plain, "content-encoding").is_empty(), "no Accept-Encoding, no compression");
    let plain = plain.text().await.unwrap();

    let res = s.json_request("/v1/plan", &req).header("accept-encoding", "gzip, br;q=0.5").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(header(&res, "content-encoding"), ["gzip"]);
    assert_eq!(header(&res, "content-type"), ["application/json"]);
    let vary = header(&res, "vary").join(",");
    assert!(vary.contains("accept") && vary.contains("accept-encoding"), "{vary}");
    let gz = res.bytes().await.unwrap();
    let inflated = gunzip(&gz);
    assert!(zero_elapsed(&inflated) == zero_elapsed(&plain), "the inflated answer is the plain one");
    assert!(zero_elapsed(&inflated) == reference(&req), "and the CLI's");
    assert!(gz.len() * 4 < inflated.len(), "{} bytes gzip-encoded to {}", inflated.len(), gz.len());

    // Encodings the service does not offer, or gzip refused: as it was.
    for accept in ["br", "zstd", "gzip;q=0", "identity"] {
        let res = s.json_request("/v1/plan", &req).header("accept-encoding", accept).send().await.unwrap();
        assert!(header(&res, "content-encoding").is_empty(), "{accept}");
        assert!(zero_elapsed(&res.text().await.unwrap()) == zero_elapsed(&plain), "{accept}");
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streamed_batches_grpc_web_files_and_tiny_answers_are_not_compressed() {
    let s = TestServer::start(&[]).await;
    // The batch streams its items as they finish: gzip would hold them back.
    let batch = json!({ "requests": [scene(1), scene(2)] });
    let res = s.json_request("/v1/plan/batch", &batch).header("accept-encoding", "gzip").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert!(header(&res, "content-encoding").is_empty());
    let answer: Value = res.json().await.unwrap();
    assert_eq!(answer["results"].as_array().unwrap().len(), 2);

    // A glTF file is binary: as it was.
    let res = s
        .json_request("/v1/plan", &example_value("cy_right"))
        .header("accept", "model/gltf-binary")
        .header("accept-encoding", "gzip")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert!(header(&res, "content-encoding").is_empty());
    assert_eq!(&res.bytes().await.unwrap()[..4], b"glTF");

    // Tiny answers gain nothing.
    let res = s.client.get(s.url("/healthz")).header("accept-encoding", "gzip").send().await.unwrap();
    assert!(header(&res, "content-encoding").is_empty());

    // gRPC-Web (HTTP/1.1, the gRPC router): an empty ListSkeletons message,
    // answered in gRPC-Web frames, not gzip.
    let res = s
        .client
        .post(s.url("/viapoint.v1.Planner/ListSkeletons"))
        .header("content-type", "application/grpc-web+proto")
        .header("accept-encoding", "gzip")
        .body(vec![0u8; 5])
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert!(header(&res, "content-encoding").is_empty());
    let body = res.bytes().await.unwrap();
    assert_eq!(body[0], 0, "a gRPC-Web data frame first");
    s.shutdown().await;
}
