//! Raw bytes and JSON values into request shapes, every error with its
//! JSON path and a reason in the words of JSON.

use super::scan::{JsonType, Root, Scanned};
use crate::api::problem::Problem;
use crate::core::error::NOT_FINITE;
use crate::core::limits::Limits;
use serde::de::DeserializeOwned;

/// Parses a request body: JSON bytes holding one object, read into `T`.
///
/// # Errors
/// 400 for text that is not JSON (a syntax error, a truncation, trailing
/// text), wherever it is; 422 with the path for JSON that is not an object,
/// that has the wrong shape, or that has NaN, infinite or out-of-range
/// numbers.
pub fn parse_json<T: DeserializeOwned>(body: &[u8]) -> Result<T, Problem> {
    parse_json_within(body, &Limits::default()).map(|(v, _)| v)
}

/// [`parse_json`] under `limits`, with what the first pass learnt of the
/// answer's size (see [`scan`](super::scan)).
///
/// # Errors
/// As [`parse_json`]; also 422 for a duplicate key, a `null` where the
/// schema has none, and an array or object larger than the limits allow.
pub fn parse_json_within<T: DeserializeOwned>(body: &[u8], limits: &Limits) -> Result<(T, Scanned), Problem> {
    let scanned = check_syntax(body, limits)?;
    let root = scanned.root.unwrap_or(JsonType::Null);
    if root != JsonType::Object {
        return Err(Problem::field("$", format!("the body must be a JSON object, got {}", root.described())));
    }
    let de = &mut serde_json::Deserializer::from_slice(body);
    let value = serde_path_to_error::deserialize(de).map_err(|err| {
        let path = err.path().to_string();
        let inner = err.into_inner();
        match inner.classify() {
            serde_json::error::Category::Data => shape_problem(&path, &inner.to_string()),
            // The syntax is sound (checked above): the reader stopped at an
            // array longer than its field allows.
            _ => Problem::field(path_or_root(&path), "too many elements: this array is longer than its field allows"),
        }
    })?;
    Ok((value, scanned))
}

/// A batch body's envelope: `{"requests": [..]}` checked as a whole by the
/// first pass, each element kept as the byte range it spans in `body` (not
/// built into a value: it is read by [`parse_item`] on its own worker).
///
/// # Errors
/// As [`parse_json_within`], for the whole body.
pub fn parse_batch(body: &[u8], limits: &Limits) -> Result<(Vec<std::ops::Range<usize>>, Scanned), Problem> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields, expecting = "a batch request object")]
    struct Envelope<'a> {
        #[serde(borrow)]
        requests: Vec<&'a serde_json::value::RawValue>,
    }
    let scanned = check_syntax(body, limits)?;
    let root = scanned.root.unwrap_or(JsonType::Null);
    if root != JsonType::Object {
        return Err(Problem::field("$", format!("the body must be a JSON object, got {}", root.described())));
    }
    let de = &mut serde_json::Deserializer::from_slice(body);
    let envelope: Envelope<'_> = serde_path_to_error::deserialize(de)
        .map_err(|e| shape_problem(&e.path().to_string(), &e.inner().to_string()))?;
    let start = body.as_ptr() as usize;
    let ranges = envelope
        .requests
        .iter()
        .map(|r| {
            // Each raw value borrows from `body`: its offset is where it lies.
            let at = r.get().as_ptr() as usize - start;
            at..at + r.get().len()
        })
        .collect();
    Ok((ranges, scanned))
}

