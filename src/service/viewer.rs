//! The browser viewer: `GET /viewer`, its scripts and the built-in example
//! requests, all embedded in the binary (no CDN: it works offline and behind
//! a firewall).
//!
//! The page is static: it draws an answer of `POST /v1/plan` (the figure
//! from `GET /v1/skeletons/{name}` or the request's own skeleton, forward
//! kinematics and the keyframe spline computed in the browser) and asks
//! `POST /v1/mobility` for the ellipsoid of a via point. So these routes
//! stay open when `--api-token` is set; the page sends the token the user
//! enters with its calls to `/v1/*`. They are not in
//! [`crate::service::app::ROUTES`]: they are not part of the JSON contract
//! (`openapi.yaml`), and docs/viewer.md describes them.
//!
//! - `GET /viewer` — the page (`viewer/index.html`).
//! - `GET /viewer/assets/{path}` — its scripts and styles, and three.js
//!   (`viewer/vendor/three/`, fetched by `viewer/fetch-three.sh` with its
//!   checksums and licence).
//! - `GET /viewer/examples` — `{"examples": [names]}`, the plan requests of
//!   `examples/`.
//! - `GET /viewer/examples/{name}.json` — one of them, byte for byte.

use crate::api::problem::Problem;
use crate::service::errors::ApiError;
use crate::service::state::AppState;
use axum::extract::Path;
use axum::http::{header, HeaderValue, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;

/// One embedded file of the page.
#[derive(Debug, Clone, Copy)]
pub struct Asset {
    /// Path under `/viewer/assets/`.
    pub path: &'static str,
    /// `Content-Type` it is served with.
    pub content_type: &'static str,
    /// The file's bytes.
    pub body: &'static [u8],
}

macro_rules! asset {
    ($path:literal, $type:expr) => {
        Asset { path: $path, content_type: $type, body: include_bytes!(concat!("../../viewer/", $path)) }
    };
}

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";
const TEXT: &str = "text/plain; charset=utf-8";

/// The page itself.
pub const INDEX_HTML: &[u8] = include_bytes!("../../viewer/index.html");

/// Every file under `/viewer/assets/`.
pub const ASSETS: &[Asset] = &[
    asset!("style.css", CSS),
    asset!("js/main.js", JS),
    asset!("js/page.js", JS),
    asset!("js/feed.js", JS),
    asset!("js/answer.js", JS),
    asset!("js/camera.js", JS),
    asset!("js/candidates.js", JS),
    asset!("js/checks.js", JS),
    asset!("js/playback.js", JS),
    asset!("js/model.js", JS),
    asset!("js/scene.js", JS),
    asset!("js/timeline.js", JS),
    asset!("js/gltf.js", JS),
    asset!("js/panel.js", JS),
    asset!("vendor/three/LICENSE", TEXT),
    asset!("vendor/three/SHA256SUMS", TEXT),
    asset!("vendor/three/build/three.core.min.js", JS),
    asset!("vendor/three/build/three.module.min.js", JS),
    asset!("vendor/three/examples/jsm/controls/OrbitControls.js", JS),
    asset!("vendor/three/examples/jsm/math/ConvexHull.js", JS),
    asset!("vendor/three/examples/jsm/loaders/GLTFLoader.js", JS),
    asset!("vendor/three/examples/jsm/utils/BufferGeometryUtils.js", JS),
];

macro_rules! example {
    ($name:literal) => {
        ($name, include_str!(concat!("../../examples/", $name, ".json")))
    };
}

/// The plan requests of `examples/`, by name (the mobility request is not
/// a scene to view).
pub const EXAMPLES: &[(&str, &str)] = &[
    example!("cx_left"),
    example!("cx_right"),
    example!("cy_left"),
    example!("cy_right"),
    example!("cz_left"),
    example!("cz_right"),
    example!("two_obstacles"),
    example!("unsolvable"),
];

/// The viewer's routes, to merge into the service's router.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/viewer", get(index))
        .route("/viewer/", get(index))
        .route("/viewer/assets/{*path}", get(asset))
        .route("/viewer/examples", get(examples))
        .route("/viewer/examples/{file}", get(example))
}

