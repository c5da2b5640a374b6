//! The first pass over a body: syntax, and the rules of the contract that
//! hold for every JSON object and array whatever its type, checked over the
//! raw bytes before anything is materialised.
//!
//! - **Duplicate keys.** A key may appear once in an object, in every
//!   object of a request (a pose map included): JSON leaves duplicates
//!   undefined, and a reader that keeps the last one would silently drop
//!   the first.
//! - **`null`.** Only where the schema says nullable: a joint's `parent`
//!   (`skeleton.joints[i].parent`). Anywhere else a `null` is a 422, not
//!   "absent": an optional field is left out to take its default.
//! - **Sizes.** Every array is counted while it is read and none is kept:
//!   one named by the limits (`keyframes`, `requests`, `obstacles`,
//!   `joints`, `limbs`, `arms`, `points`, `vertices`, `indices`, and a
//!   BVH import's `times`, as keyframes) may hold
//!   at most its limit, any other at most [`MAX_OTHER_ARRAY`]; an object
//!   holds at most [`max_members`] members. So the typed reading that follows
//!   never builds more than the limits allow, whatever the body holds
//!   (docs/service.md "Memory").
//!
//! The pass also notes what the answer will hold (the `frames` and
//! `include_frames` options of the body, or of each batch item) so the
//! service can bound an answer's size before computing it.
//!
//! Breaking a rule does not stop the pass: the whole body is still read, so
//! a syntax error anywhere stays a 400; otherwise every broken rule (up to
//! [`MAX_REPORTED_ERRORS`]) is a 422 entry with its path.

use crate::core::error::{FieldError, MAX_REPORTED_ERRORS};
use crate::core::limits::Limits;
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashSet};
use std::fmt;

/// Elements of an array the limits do not name (an angle list, a
/// coordinate triple, a quaternion): far more than any field of the
/// contract holds.
pub const MAX_OTHER_ARRAY: usize = 64;

/// Members of any one object: one per joint in a pose map (the largest
/// object of the contract), and never fewer than [`MAX_OTHER_ARRAY`].
pub fn max_members(limits: &Limits) -> usize {
    limits.max_joints.max(MAX_OTHER_ARRAY)
}

/// The type of a JSON value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsonType {
    /// `null`.
    Null,
    /// `true` or `false`.
    Boolean,
    /// A number.
    Number,
    /// A string.
    String,
    /// An array.
    Array,
    /// An object.
    Object,
}

impl JsonType {
    /// The type of a parsed value.
    pub fn of(v: &serde_json::Value) -> Self {
        use serde_json::Value as V;
        match v {
            V::Null => Self::Null,
            V::Bool(_) => Self::Boolean,
            V::Number(_) => Self::Number,
            V::String(_) => Self::String,
            V::Array(_) => Self::Array,
            V::Object(_) => Self::Object,
        }
    }

    /// For messages: `an array`, `null`.
    pub fn described(self) -> &'static str {
        match self {
            Self::Null => "null",
            Self::Boolean => "a boolean",
            Self::Number => "a number",
            Self::String => "a string",
            Self::Array => "an array",
            Self::Object => "an object",
        }
    }
}

/// What the answer to a plan request will hold, as far as its size goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AnswerShape {
    /// `options.frames` when given as a non-negative integer.
    pub frames: Option<u64>,
    /// `options.include_frames` when given.
    pub include_frames: Option<bool>,
}

/// What the pass learnt about a body that follows every rule.
#[derive(Debug, Clone, Default)]
pub struct Scanned {
    /// The root value's type.
    pub root: Option<JsonType>,
    /// The body's own options (a plan request).
    pub body: AnswerShape,
    /// Each batch item's options, by index in `requests`.
    pub items: BTreeMap<usize, AnswerShape>,
}

/// Where a value is: the chain of keys and indices from the root.
#[derive(Clone, Copy)]
struct Node<'a> {
    parent: Option<&'a Node<'a>>,
    seg: Seg<'a>,
}

#[derive(Clone, Copy)]
enum Seg<'a> {
    Root,
    Key(&'a str),
    Index(usize),
}

