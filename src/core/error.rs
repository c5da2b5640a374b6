//! The core's one error type, its one accumulator and its one name lookup.
//!
//! The pipeline itself never fails once its inputs are validated: an
//! animation that cannot be corrected is a result (`status: "unresolved"`),
//! not an error. Errors are for inputs that break the contract, and every one
//! names the JSON path of the offending field so a person can fix it.
//!
//! `Errors` gathers the field errors of one input, on the JSON side and
//! the gRPC side alike. [`NameIndex`] is the lookup behind every name a
//! request refers to (joints, limbs, arms, DOFs): it reports duplicates and,
//! for an unknown name, the closest valid ones ([`did_you_mean`]).

use std::collections::HashMap;
use std::fmt;

/// One broken rule at one place of the input.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldError {
    /// JSON path of the field, e.g. `keyframes[2].pose.r_elbow`.
    pub path: String,
    /// What is wrong and what would be right, for a person to act on.
    pub reason: String,
}

impl FieldError {
    /// A field error at `path`.
    pub fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { path: path.into(), reason: reason.into() }
    }
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.reason)
    }
}

/// Errors of the planning core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The input breaks the contract (HTTP 422): each entry names a field.
    #[error("invalid input: {}", join(.0))]
    Invalid(Vec<FieldError>),
}

impl Error {
    /// A single-field validation error.
    pub fn field(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid(vec![FieldError::new(path, reason)])
    }

    /// The field errors, for rendering.
    pub fn field_errors(&self) -> &[FieldError] {
        match self {
            Error::Invalid(v) => v,
        }
    }
}

fn join(errors: &[FieldError]) -> String {
    let shown: Vec<String> = errors.iter().take(5).map(|e| e.to_string()).collect();
    let mut s = shown.join("; ");
    if errors.len() > 5 {
        s.push_str(&format!("; and {} more", errors.len() - 5));
    }
    s
}

/// At most this many field errors are reported for one input.
pub const MAX_REPORTED_ERRORS: usize = 50;

/// The reason given for a NaN or infinite number, wherever it is found:
/// NaN text in JSON and a NaN double over gRPC read the same.
pub const NOT_FINITE: &str = "NaN and infinite numbers are not allowed: every number must be finite";

/// Collects field errors while validating, so one response lists them all.
#[derive(Debug, Default)]
pub(crate) struct Errors(pub Vec<FieldError>);

impl Errors {
    /// Records a broken rule at `path`.
    pub fn push(&mut self, path: impl Into<String>, reason: impl Into<String>) {
        // Cap the list: a 10 000-element array of NaNs must not produce a
        // 10 000-entry error body.
        if self.0.len() < MAX_REPORTED_ERRORS {
            self.0.push(FieldError::new(path, reason));
        }
    }

    /// How many errors are recorded (to tell whether a step added any).
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// `Ok(())` when nothing was recorded, else every error.
    ///
    /// # Errors
    /// [`Error::Invalid`] with the recorded errors.
    pub fn finish(self) -> Result<(), Error> {
        self.finish_with(())
    }

    /// `value` when nothing was recorded, else every error.
    ///
    /// # Errors
    /// [`Error::Invalid`] with the recorded errors.
    pub fn finish_with<T>(self, value: T) -> Result<T, Error> {
        if self.0.is_empty() {
            Ok(value)
        } else {
            Err(Error::Invalid(self.0))
        }
    }

    /// Stops a validation early: `Err` with everything so far, if anything.
    ///
    /// # Errors
    /// [`Error::Invalid`] with the recorded errors.
    pub fn check(&mut self) -> Result<(), Error> {
        std::mem::take(self).finish()
    }

    /// Checks a number is finite, recording an error otherwise.
    pub fn finite(&mut self, path: impl FnOnce() -> String, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.push(path(), format!("must be a finite number, got {v}"));
            false
        }
    }
}

// ---------------------------------------------------------------------------
// Names
// ---------------------------------------------------------------------------

/// The names of one kind of thing (joints, limbs, arms…) in declared order,
/// with their indices: the one lookup behind every reference by name.
#[derive(Debug, Clone)]
pub struct NameIndex {
    kind: &'static str,
    names: Vec<String>,
    index: HashMap<String, usize>,
}

impl NameIndex {
    /// An empty index of things called `kind` in messages (`"joint"`).
    pub fn new(kind: &'static str) -> Self {
        Self { kind, names: Vec::new(), index: HashMap::new() }
    }

    /// Adds the next name (its index is the count so far).
    ///
    /// # Errors
    /// The index of the earlier entry of the same name; the new one is not
    /// added, so lookups find the first.
    pub fn insert(&mut self, name: &str) -> Result<usize, usize> {
        if let Some(&earlier) = self.index.get(name) {
            return Err(earlier);
        }
        let i = self.names.len();
        self.names.push(name.to_string());
        self.index.insert(name.to_string(), i);
        Ok(i)
    }

    /// Adds the next name, recording a duplicate at `path`.
    pub(crate) fn register(&mut self, e: &mut Errors, path: impl Into<String>, name: &str) {
        if self.insert(name).is_err() {
            e.push(path, format!("duplicate {} name '{name}'", self.kind));
        }
    }