/// Reads one batch element — bytes the first pass of its batch already
/// checked — into `T`, which reads objects; paths are relative to the element.
///
/// # Errors
/// 422 with the path of the first shape mistake.
pub fn parse_item<T: DeserializeOwned>(item: &[u8]) -> Result<T, Problem> {
    let first = item.iter().find(|b| !b.is_ascii_whitespace()).copied();
    if first != Some(b'{') {
        let got = match first {
            Some(b'[') => JsonType::Array,
            Some(b'"') => JsonType::String,
            Some(b't' | b'f') => JsonType::Boolean,
            Some(b'n') => JsonType::Null,
            _ => JsonType::Number,
        };
        return Err(Problem::field("$", format!("a request must be a JSON object, got {}", got.described())));
    }
    let de = &mut serde_json::Deserializer::from_slice(item);
    serde_path_to_error::deserialize(de).map_err(|e| shape_problem(&e.path().to_string(), &e.inner().to_string()))
}

/// Reads a JSON value (a batch element) into `T`, which reads objects.
///
/// # Errors
/// 422 with the path of the first shape mistake.
pub fn from_value<T: DeserializeOwned>(v: serde_json::Value) -> Result<T, Problem> {
    if !v.is_object() {
        return Err(Problem::field(
            "$",
            format!("a request must be a JSON object, got {}", JsonType::of(&v).described()),
        ));
    }
    serde_path_to_error::deserialize(v).map_err(|e| shape_problem(&e.path().to_string(), &e.inner().to_string()))
}

/// The first pass ([`scan`](super::scan)): the whole body is one JSON value
/// and nothing else, and it keeps the rules every object and array must
/// follow (no duplicate keys, `null` only where nullable, sizes within the
/// limits). Returns what the pass learnt.
pub(crate) fn check_syntax(body: &[u8], limits: &Limits) -> Result<Scanned, Problem> {
    let de = &mut serde_json::Deserializer::from_slice(body);
    let scan = Root::new(limits);
    let mut track = serde_path_to_error::Track::new();
    let read = scan.read(serde_path_to_error::Deserializer::new(&mut *de, &mut track));
    let result = match read {
        Ok(root) => de.end().map(|()| root).map_err(|e| ("$".to_string(), e)),
        Err(e) => Err((path_or_root(&track.path().to_string()), e)),
    };
    let (path, inner) = match result {
        Ok(root) => {
            let (errors, scanned) = scan.finish(root);
            if errors.is_empty() {
                return Ok(scanned);
            }
            return Err(Problem::invalid(errors));
        }
        Err(failure) => failure,
    };
    let msg = inner.to_string();
    // JSON has no NaN or Infinity; some encoders emit them anyway, and
    // numbers beyond f64 overflow. Both are valid intent with an invalid
    // number: say so, as a 422 at the number.
    if msg.starts_with("number out of range") {
        return Err(Problem::field(path, "number out of range: numbers must be finite"));
    }
    let at = offset_of(body, inner.line(), inner.column());
    let rest = body[at.min(body.len())..].trim_ascii_start();
    for token in [&b"NaN"[..], b"Infinity", b"-Infinity", b"+Infinity", b"-NaN"] {
        if rest.starts_with(token) || (at > 0 && body[at - 1..].starts_with(token)) {
            return Err(Problem::field(path, NOT_FINITE));
        }
    }
    Err(Problem::malformed(format!("the body is not valid JSON: {msg}")))
}

/// A shape mistake (serde's message `msg` at `path`) as a 422.
///
/// A missing field is reported at the field itself, as the gRPC side
/// reports a missing message (`obstacles[0].position`).
pub(super) fn shape_problem(path: &str, msg: &str) -> Problem {
    let msg = without_position(msg);
    if let Some(field) = msg.strip_prefix("missing field `").and_then(|r| r.strip_suffix('`')) {
        let at = if path.is_empty() || path == "." { field.to_string() } else { format!("{path}.{field}") };
        return Problem::field(at, msg);
    }
    Problem::field(path_or_root(path), in_json_words(msg))
}

/// `$` for the root, else the path.
fn path_or_root(p: &str) -> String {
    if p == "." || p.is_empty() {
        "$".into()
    } else {
        p.to_string()
    }
}

/// serde's messages end with " at line L column C"; the path says more.
fn without_position(msg: &str) -> &str {
    match msg.find(" at line ") {
        Some(i) => &msg[..i],
        None => msg,
    }
}