impl Node<'_> {
    /// The JSON path, as the typed reading prints it (`keyframes[0].pose.a`, `$` for the root).
    fn path(&self) -> String {
        let mut segs = Vec::new();
        let mut n = Some(self);
        while let Some(node) = n {
            segs.push(node.seg);
            n = node.parent;
        }
        let mut out = String::new();
        for seg in segs.iter().rev() {
            match seg {
                Seg::Root => {}
                Seg::Key(k) => {
                    if !out.is_empty() {
                        out.push('.');
                    }
                    out.push_str(k);
                }
                Seg::Index(i) => out.push_str(&format!("[{i}]")),
            }
        }
        if out.is_empty() {
            "$".into()
        } else {
            out
        }
    }

    fn key(&self) -> Option<&str> {
        match self.seg {
            Seg::Key(k) => Some(k),
            _ => None,
        }
    }

    fn up(&self) -> Option<&Node<'_>> {
        self.parent
    }

    /// `skeleton.joints[i].parent` (in a plan, a mobility request or a batch
    /// item), and the root, which is then refused as not an object.
    fn nullable(&self) -> bool {
        matches!(self.seg, Seg::Root)
            || self.key() == Some("parent")
                && self
                    .up()
                    .is_some_and(|o| matches!(o.seg, Seg::Index(_)) && o.up().and_then(Node::key) == Some("joints"))
    }

    /// The answer shape this value's options belong to: `Some(None)` for
    /// the body itself, `Some(Some(i))` for batch item `i`, when this is a
    /// member of `options` of one of them.
    fn options_owner(&self) -> Option<Option<usize>> {
        let options = self.up()?;
        if options.key() != Some("options") {
            return None;
        }
        let owner = options.up()?;
        match owner.seg {
            Seg::Root => Some(None),
            Seg::Index(i) => {
                let array = owner.up()?;
                (array.key() == Some("requests") && array.up().is_some_and(|r| matches!(r.seg, Seg::Root)))
                    .then_some(Some(i))
            }
            Seg::Key(_) => None,
        }
    }
}

/// What the pass gathers.
struct State<'l> {
    limits: &'l Limits,
    errors: RefCell<Vec<FieldError>>,
    scanned: RefCell<Scanned>,
}

impl State<'_> {
    fn fail(&self, path: String, reason: String) {
        let mut e = self.errors.borrow_mut();
        if e.len() < MAX_REPORTED_ERRORS {
            e.push(FieldError::new(path, reason));
        }
    }

    /// The most elements the array at `node` may hold, and how its limit names them.
    fn array_limit(&self, node: &Node<'_>) -> (usize, &'static str) {
        let l = self.limits;
        match node.key() {
            Some("requests") => (l.max_batch, "requests"),
            Some("keyframes") => (l.max_keyframes, "keyframes"),
            // A BVH import's times: one keyframe each.
            Some("times") => (l.max_keyframes, "times (one keyframe each)"),
            Some("obstacles") => (l.max_obstacles, "obstacles"),
            Some("joints") => (l.max_joints, "joints"),
            Some("limbs") => (l.max_limbs, "limbs"),
            Some("arms") => (l.max_arms, "arms"),
            Some("points") | Some("vertices") => (l.max_mesh_vertices, "vertices"),
            Some("indices") => (l.max_mesh_triangles, "triangles"),
            _ => (MAX_OTHER_ARRAY, "elements"),
        }
    }

    fn note(&self, node: &Node<'_>, frames: Option<u64>, include: Option<bool>) {
        let Some(owner) = node.options_owner() else { return };
        let mut s = self.scanned.borrow_mut();
        let shape = match owner {
            None => &mut s.body,
            Some(i) => s.items.entry(i).or_default(),
        };
        match node.key() {
            Some("frames") => shape.frames = frames,
            Some("include_frames") => shape.include_frames = include,
            _ => {}
        }
    }
}

/// Reads the value at `node`, checking the rules.
struct Scan<'s, 'l, 'n> {
    state: &'s State<'l>,
    node: &'n Node<'n>,
}

