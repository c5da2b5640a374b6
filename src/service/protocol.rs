//! Protocol-level errors as problems.
//!
//! When a request cannot be parsed as HTTP/1.1 at all — a garbage request
//! line, a malformed or conflicting header (two different
//! `Content-Length`s), too many or too large headers, an over-long URI —
//! hyper answers by itself, before any route runs, with an empty body:
//! `400`, `431` or `414`. The contract says every error is a problem
//! (`application/problem+json`), so the connection's writer recognises
//! exactly those automatic answers (one of these statuses, `content-length:
//! 0`, no `content-type`; the service's own answers always carry a
//! `content-type`) and sends the same status with a problem body instead.
//!
//! What hyper answers with no response at all (a request head that never
//! completes, an HTTP version it does not speak) stays without one: the
//! connection is closed (docs/service.md "Protocol errors").

use crate::api::problem::Problem;

/// The problem for one of hyper's automatic error statuses.
fn problem_for(status: u16) -> Option<Problem> {
    Some(match status {
        400 => Problem::new(
            400,
            "bad-http-request",
            "Bad HTTP request",
            "the request is not valid HTTP/1.1 (its request line, a header, or its framing, e.g. two different \
             Content-Length headers); nothing was read past it and the connection is closed",
        ),
        414 => Problem::new(414, "uri-too-long", "URI too long", "the request target is too long"),
        431 => Problem::new(
            431,
            "headers-too-large",
            "Request header fields too large",
            "the request has too many headers, or they are too large; send fewer",
        ),
        _ => return None,
    })
}

/// If `out` begins with one of hyper's automatic error answers (a whole
/// head, no body), the length of that head and the answer to send instead:
/// the same status line and headers, with a problem body.
pub fn rewrite_automatic_error(out: &[u8]) -> Option<(usize, Vec<u8>)> {
    let rest = out.strip_prefix(b"HTTP/1.1 ")?;
    let status: u16 = std::str::from_utf8(rest.get(..3)?).ok()?.parse().ok()?;
    let problem = problem_for(status)?;
    let end = out.windows(4).position(|w| w == b"\r\n\r\n")? + 4;
    let head = std::str::from_utf8(&out[..end]).ok()?;
    let mut lines = head.trim_end_matches("\r\n").split("\r\n");
    let status_line = lines.next()?;
    let mut kept = Vec::new();
    let mut empty = false;
    for line in lines {
        let (name, value) = line.split_once(':')?;
        match name.trim().to_ascii_lowercase().as_str() {
            "content-type" | "transfer-encoding" => return None,
            "content-length" => empty = value.trim() == "0",
            _ => kept.push(line),
        }
    }
    if !empty {
        return None;
    }
    let body = problem.to_json();
    let mut answer = format!("{status_line}\r\n");
    for line in kept {
        answer.push_str(line);
        answer.push_str("\r\n");
    }
    answer.push_str(&format!(
        "content-type: {}\r\ncontent-length: {}\r\n\r\n{body}",
        crate::service::errors::PROBLEM_JSON,
        body.len()
    ));
    Some((end, answer.into_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_automatic_answer_gets_a_problem_body() {
        let hyper = b"HTTP/1.1 431 Request Header Fields Too Large\r\nconnection: close\r\ncontent-length: 0\r\ndate: Thu, 17 Dec 2026 09:00:00 GMT\r\n\r\n";
        let (used, answer) = rewrite_automatic_error(hyper).unwrap();
        assert_eq!(used, hyper.len());
        let text = String::from_utf8(answer).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        assert!(head.starts_with("HTTP/1.1 431 Request Header Fields Too Large\r\nconnection: close\r\ndate: "));
        assert!(head.contains("content-type: application/problem+json"));
        assert!(head.contains(&format!("content-length: {}", body.len())));
        let p: serde_json::Value = serde_json::from_str(body).unwrap();
        assert_eq!(
            (p["status"].as_u64(), p["type"].as_str()),
            (Some(431), Some("https://viapoint.dev/problems/headers-too-large"))
        );
    }

    #[test]
    fn the_services_own_answers_are_untouched() {
        for own in [
            &b"HTTP/1.1 400 Bad Request\r\ncontent-type: application/problem+json\r\ncontent-length: 0\r\n\r\n"[..],
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 12\r\n\r\n",
            b"HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 200 OK\r\ncontent-length: 0\r\n\r\n",
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n",
            b"\x00\x00\x12\x04\x00\x00\x00\x00\x00",
        ] {
            assert!(rewrite_automatic_error(own).is_none(), "{}", String::from_utf8_lossy(own));
        }
    }
}