/// serde's `invalid type: sequence, expected f64` in the words of JSON:
/// `invalid type: array, expected a number`. Other messages are unchanged.
fn in_json_words(msg: &str) -> String {
    let Some((head, expected)) = msg.split_once(", expected ") else { return msg.to_string() };
    if head.starts_with("invalid length ") && expected.ends_with(" object") {
        // A struct read from an array (serde allows it): the array is the mistake.
        return format!("invalid type: array, expected {expected}");
    }
    let Some((kind, got)) =
        ["invalid type: ", "invalid value: "].iter().find_map(|k| Some((*k, head.strip_prefix(k)?)))
    else {
        // `invalid length 2, expected …` and the like: only the tail.
        return format!("{head}, expected {}", expected_in_json_words(expected));
    };
    format!("{kind}{}, expected {}", unexpected_in_json_words(got), expected_in_json_words(expected))
}

/// What serde found, in JSON words.
fn unexpected_in_json_words(got: &str) -> String {
    match got {
        "sequence" => "array".into(),
        "map" => "object".into(),
        "unit value" => "null".into(),
        _ => match got.strip_prefix("floating point ") {
            Some(n) => format!("number {n}"),
            None => got.to_string(),
        },
    }
}

/// What serde expected, in JSON words.
fn expected_in_json_words(expected: &str) -> String {
    let unsigned = |max: u64| format!("an integer from 0 to {max}");
    match expected {
        "f64" | "f32" => "a number".into(),
        "u8" => unsigned(u8::MAX.into()),
        "u16" => unsigned(u16::MAX.into()),
        "u32" => unsigned(u32::MAX.into()),
        "u64" | "usize" => "a non-negative integer".into(),
        "i8" | "i16" | "i32" | "i64" | "isize" => "an integer".into(),
        "a map" => "an object".into(),
        "a sequence" => "an array".into(),
        "a borrowed string" => "a string".into(),
        "unit" => "null".into(),
        other if other.starts_with("struct ") || other.starts_with("enum ") || other.starts_with("tuple") => {
            // Every request shape names itself (`expecting`); this is a
            // safety net, so no Rust name ever reaches a client.
            "a value of another shape".into()
        }
        other => other.to_string(),
    }
}

/// Byte offset of a 1-based line and column, as serde_json reports them.
fn offset_of(body: &[u8], line: usize, column: usize) -> usize {
    let mut l = 1;
    let mut start = 0;
    for (i, &b) in body.iter().enumerate() {
        if l == line {
            break;
        }
        if b == b'\n' {
            l += 1;
            start = i + 1;
        }
    }
    (start + column).saturating_sub(1)
}

#[cfg(test)]
mod tests {
    use super::super::tests::{plan, KF};
    use super::super::PlanRequest;
    use super::*;