impl<'de> DeserializeSeed<'de> for Scan<'_, '_, '_> {
    type Value = JsonType;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<JsonType, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Scan<'_, '_, '_> {
    type Value = JsonType;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any JSON value")
    }

    fn visit_unit<E>(self) -> Result<JsonType, E> {
        if !self.node.nullable() {
            let reason = if self.node.key().is_some() {
                "null is not allowed here: leave the field out to take its default"
            } else {
                "null is not allowed here"
            };
            self.state.fail(self.node.path(), reason.into());
        }
        Ok(JsonType::Null)
    }

    fn visit_bool<E>(self, v: bool) -> Result<JsonType, E> {
        self.state.note(self.node, None, Some(v));
        Ok(JsonType::Boolean)
    }

    fn visit_i64<E>(self, _: i64) -> Result<JsonType, E> {
        Ok(JsonType::Number)
    }

    fn visit_u64<E>(self, v: u64) -> Result<JsonType, E> {
        self.state.note(self.node, Some(v), None);
        Ok(JsonType::Number)
    }

    fn visit_f64<E>(self, _: f64) -> Result<JsonType, E> {
        Ok(JsonType::Number)
    }

    fn visit_str<E>(self, _: &str) -> Result<JsonType, E> {
        Ok(JsonType::String)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<JsonType, A::Error> {
        let mut n = 0;
        loop {
            let node = Node { parent: Some(self.node), seg: Seg::Index(n) };
            if seq.next_element_seed(Scan { state: self.state, node: &node })?.is_none() {
                break;
            }
            n += 1;
        }
        let (max, what) = self.state.array_limit(self.node);
        if n > max {
            self.state.fail(self.node.path(), format!("{n} {what}; the limit is {max}"));
        }
        Ok(JsonType::Array)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<JsonType, A::Error> {
        let max = max_members(self.state.limits);
        let mut seen: HashSet<Cow<'de, str>> = HashSet::new();
        let mut n = 0usize;
        while let Some(Key(key)) = map.next_key::<Key<'de>>()? {
            n += 1;
            let node = Node { parent: Some(self.node), seg: Seg::Key(&key) };
            if n <= max && seen.contains(&key) {
                self.state
                    .fail(node.path(), format!("duplicate key `{key}`: each key may appear only once in an object"));
            }
            map.next_value_seed(Scan { state: self.state, node: &node })?;
            if n <= max {
                seen.insert(key);
            }
        }
        if n > max {
            self.state.fail(self.node.path(), format!("{n} members; an object here has at most {max}"));
        }
        Ok(JsonType::Object)
    }
}

/// An object key, borrowed from the body when it has no escapes.
struct Key<'de>(Cow<'de, str>);

impl<'de> de::Deserialize<'de> for Key<'de> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl<'de> Visitor<'de> for KeyVisitor {
            type Value = Key<'de>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object key")
            }

            fn visit_borrowed_str<E>(self, v: &'de str) -> Result<Key<'de>, E> {
                Ok(Key(Cow::Borrowed(v)))
            }

            fn visit_str<E>(self, v: &str) -> Result<Key<'de>, E> {
                Ok(Key(Cow::Owned(v.to_string())))
            }
        }
        d.deserialize_str(KeyVisitor)
    }
}

/// The root of a scan: reads one value from `d` under `limits`.
pub(super) struct Root<'l> {
    state: State<'l>,
}

impl<'l> Root<'l> {
    pub(super) fn new(limits: &'l Limits) -> Self {
        Self { state: State { limits, errors: RefCell::default(), scanned: RefCell::default() } }
    }

    /// Reads the root value; errors are serde's (syntax), not the rules'.
    pub(super) fn read<'de, D: Deserializer<'de>>(&self, d: D) -> Result<JsonType, D::Error> {
        let root = Node { parent: None, seg: Seg::Root };
        Scan { state: &self.state, node: &root }.deserialize(d)
    }

