//! Content negotiation of `POST /v1/plan` (RFC 9110 §12.5.1): the `Accept`
//! header picks the JSON answer, a binary glTF scene or a BVH clip
//! (docs/engines.md), and the query's `rate_hz` sets the frame rate of the
//! latter two.

use crate::api::export::ExportFormat;
use crate::api::problem::Problem;
use axum::http::{header, HeaderMap};

/// What a plan request asks to get back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanFormat {
    /// `application/json`: the contract's answer (docs/contract.md §4).
    Json,
    /// A file for game engines.
    Export(ExportFormat),
}

/// The media types `POST /v1/plan` can answer, in the order of preference
/// when a client accepts several equally.
const OFFERED: [(&str, PlanFormat); 3] = [
    ("application/json", PlanFormat::Json),
    ("model/gltf-binary", PlanFormat::Export(ExportFormat::Gltf)),
    ("application/x-bvh", PlanFormat::Export(ExportFormat::Bvh)),
];

/// The answer's format from the `Accept` header: the offered type with the
/// highest quality among the ranges the client accepts (a more specific
/// range overrides a wildcard for the types it covers); JSON without the
/// header.
///
/// # Errors
/// 406 when the client accepts none of the offered types.
pub fn plan_format(headers: &HeaderMap) -> Result<PlanFormat, Problem> {
    let values: Vec<&str> = headers.get_all(header::ACCEPT).iter().filter_map(|v| v.to_str().ok()).collect();
    if values.is_empty() {
        return Ok(PlanFormat::Json);
    }
    let ranges: Vec<(String, f64)> = values.iter().flat_map(|v| v.split(',')).filter_map(media_range).collect();
    let mut best: Option<(f64, PlanFormat)> = None;
    for (media, format) in OFFERED {
        // The most specific matching range decides this type's quality.
        let q = ranges
            .iter()
            .filter_map(|(range, q)| specificity(range, media).map(|s| (s, *q)))
            .max_by(|a, b| a.0.cmp(&b.0))
            .map_or(0.0, |(_, q)| q);
        if q > 0.0 && best.is_none_or(|(b, _)| q > b) {
            best = Some((q, format));
        }
    }
    best.map(|(_, f)| f).ok_or_else(|| {
        let offered: Vec<&str> = OFFERED.iter().map(|(m, _)| *m).collect();
        Problem::new(
            406,
            "not-acceptable",
            "Not acceptable",
            format!("POST /v1/plan answers {}; the Accept header allows none of them", offered.join(", ")),
        )
    })
}

/// One element of an `Accept` header: the lower-case range and its
/// quality (1 unless `q=` says otherwise; an unreadable `q` counts as 0).
pub(crate) fn media_range(item: &str) -> Option<(String, f64)> {
    let mut parts = item.split(';');
    let range = parts.next()?.trim().to_ascii_lowercase();
    if range.is_empty() {
        return None;
    }
    let mut q = 1.0;
    for p in parts {
        if let Some((k, v)) = p.split_once('=') {
            if k.trim().eq_ignore_ascii_case("q") {
                q = v.trim().parse::<f64>().ok().filter(|q| (0.0..=1.0).contains(q)).unwrap_or(0.0);
            }
        }
    }
    Some((range, q))
}

/// How specifically `range` matches `media`: 2 exactly, 1 as `type/*`, 0 as
/// `*/*`; `None` when it does not match.
pub(crate) fn specificity(range: &str, media: &str) -> Option<u8> {
    if range == media {
        return Some(2);
    }
    if range == "*/*" {
        return Some(0);
    }
    let (t, sub) = range.split_once('/')?;
    (sub == "*" && media.split_once('/').is_some_and(|(mt, _)| mt == t)).then_some(1)
}