    #[test]
    fn syntax_errors_are_400_wherever_they_are() {
        for body in [
            r#"{"keyframes":[1,2,]}"#,
            r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1,2,]}}]}"#,
            r#"{"keyframes":[{"time":"#,
            r#"{"keyframes":[1,2"#,
            r#"{"keyframes":[]} trailing"#,
            "",
        ] {
            assert_eq!(plan(body).0, 400, "{body}");
        }
    }

    #[test]
    fn a_body_must_be_an_object() {
        assert_eq!(plan("[1]"), (422, "$".into(), "the body must be a JSON object, got an array".into()));
        assert_eq!(plan("null").2, "the body must be a JSON object, got null");
    }

    #[test]
    fn non_finite_numbers_are_422_at_the_number() {
        let (status, path, reason) = plan(r#"{"keyframes":[{"time":0,"pose":{"a":[1,NaN]}}]}"#);
        assert_eq!((status, path.as_str(), reason.as_str()), (422, "keyframes[0].pose.a[1]", NOT_FINITE));
        assert_eq!(plan(r#"{"keyframes":[{"time":1e999}]}"#).1, "keyframes[0].time");
    }

    #[test]
    fn shape_mistakes_name_their_path_in_json_words() {
        let cases = [
            (
                r#"{"keyframes":[1]}"#.to_string(),
                "keyframes[0]",
                "invalid type: integer `1`, expected a keyframe object",
            ),
            (r#"{"keyframes":[{"time":"a","pose":{}}]}"#.into(), "keyframes[0].time", "expected a number"),
            (
                r#"{"keyframes":[{"time":0,"pose":[]}]}"#.into(),
                "keyframes[0].pose",
                "invalid type: array, expected an object",
            ),
            (r#"{"keyframes":[{"time":0}]}"#.into(), "keyframes[0].pose", "missing field `pose`"),
            ("{}".into(), "keyframes", "missing field `keyframes`"),
            (format!(r#"{{{KF},"options":{{"frames":-1}}}}"#), "options.frames", "expected a non-negative integer"),
            (format!(r#"{{{KF},"options":{{"frames":1.5}}}}"#), "options.frames", "invalid type: number `1.5`"),
            (
                format!(r#"{{{KF},"skeleton":5}}"#),
                "skeleton",
                "expected a built-in skeleton's name (a string) or a skeleton object",
            ),
            (format!(r#"{{{KF},"skeleton":{{"name":"x"}}}}"#), "skeleton.joints", "missing field `joints`"),
            (
                format!(
                    r#"{{{KF},"skeleton":{{"name":"x","joints":[{{"name":"r","parent":null,"offset":[0,0]}}],"limbs":[]}}}}"#
                ),
                "skeleton.joints[0].offset",
                "invalid length 2, expected an array of length 3",
            ),
            (
                format!(
                    r#"{{{KF},"skeleton":{{"name":"x","joints":[{{"name":"r","parent":null,"offset":[0,0,0,0]}}],"limbs":[]}}}}"#
                ),
                "skeleton.joints[0].offset",
                "too many elements",
            ),
        ];
        for (body, path, reason) in cases {
            let (status, p, r) = plan(&body);
            assert_eq!((status, p.as_str()), (422, path), "{body}: {r}");
            assert!(r.contains(reason), "{body}: {r}");
        }
    }

    #[test]
    fn batch_elements_read_like_bodies() {
        let p =
            from_value::<PlanRequest>(serde_json::json!({ "keyframes": [{ "time": "x", "pose": {} }] })).unwrap_err();
        assert_eq!(
            (p.errors[0].path.as_str(), p.errors[0].reason.as_str()),
            ("keyframes[0].time", "invalid type: string \"x\", expected a number")
        );
        let p = from_value::<PlanRequest>(serde_json::json!({ "keyframes": [] , "obstacles": [{ "id": "a", "shape": { "type": "sphere" }, "position": [0, 0, 0] }] })).unwrap_err();
        assert_eq!(p.errors[0].path, "obstacles[0].shape.radius");
        let p = from_value::<PlanRequest>(serde_json::json!([1])).unwrap_err();
        assert_eq!(p.errors[0].reason, "a request must be a JSON object, got an array");
    }

    #[test]
    fn messages_are_in_json_words() {
        assert_eq!(in_json_words("invalid type: sequence, expected f64"), "invalid type: array, expected a number");
        assert_eq!(
            in_json_words("invalid type: unit value, expected a string"),
            "invalid type: null, expected a string"
        );
        assert_eq!(
            in_json_words("invalid value: integer `-1`, expected usize"),
            "invalid value: integer `-1`, expected a non-negative integer"
        );
        assert_eq!(
            in_json_words("invalid length 1, expected struct Secret with 2 elements"),
            "invalid length 1, expected a value of another shape"
        );
        assert_eq!(in_json_words("unknown field `x`, expected `y`"), "unknown field `x`, expected `y`");
        assert_eq!(
            in_json_words("invalid length 0, expected an options object"),
            "invalid type: array, expected an options object"
        );
    }
}
