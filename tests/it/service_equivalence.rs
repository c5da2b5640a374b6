//! 64 different scenes posted at once answer exactly what the CLI answers
//! for each, byte for byte, once `stats.elapsed_ms` (the one wall-clock
//! number of a plan) is set to 0 on both sides: concurrency, the pool and
//! the HTTP shell change nothing in a plan.
//!
//! Nothing here may depend on the machine's speed: the CLI plans without a
//! deadline, so the service is given one no plan can reach, however loaded
//! the machine, and two workers, so that plans compute side by side on any
//! machine.

use crate::support::{scene, zero_elapsed, zero_elapsed_value, TestServer};
use serde_json::{json, Value};
use std::collections::HashSet;

const SCENES: usize = 64;

#[test]
fn zero_elapsed_rewrites_every_occurrence() {
    let t = r#"{"stats":{"elapsed_ms":12.5e-3,"x":1},"b":[{"stats":{"elapsed_ms":7}}]}"#;
    assert_eq!(zero_elapsed(t), r#"{"stats":{"elapsed_ms":0,"x":1},"b":[{"stats":{"elapsed_ms":0}}]}"#);
    // The same on a JSON value.
    let mut v: Value = serde_json::from_str(t).unwrap();
    zero_elapsed_value(&mut v);
    assert_eq!(v, json!({ "stats": { "elapsed_ms": 0.0, "x": 1 }, "b": [{ "stats": { "elapsed_ms": 0.0 } }] }));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_answers_equal_the_cli_byte_for_byte() {
    let scenes: Vec<Value> = (0..SCENES).map(scene).collect();
    let distinct: HashSet<String> = scenes.iter().map(|s| s.to_string()).collect();
    assert_eq!(distinct.len(), SCENES, "every scene differs");

    // All at once; two workers and the default queue (64) admit them all.
    let s = TestServer::start(&["--workers", "2", "--deadline-ms", "3600000"]).await;
    let posts: Vec<_> = scenes
        .iter()
        .map(|sc| {
            // However long the 64 take to plan, no client timeout cuts them short.
            let post = s.json_request("/v1/plan", sc).timeout(std::time::Duration::from_secs(3600));
            tokio::spawn(async move {
                let res = post.send().await.unwrap();
                assert_eq!(res.status(), 200);
                res.text().await.unwrap()
            })
        })
        .collect();
    let mut http = Vec::with_capacity(SCENES);
    for p in posts {
        http.push(p.await.unwrap());
    }
    s.shutdown().await;

    // The CLI on each scene, two processes at a time (two cores).
    let dir = std::env::temp_dir().join(format!("viapoint-equivalence-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files: Vec<_> = scenes
        .iter()
        .enumerate()
        .map(|(i, sc)| {
            let f = dir.join(format!("scene-{i}.json"));
            std::fs::write(&f, serde_json::to_vec_pretty(sc).unwrap()).unwrap();
            f
        })
        .collect();
    let mut cli = vec![String::new(); SCENES];
    std::thread::scope(|scope| {
        for (half, out) in cli.chunks_mut(SCENES / 2).enumerate() {
            let files = &files[half * SCENES / 2..];
            scope.spawn(move || {
                for (o, f) in out.iter_mut().zip(files) {
                    let run =
                        std::process::Command::new(env!("CARGO_BIN_EXE_viapoint")).arg("plan").arg(f).output().unwrap();
                    assert!(
                        run.status.success(),
                        "viapoint plan {}: {}",
                        f.display(),
                        String::from_utf8_lossy(&run.stderr)
                    );
                    *o = String::from_utf8(run.stdout).unwrap();
                }
            });
        }
    });
    std::fs::remove_dir_all(&dir).ok();

    for (i, (h, c)) in http.iter().zip(&cli).enumerate() {
        let c = c.strip_suffix('\n').expect("the CLI ends its answer with a newline");
        assert!(
            zero_elapsed(h) == zero_elapsed(c),
            "scene {i}: the service and the CLI differ\nservice: {h}\ncli:     {c}"
        );
    }
}
