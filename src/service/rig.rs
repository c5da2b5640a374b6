//! `POST /v1/plan` with a glTF scene as the body (`Content-Type:
//! model/gltf-binary`): the rig planned on a worker and answered as the
//! same file with the animation `corrected` added (docs/engines.md, "Your
//! own rig"). The query names the bone map, the animation, the keyframe
//! times and the rate of the corrected channels.

use crate::api::problem::Problem;
use crate::api::rig::{self, glb::READ_BYTES_PER_FILE_BYTE, RigQuery};
use crate::core::error::did_you_mean;
use crate::service::answer::{held, on_pool, refused, status_value, X_VIAPOINT_STATUS};
use crate::service::body::read_limited;
use crate::service::budget::{reserve_within, Hold};
use crate::service::errors::ApiError;
use crate::service::metrics::Outcome;
use crate::service::negotiate::{media_range, specificity};
use crate::service::state::AppState;
use axum::body::Bytes;
use axum::extract::{FromRequest, Query, Request};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode, Uri};
use axum::response::{IntoResponse, Response};

/// The media type of a glTF scene body.
pub const GLB: &str = "model/gltf-binary";

/// The body of `POST /v1/plan`: a JSON request or a glTF scene, by its
/// `Content-Type`.
#[derive(Debug)]
pub enum PlanBody {
    /// A JSON plan request (any JSON type; the JSON extractor's checks).
    Json(Bytes, Hold),
    /// A binary glTF scene.
    Glb(Bytes, Hold),
}

impl FromRequest<AppState> for PlanBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let glb = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.split(';').next().unwrap_or("").trim().eq_ignore_ascii_case(GLB));
        if glb {
            let (bytes, hold) = read_limited(req, state).await?;
            Ok(PlanBody::Glb(bytes, hold))
        } else {
            let crate::service::body::JsonBody(bytes, hold) =
                crate::service::body::JsonBody::from_request(req, state).await?;
            Ok(PlanBody::Json(bytes, hold))
        }
    }
}

/// The query parameters of a glTF plan besides the plan options.
const RIG_PARAMETERS: [&str; 5] = ["map", "animation", "times", "rate_hz", "obstacles"];

/// The query of a glTF plan: `map`, `animation`, `times`, `rate_hz`,
/// `obstacles`, and any plan option (`clearance=0.02`), as a JSON
/// request's `options` takes it.
///
/// # Errors
/// 422 at the parameter's name for an unknown or repeated one, or a value
/// that does not read.
pub fn rig_query(query: Option<&str>) -> Result<RigQuery, Problem> {
    let uri: Uri =
        format!("/?{}", query.unwrap_or("")).parse().map_err(|_| Problem::field("query", "does not read"))?;
    let Query(pairs) = Query::<Vec<(String, String)>>::try_from_uri(&uri)
        .map_err(|e| Problem::field("query", format!("does not read: {}", e.body_text())))?;
    let mut q = RigQuery::default();
    let options = rig::option_names();
    let mut seen: Vec<String> = Vec::new();
    for (key, value) in pairs {
        if seen.contains(&key) {
            return Err(Problem::field(key.as_str(), "given twice: give it once"));
        }
        match key.as_str() {
            "map" => q.map = Some(rig::parse_map(&value)?),
            "animation" => q.animation = Some(value),
            "times" => q.times = Some(rig::parse_times(&value, "times")?),
            "obstacles" => q.obstacles = Some(rig::parse_names(&value, "obstacles")?),
            "rate_hz" => {
                q.rate_hz = Some(
                    value
                        .parse()
                        .map_err(|_| Problem::field("rate_hz", format!("must be a number of Hz, got '{value}'")))?,
                )
            }
            other if options.iter().any(|o| o == other) => {
                q.options.insert(other.to_owned(), rig::parse_option(other, &value)?);
            }
            other => {
                let mut known: Vec<&str> = RIG_PARAMETERS.to_vec();
                known.extend(options.iter().map(String::as_str));
                return Err(Problem::field(
                    other,
                    format!(
                        "unknown query parameter '{other}'; a glTF scene takes {} and the plan options {}{}",
                        RIG_PARAMETERS.join(", "),
                        options.join(", "),
                        did_you_mean(other, known)
                    ),
                ));
            }
        }
        seen.push(key);
    }
    Ok(q)
}

