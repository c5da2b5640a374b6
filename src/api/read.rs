//! Reading a plan request with every mistake in one answer: where the whole
//! request does not read, each top-level field is read on its own
//! ([`request::sections`]) and the fields that read are checked as
//! [`Engine::prepare`] checks them, so a wrong option does not hide a wrong
//! keyframe time (docs/contract.md §6, "Every mistake in one answer").

use super::request::scan::Scanned;
use super::request::sections::plan_sections;
use super::validate::merged;
use super::*;

impl Engine {
    /// Reads a plan request body (see [`Engine::parse`]), with what the
    /// first pass learnt of the answer's size.
    ///
    /// # Errors
    /// As [`Engine::parse`]; a 422 lists the first shape mistake of every
    /// field that does not read, and every broken rule of those that do.
    pub fn parse_plan(&self, body: &[u8]) -> Result<(PlanRequest, Scanned), Problem> {
        request::parse_json_within(body, &self.limits).map_err(|first| self.every_mistake(body, first))
    }

    /// Reads one batch element (see [`request::parse_item`]) as
    /// [`Engine::parse_plan`] reads a body.
    ///
    /// # Errors
    /// As [`Engine::parse_plan`], paths relative to the element.
    pub fn parse_plan_item(&self, item: &[u8]) -> Result<PlanRequest, Problem> {
        request::parse_item(item).map_err(|first| self.every_mistake(item, first))
    }

    /// The answer to `body`, a plan request whose reading failed with
    /// `first`: that mistake, the first of each other field that does not
    /// read, and the broken rules of the fields that do. Not a 422 (the
    /// body is not JSON), or not an object: `first` alone.
    pub(super) fn every_mistake(&self, body: &[u8], first: Problem) -> Problem {
        if first.status != 422 {
            return first;
        }
        let Some(read) = plan_sections(body) else { return first };
        let mut all = vec![first, Problem::invalid(read.errors)];
        // With the convention unknown, no number's unit is.
        if !read.broken.convention {
            if let Err(p) = self.prepare_read(read.request, Instant::now(), read.broken) {
                if p.status == 422 {
                    all.push(p);
                }
            }
        }
        merged(all)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paths(body: &str) -> Vec<String> {
        let engine = Engine::default();
        let p = match engine.parse_plan(body.as_bytes()) {
            // Read whole: the rules are checked as a plan checks them.
            Ok((req, _)) => engine.scene(req, Instant::now()).map(|_| ()).expect_err(body),
            Err(p) => p,
        };
        assert_eq!(p.status, 422, "{p:?}");
        p.errors.into_iter().map(|e| e.path).collect()
    }

    const KF: &str = r#""keyframes":[{"time":0,"pose":{"r_elbow":[0,0]}},{"time":-1,"pose":{"r_elbow":[30,80]}}]"#;

    #[test]
    fn a_wrong_option_does_not_hide_a_wrong_keyframe_time() {
        assert_eq!(paths(&format!(r#"{{{KF},"options":{{"frames":-3}}}}"#)), ["options.frames", "keyframes[1].time"]);
        assert_eq!(
            paths(&format!(r#"{{{KF},"options":{{"clearance":"x"}}}}"#)),
            ["options.clearance", "keyframes[1].time"]
        );
        // An unknown option, an unknown field, an obstacle of the wrong shape.
        assert_eq!(
            paths(&format!(
                r#"{{{KF},"options":{{"bogus":1}},"obstacles":[{{"id":"a","shape":{{"type":"cube"}},"position":[0,0,0]}}]}}"#
            )),
            ["options.bogus", "obstacles[0].shape.type", "keyframes[1].time"]
        );
        assert_eq!(
            paths(&format!(r#"{{{KF},"extra":1,"options":{{"frames":1}}}}"#)),
            ["extra", "options.frames", "keyframes[1].time"]
        );
    }

    #[test]
    fn rules_that_depend_on_a_field_that_did_not_read_are_not_checked() {
        // Options that did not read may have asked for clamping: an angle
        // past a limit is not called a mistake then.
        let past = r#""keyframes":[{"time":0,"pose":{"r_elbow":[0,0]}},{"time":1,"pose":{"r_elbow":[400,80]}}]"#;
        assert_eq!(paths(&format!(r#"{{{past},"options":{{"frames":"x"}}}}"#)), ["options.frames"]);
        assert_eq!(paths(&format!(r#"{{{past}}}"#)), ["keyframes[1].pose.r_elbow[0]"]);
        // An inline skeleton that did not read: no pose is checked.
        assert_eq!(paths(&format!(r#"{{{KF},"skeleton":{{"joints":5}}}}"#)), ["skeleton.joints"]);
        // A convention that did not read: no number is checked.
        assert_eq!(paths(&format!(r#"{{{KF},"convention":"metric"}}"#)), ["convention"]);
        // Keyframes that did not read, with a wrong option beside them.
        assert_eq!(
            paths(r#"{"keyframes":[{"time":"x","pose":{}}],"options":{"caution":2}}"#),
            ["keyframes[0].time", "options.caution"]
        );
    }

    #[test]
    fn every_broken_rule_of_the_fields_that_read_is_listed_together() {
        let body = format!(
            r#"{{{KF},"options":{{"caution":2,"frames":1}},"obstacles":[{{"id":"a","shape":{{"type":"sphere","radius":-1}},"position":[0,0,0]}}]}}"#
        );
        let p = Engine::default().plan_bytes(body.as_bytes()).unwrap_err();
        let paths: Vec<&str> = p.errors.iter().map(|e| e.path.as_str()).collect();
        assert_eq!(
            paths,
            ["options.frames", "options.caution", "keyframes[1].time", "obstacles[0].shape.radius"],
            "{p:?}"
        );
    }
}