/// The export rate from the query string: `rate_hz=HZ` is the only
/// parameter, and only for exports.
///
/// # Errors
/// 422 at `rate_hz` for a value that is not a number or for a JSON answer,
/// and at the parameter's name for any other parameter.
pub fn rate_hz(query: Option<&str>, format: PlanFormat) -> Result<Option<f64>, Problem> {
    let mut rate = None;
    for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
        if key != "rate_hz" {
            return Err(Problem::field(
                key,
                format!(
                    "unknown query parameter '{key}'; POST /v1/plan takes only rate_hz (with a glTF or BVH Accept)"
                ),
            ));
        }
        if format == PlanFormat::Json {
            return Err(Problem::field(
                "rate_hz",
                "rate_hz sets the frame rate of glTF and BVH answers; send Accept: model/gltf-binary or \
                 application/x-bvh, or leave it out",
            ));
        }
        let v: f64 =
            value.parse().map_err(|_| Problem::field("rate_hz", format!("must be a number of Hz, got '{value}'")))?;
        if let Some(first) = rate {
            // Not the last one silently: which one a client meant is a guess.
            return Err(Problem::field("rate_hz", format!("given twice ({first}, then {v}): give it once")));
        }
        rate = Some(v);
    }
    Ok(rate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn format(accept: &[&str]) -> Result<PlanFormat, u16> {
        let mut h = HeaderMap::new();
        for a in accept {
            h.append(header::ACCEPT, HeaderValue::from_str(a).unwrap());
        }
        plan_format(&h).map_err(|p| p.status)
    }

    #[test]
    fn accept_picks_the_format() {
        use PlanFormat::*;
        assert_eq!(format(&[]), Ok(Json));
        assert_eq!(format(&["*/*"]), Ok(Json));
        assert_eq!(format(&["application/json"]), Ok(Json));
        assert_eq!(format(&["model/gltf-binary"]), Ok(Export(ExportFormat::Gltf)));
        assert_eq!(format(&["Application/X-BVH"]), Ok(Export(ExportFormat::Bvh)));
        assert_eq!(format(&["model/*"]), Ok(Export(ExportFormat::Gltf)));
        // Qualities and wildcards: a specific range beats the wildcard.
        assert_eq!(format(&["application/json;q=0.5, model/gltf-binary"]), Ok(Export(ExportFormat::Gltf)));
        assert_eq!(format(&["*/*;q=0.1, application/x-bvh;q=0.9"]), Ok(Export(ExportFormat::Bvh)));
        assert_eq!(format(&["*/*, application/json;q=0"]), Ok(Export(ExportFormat::Gltf)));
        assert_eq!(format(&["text/html", "model/gltf-binary"]), Ok(Export(ExportFormat::Gltf)));
        // A browser's header gets JSON through its wildcard.
        assert_eq!(format(&["text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"]), Ok(Json));
        assert_eq!(format(&["text/html"]), Err(406));
        assert_eq!(format(&["model/gltf+json"]), Err(406));
        assert_eq!(format(&["model/gltf-binary;q=0"]), Err(406));
    }

    #[test]
    fn the_query_gives_the_rate_of_exports_only() {
        let gltf = PlanFormat::Export(ExportFormat::Gltf);
        assert_eq!(rate_hz(None, gltf), Ok(None));
        assert_eq!(rate_hz(Some("rate_hz=60"), gltf), Ok(Some(60.0)));
        let p = rate_hz(Some("rate_hz=fast"), gltf).unwrap_err();
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, "rate_hz"));
        let p = rate_hz(Some("rate_hz=60"), PlanFormat::Json).unwrap_err();
        assert!(p.errors[0].reason.contains("glTF and BVH"), "{p:?}");
        let p = rate_hz(Some("rate_hz=30&rate_hz=60"), gltf).unwrap_err();
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, "rate_hz"));
        assert!(p.errors[0].reason.contains("given twice (30, then 60)"), "{p:?}");
        let p = rate_hz(Some("rate=60"), gltf).unwrap_err();
        assert_eq!(p.errors[0].path, "rate");
    }
}