    /// The index of `name`.
    pub fn get(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The index of `name`, recording an unknown name (with the closest
    /// valid ones) at `path`.
    pub(crate) fn resolve(&self, e: &mut Errors, path: impl Into<String>, name: &str) -> Option<usize> {
        let found = self.get(name);
        if found.is_none() {
            e.push(path, self.unknown(name));
        }
        found
    }

    /// `unknown joint 'r_sholder'; did you mean 'r_shoulder'?`
    pub fn unknown(&self, name: &str) -> String {
        format!("unknown {} '{name}'{}", self.kind, self.suggestion(name))
    }

    /// `; did you mean 'r_shoulder'?`, or nothing when no name is close.
    pub fn suggestion(&self, name: &str) -> String {
        did_you_mean(name, self.names())
    }

    /// The names, in declared order.
    pub fn names(&self) -> impl Iterator<Item = &str> + '_ {
        self.names.iter().map(String::as_str)
    }

    /// How many names.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// At most this many names are suggested for one unknown name: more is a
/// list to read, not a hint.
const MAX_SUGGESTIONS: usize = 3;

/// `; did you mean 'a'?` (or `'a' or 'b'`) naming the valid names closest
/// to `name`, or an empty string when none is close enough to be a typo.
pub fn did_you_mean<'a>(name: &str, valid: impl IntoIterator<Item = &'a str>) -> String {
    let close = closest(name, valid);
    match close.as_slice() {
        [] => String::new(),
        [one] => format!("; did you mean '{one}'?"),
        many => {
            let quoted: Vec<String> = many.iter().map(|n| format!("'{n}'")).collect();
            format!("; did you mean {}?", quoted.join(" or "))
        }
    }
}

/// The valid names at the smallest edit distance from `name`, in the
/// order given, if that distance is small enough for a typo (see
/// `typo_budget`); at most `MAX_SUGGESTIONS`.
pub fn closest<'a>(name: &str, valid: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    let budget = typo_budget(name);
    let mut best = usize::MAX;
    let mut out = Vec::new();
    for candidate in valid {
        let d = edit_distance(&name.to_lowercase(), &candidate.to_lowercase());
        if d > budget || d > best {
            continue;
        }
        if d < best {
            best = d;
            out.clear();
        }
        out.push(candidate);
    }
    out.truncate(MAX_SUGGESTIONS);
    out
}

/// Edits that still count as a typo of a name of this length: one per
/// three characters, at least one. `r_sholder` (9) may be 3 edits off
/// `r_shoulder`; `giant` (5) is not a typo of `adult-50th`.
fn typo_budget(name: &str) -> usize {
    (name.chars().count() / 3).max(1)
}

/// Optimal-string-alignment distance: insertions, deletions, substitutions
/// and swaps of two neighbours (`r_sohulder`) each cost one.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    // Three rows of the dynamic programme: two back, one back, current.
    let mut two_back: Vec<usize> = vec![0; b.len() + 1];
    let mut one_back: Vec<usize> = (0..=b.len()).collect();
    let mut row = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        row[0] = i;
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            row[j] = (one_back[j] + 1).min(row[j - 1] + 1).min(one_back[j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                row[j] = row[j].min(two_back[j - 2] + 1);
            }
        }
        std::mem::swap(&mut two_back, &mut one_back);
        std::mem::swap(&mut one_back, &mut row);
    }
    one_back[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distances() {
        assert_eq!(edit_distance("", ""), 0);
        assert_eq!(edit_distance("abc", ""), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("r_sholder", "r_shoulder"), 1);
        assert_eq!(edit_distance("r_sohulder", "r_shoulder"), 1, "a swap is one edit");
        assert_eq!(edit_distance("r_shoulder", "l_shoulder"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn suggestions_are_the_closest_names_only() {
        let joints = ["thorax", "r_shoulder", "l_shoulder", "r_elbow"];
        assert_eq!(did_you_mean("r_sholder", joints), "; did you mean 'r_shoulder'?");
        assert_eq!(did_you_mean("R_ELBOW", joints), "; did you mean 'r_elbow'?", "case is no edit");
        assert_eq!(did_you_mean("x_shoulder", joints), "; did you mean 'r_shoulder' or 'l_shoulder'?");
        assert_eq!(did_you_mean("r_knuckle", joints), "", "nothing close: no guess");
        assert_eq!(did_you_mean("giant", ["adult-50th"]), "");
        assert_eq!(did_you_mean("adult-50", ["adult-50th"]), "; did you mean 'adult-50th'?");
    }

    #[test]
    fn name_index_reports_duplicates_and_unknown_names() {
        let mut names = NameIndex::new("limb");
        let mut e = Errors::default();
        names.register(&mut e, "limbs[0].name", "forearm");
        names.register(&mut e, "limbs[1].name", "hand");
        names.register(&mut e, "limbs[2].name", "forearm");
        assert_eq!(e.0, [FieldError::new("limbs[2].name", "duplicate limb name 'forearm'")]);
        assert_eq!(names.len(), 2);
        assert_eq!(names.get("hand"), Some(1));
        let mut e = Errors::default();
        assert_eq!(names.resolve(&mut e, "arms[0].lower", "forarm"), None);
        assert_eq!(e.0, [FieldError::new("arms[0].lower", "unknown limb 'forarm'; did you mean 'forearm'?")]);
    }

    #[test]
    fn errors_finish_with_a_value_or_every_error() {
        let e = Errors::default();
        assert_eq!(e.finish_with(7), Ok(7));
        let mut e = Errors::default();
        e.push("a", "b");
        assert!(e.check().is_err());
        assert!(e.0.is_empty(), "check hands the errors over");
    }
}