/// A static answer: re-validated on every load (`no-cache`), so a new
/// binary's page is never mixed with an old one's scripts.
fn file(content_type: &'static str, body: &'static [u8]) -> Response {
    (
        StatusCode::OK,
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            (header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff")),
        ],
        body,
    )
        .into_response()
}

async fn index() -> Response {
    file("text/html; charset=utf-8", INDEX_HTML)
}

/// 404 for a path under `/viewer/` that is not one of its files.
fn no_file(uri: &Uri, what: &str) -> ApiError {
    ApiError::Problem(Problem::new(
        404,
        "not-found",
        "Not found",
        format!("no {what} at {}; the viewer is at /viewer", uri.path()),
    ))
}

async fn asset(Path(path): Path<String>, uri: Uri) -> Result<Response, ApiError> {
    ASSETS
        .iter()
        .find(|a| a.path == path)
        .map(|a| file(a.content_type, a.body))
        .ok_or_else(|| no_file(&uri, "viewer file"))
}

async fn examples() -> Response {
    let names: Vec<&str> = EXAMPLES.iter().map(|(n, _)| *n).collect();
    let body = serde_json::to_vec(&serde_json::json!({ "examples": names })).expect("names serialise");
    (StatusCode::OK, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

async fn example(Path(file_name): Path<String>, uri: Uri) -> Result<Response, ApiError> {
    file_name
        .strip_suffix(".json")
        .and_then(|name| EXAMPLES.iter().find(|(n, _)| *n == name))
        .map(|(_, text)| file("application/json", text.as_bytes()))
        .ok_or_else(|| no_file(&uri, "built-in example (GET /viewer/examples lists them)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plan_request_of_examples_is_embedded() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
        let mut on_disk: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter_map(|f| f.strip_suffix(".json").map(str::to_owned))
            .filter(|n| !n.starts_with("mobility"))
            .collect();
        on_disk.sort();
        let embedded: Vec<String> = EXAMPLES.iter().map(|(n, _)| n.to_string()).collect();
        assert_eq!(embedded, on_disk);
    }

    #[test]
    fn every_script_the_page_and_scripts_load_is_embedded() {
        // Each `/viewer/assets/...` the page names, each relative import of
        // a script, resolves to an embedded file.
        let served = |p: &str| ASSETS.iter().any(|a| a.path == p);
        let page = std::str::from_utf8(INDEX_HTML).unwrap();
        let mut named = 0;
        for part in page.split("/viewer/assets/").skip(1) {
            let path: String = part.chars().take_while(|c| !matches!(c, '"' | '\'' | '?' | '#')).collect();
            assert!(served(&path), "index.html names /viewer/assets/{path}, which is not embedded");
            named += 1;
        }
        assert!(named >= 3, "the page names its scripts");
        for a in ASSETS.iter().filter(|a| a.path.ends_with(".js")) {
            let text = std::str::from_utf8(a.body).unwrap();
            let dir = a.path.rsplit_once('/').map_or("", |(d, _)| d);
            // Source (`from './x.js'`) and minified (`from"./x.js"`) forms.
            for opener in ["from '", "from \"", "from'", "from\""] {
                let quote = opener.chars().last().unwrap();
                for (i, _) in text.match_indices(&format!("{opener}.")) {
                    let rest = &text[i + opener.len()..];
                    let rel = &rest[..rest.find(quote).unwrap()];
                    let resolved = resolve(dir, rel);
                    assert!(served(&resolved), "{} imports {rel} ({resolved}), which is not embedded", a.path);
                }
            }
        }
    }

    fn resolve(dir: &str, rel: &str) -> String {
        let mut parts: Vec<&str> = dir.split('/').filter(|p| !p.is_empty()).collect();
        for seg in rel.split('/') {
            match seg {
                "." => {}
                ".." => {
                    parts.pop();
                }
                s => parts.push(s),
            }
        }
        parts.join("/")
    }

    #[test]
    fn asset_paths_are_unique() {
        for (i, a) in ASSETS.iter().enumerate() {
            assert!(ASSETS[i + 1..].iter().all(|b| b.path != a.path), "{} twice", a.path);
        }
    }
}