/// A client that sends a glTF scene gets one back: 406 when its `Accept`
/// allows no `model/gltf-binary`.
fn accepts_glb(headers: &HeaderMap) -> Result<(), Problem> {
    let values: Vec<&str> = headers.get_all(header::ACCEPT).iter().filter_map(|v| v.to_str().ok()).collect();
    let ranges: Vec<(String, f64)> = values.iter().flat_map(|v| v.split(',')).filter_map(media_range).collect();
    // The most specific matching range decides, as for the other answers.
    let q = ranges
        .iter()
        .filter_map(|(range, q)| specificity(range, GLB).map(|s| (s, *q)))
        .max_by(|a, b| a.0.cmp(&b.0))
        .map_or(0.0, |(_, q)| q);
    let ok = values.is_empty() || q > 0.0;
    if ok {
        Ok(())
    } else {
        Err(Problem::new(
            406,
            "not-acceptable",
            "Not acceptable",
            "a glTF scene is answered as model/gltf-binary (the same file, corrected); the Accept header allows it not",
        ))
    }
}

/// `POST /v1/plan` with a glTF body. The reader's share of the memory
/// budget ([`READ_BYTES_PER_FILE_BYTE`] per byte of the file) is reserved
/// before it parses, and the answer file is held within
/// `--max-answer-bytes` until sent.
pub async fn plan(
    s: AppState,
    headers: HeaderMap,
    query: Option<String>,
    body: Bytes,
    hold: Hold,
) -> Result<Response, ApiError> {
    accepts_glb(&headers)?;
    let q = rig_query(query.as_deref())?;
    let reading = s
        .budget
        .try_reserve(READ_BYTES_PER_FILE_BYTE.saturating_mul(body.len()))
        .map_err(|e| ApiError::OverBudget { total: e.total })?;
    let (budget, cap, limit) = (s.budget.clone(), s.max_answer_bytes, s.body_limit);
    let work = on_pool(&s, &headers, move |engine| -> Result<_, ApiError> {
        let answer = engine.plan_glb(&body, &q, limit);
        drop(reading);
        let (file, p) = answer?;
        let file_hold = reserve_within(file.len(), cap, &budget).map_err(refused)?;
        Ok((file, file_hold, Outcome::of_plan(&p), p.status))
    });
    match s.shutdown.in_time(work).await?? {
        Ok(Ok((file, file_hold, outcome, status))) => {
            s.metrics.observe_plan(&outcome);
            let mut hold = hold;
            hold.merge(file_hold);
            let headers = [
                (header::CONTENT_TYPE, HeaderValue::from_static(GLB)),
                (header::CONTENT_DISPOSITION, HeaderValue::from_static("attachment; filename=\"corrected.glb\"")),
                (header::VARY, HeaderValue::from_static("accept, content-type")),
                (X_VIAPOINT_STATUS, status_value(status)),
            ];
            Ok(held((StatusCode::OK, headers, file).into_response(), hold))
        }
        Ok(Err(e)) => {
            s.metrics.observe_plan(&Outcome::Invalid);
            Err(e)
        }
        Err(panicked) => {
            s.metrics.observe_plan(&Outcome::Failed);
            Err(panicked.into())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_query_names_map_animation_times_and_rate() {
        let q =
            rig_query(Some("map=mixamo&animation=Walk%201&times=0,0.5&rate_hz=60&obstacles=Pole,%20Table")).unwrap();
        assert_eq!(q.obstacles, Some(vec!["Pole".to_owned(), "Table".to_owned()]));
        assert!(matches!(q.map, Some(crate::api::import::MapRef::Name(ref n)) if n == "mixamo"));
        assert_eq!(q.animation.as_deref(), Some("Walk 1"));
        assert_eq!(q.times, Some(vec![0.0, 0.5]));
        assert_eq!(q.rate_hz, Some(60.0));
        let q = rig_query(Some("map=%7B%22root%22%3A%22Hips%22%2C%22bones%22%3A%7B%7D%7D")).unwrap();
        assert!(matches!(q.map, Some(crate::api::import::MapRef::Custom(_))));
        for (bad, path) in [
            ("rate=1", "rate"),
            ("times=0,x", "times[1]"),
            ("map=a&map=b", "map"),
            ("map=%7B%22x%22%3A1%7D", "map.x"),
            ("obstacles=Pole,,Table", "obstacles[1]"),
        ] {
            let p = rig_query(Some(bad)).unwrap_err();
            assert_eq!(p.errors[0].path, path, "{bad}");
        }
    }

    #[test]
    fn accept_must_allow_the_scene() {
        let mut h = HeaderMap::new();
        assert!(accepts_glb(&h).is_ok());
        h.insert(header::ACCEPT, HeaderValue::from_static("application/json"));
        assert_eq!(accepts_glb(&h).unwrap_err().status, 406);
        h.insert(header::ACCEPT, HeaderValue::from_static("model/gltf-binary, application/json;q=0.5"));
        assert!(accepts_glb(&h).is_ok());
        h.insert(header::ACCEPT, HeaderValue::from_static("model/gltf-binary;q=0"));
        assert!(accepts_glb(&h).is_err());
    }
}