    /// The rules broken, in the order met, and what was learnt.
    pub(super) fn finish(self, root: JsonType) -> (Vec<FieldError>, Scanned) {
        let mut scanned = self.state.scanned.into_inner();
        scanned.root = Some(root);
        (self.state.errors.into_inner(), scanned)
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse::check_syntax;
    use super::*;

    /// The `(path, reason)` of every rule a body breaks.
    fn broken(body: &str, limits: &Limits) -> Vec<(String, String)> {
        match check_syntax(body.as_bytes(), limits) {
            Ok(_) => Vec::new(),
            Err(p) => {
                assert_eq!(p.status, 422, "{p:?}");
                p.errors.into_iter().map(|e| (e.path, e.reason)).collect()
            }
        }
    }

    fn paths(body: &str) -> Vec<String> {
        broken(body, &Limits::default()).into_iter().map(|(p, _)| p).collect()
    }

    #[test]
    fn a_duplicate_key_is_named_with_its_path_in_any_object() {
        let got = broken(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1,0],"r_elbow":[2,0]}}]}"#, &Limits::default());
        assert_eq!(
            got,
            [(
                "keyframes[0].pose.r_elbow".to_string(),
                "duplicate key `r_elbow`: each key may appear only once in an object".to_string()
            )]
        );
        assert_eq!(paths(r#"{"keyframes":[],"keyframes":[]}"#), ["keyframes"]);
        assert_eq!(paths(r#"{"requests":[{"options":{"frames":3,"frames":4}}]}"#), ["requests[0].options.frames"]);
        // An escaped key is the same key.
        assert_eq!(paths(r#"{"a":1,"\u0061":2}"#), ["a"]);
        assert!(paths(r#"{"a":{"b":1},"b":{"a":1}}"#).is_empty(), "the same key in different objects is fine");
    }

    #[test]
    fn null_only_for_a_joints_parent() {
        assert_eq!(
            broken(r#"{"skeleton":null,"options":{"include_candidates":null}}"#, &Limits::default()),
            [
                (
                    "skeleton".to_string(),
                    "null is not allowed here: leave the field out to take its default".to_string()
                ),
                (
                    "options.include_candidates".to_string(),
                    "null is not allowed here: leave the field out to take its default".to_string()
                ),
            ]
        );
        assert_eq!(paths(r#"{"obstacles":[{"rotation":null}],"x":[1,null]}"#), ["obstacles[0].rotation", "x[1]"]);
        assert!(paths(r#"{"skeleton":{"joints":[{"parent":null}]}}"#).is_empty());
        assert!(paths(r#"{"requests":[{"skeleton":{"joints":[{"name":"a","parent":null}]}}]}"#).is_empty());
        assert_eq!(
            paths(r#"{"skeleton":{"parent":null,"arms":[{"parent":null}]}}"#),
            ["skeleton.parent", "skeleton.arms[0].parent"]
        );
        assert!(paths("null").is_empty(), "the root is refused as not an object instead");
    }

    #[test]
    fn arrays_are_counted_against_their_limits() {
        let limits = Limits { max_keyframes: 3, max_batch: 2, max_mesh_vertices: 4, ..Limits::default() };
        let kf = |n: usize| format!("[{}]", vec!["{}"; n].join(","));
        assert!(broken(&format!(r#"{{"keyframes":{}}}"#, kf(3)), &limits).is_empty());
        assert_eq!(
            broken(&format!(r#"{{"keyframes":{}}}"#, kf(4)), &limits),
            [("keyframes".to_string(), "4 keyframes; the limit is 3".to_string())]
        );
        assert_eq!(
            broken(&format!(r#"{{"requests":[{{"keyframes":{}}},{{}},{{}}]}}"#, kf(5)), &limits),
            [
                ("requests[0].keyframes".to_string(), "5 keyframes; the limit is 3".to_string()),
                ("requests".to_string(), "3 requests; the limit is 2".to_string()),
            ]
        );
        let points = format!("[{}]", ["[0,0,0]"; 5].join(","));
        assert_eq!(
            broken(&format!(r#"{{"obstacles":[{{"shape":{{"points":{points}}}}}]}}"#), &limits),
            [("obstacles[0].shape.points".to_string(), "5 vertices; the limit is 4".to_string())]
        );
        let long = format!("[{}]", vec!["0"; MAX_OTHER_ARRAY + 1].join(","));
        assert_eq!(
            broken(&format!(r#"{{"keyframes":[{{"pose":{{"a":{long}}}}}]}}"#), &limits),
            [(
                "keyframes[0].pose.a".to_string(),
                format!("{} elements; the limit is {MAX_OTHER_ARRAY}", MAX_OTHER_ARRAY + 1)
            )]
        );
        let members: Vec<String> = (0..=max_members(&limits)).map(|i| format!(r#""j{i}":[0]"#)).collect();
        assert_eq!(
            broken(&format!(r#"{{"pose":{{{}}}}}"#, members.join(",")), &limits),
            [(
                "pose".to_string(),
                format!("{} members; an object here has at most {}", members.len(), members.len() - 1)
            )]
        );
    }

    #[test]
    fn a_syntax_error_anywhere_wins_over_the_rules() {
        let p = check_syntax(br#"{"a":null,"a":1,"b":[1,]}"#, &Limits::default()).unwrap_err();
        assert_eq!(p.status, 400, "{p:?}");
    }

    #[test]
    fn the_answer_shape_is_noted_for_the_body_and_each_item() {
        let s = check_syntax(br#"{"options":{"frames":900,"include_frames":true}}"#, &Limits::default()).unwrap();
        assert_eq!(s.body, AnswerShape { frames: Some(900), include_frames: Some(true) });
        let s = check_syntax(
            br#"{"requests":[{"options":{"include_frames":true}},{},{"options":{"frames":7}}],"x":{"options":{"frames":1}}}"#,
            &Limits::default(),
        )
        .unwrap();
        assert_eq!(s.body, AnswerShape::default());
        assert_eq!(s.items.len(), 2);
        assert_eq!(s.items[&0], AnswerShape { frames: None, include_frames: Some(true) });
        assert_eq!(s.items[&2], AnswerShape { frames: Some(7), include_frames: None });
    }
}
