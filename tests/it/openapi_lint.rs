//! A lint of openapi.yaml's schemas, which no JSON Schema validator catches:
//!
//! - every key of a schema object is an OpenAPI 3.1 Schema Object keyword
//!   (JSON Schema 2020-12 plus `discriminator`, `xml`, `externalDocs`,
//!   `example`) or an `x-` extension. A stray key is most often a
//!   description cut short by an unquoted comma in a YAML flow map:
//!   `{ description: Lower limit, degrees. }` is the description
//!   "Lower limit" and a key `degrees.`, and clients lose the unit.
//!   `nullable` (OpenAPI 3.0) is reported too.
//! - every numeric field (a number, an integer, an array of them such as a
//!   3-vector, a matrix) names its unit in its description, from the
//!   vocabulary of [`UNITS`] and [`UNIT_PHRASES`].
//!
//! Every schema is walked: `components.schemas`, and the inline schemas of
//! paths, webhooks and components (parameters, headers, request bodies,
//! responses), down through properties, items, allOf/oneOf/anyOf,
//! additionalProperties, prefixItems and the rest. Each offender is
//! listed with its JSON pointer into the document.

use serde_json::{Map, Value};

const OPENAPI_YAML: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"));

/// The keywords of an OpenAPI 3.1 Schema Object: JSON Schema 2020-12
/// (core, applicator, unevaluated, validation, meta-data, format, content)
/// and OpenAPI's own fixed fields. `x-` extensions are allowed besides.
const SCHEMA_KEYWORDS: &[&str] = &[
    // core
    "$schema",
    "$id",
    "$ref",
    "$anchor",
    "$dynamicRef",
    "$dynamicAnchor",
    "$vocabulary",
    "$comment",
    "$defs",
    // applicator
    "allOf",
    "anyOf",
    "oneOf",
    "not",
    "if",
    "then",
    "else",
    "dependentSchemas",
    "prefixItems",
    "items",
    "contains",
    "properties",
    "patternProperties",
    "additionalProperties",
    "propertyNames",
    // unevaluated
    "unevaluatedItems",
    "unevaluatedProperties",
    // validation
    "type",
    "enum",
    "const",
    "multipleOf",
    "maximum",
    "exclusiveMaximum",
    "minimum",
    "exclusiveMinimum",
    "maxLength",
    "minLength",
    "pattern",
    "maxItems",
    "minItems",
    "uniqueItems",
    "maxContains",
    "minContains",
    "maxProperties",
    "minProperties",
    "required",
    "dependentRequired",
    // meta-data
    "title",
    "description",
    "default",
    "deprecated",
    "readOnly",
    "writeOnly",
    "examples",
    // format and content
    "format",
    "contentEncoding",
    "contentMediaType",
    "contentSchema",
    // OpenAPI 3.1
    "discriminator",
    "xml",
    "externalDocs",
    "example",
];

/// Keywords whose value is one schema.
const ONE_SCHEMA: &[&str] = &[
    "items",
    "additionalProperties",
    "not",
    "if",
    "then",
    "else",
    "contains",
    "propertyNames",
    "unevaluatedItems",
    "unevaluatedProperties",
    "contentSchema",
];

/// Keywords whose value is an array of schemas.
const SCHEMA_LISTS: &[&str] = &["allOf", "anyOf", "oneOf", "prefixItems"];

/// Keywords whose value maps names (not keywords) to schemas.
const SCHEMA_MAPS: &[&str] = &["properties", "patternProperties", "$defs", "dependentSchemas"];

/// Words and symbols that name a unit, matched case-insensitively as whole
/// tokens of a description (`Lower limit, degrees.`, `kg·m² per rad²`,
/// `1/kg`, `**degrees**`); a token with `/` or `·` also matches by its
/// parts (`m/s`), and a leading number is ignored (`90°`, `10s`). The last
/// group is for numbers that have no physical unit and say so: counts,
/// indices, fractions, dimensionless weights and directions.
const UNITS: &[&str] = &[
    // length
    "m",
    "mm",
    "cm",
    "metre",
    "metres",
    "meter",
    "meters",
    // time
    "s",
    "ms",
    "second",
    "seconds",
    "millisecond",
    "milliseconds",
    // angle
    "°",
    "deg",
    "degree",
    "degrees",
    "rad",
    "radian",
    "radians",
    // mass, inertia, mobility (inverse mass)
    "kg",
    "kilogram",
    "kilograms",
    "kg·m²",
    "1/kg",
    // frequency, size
    "hz",
    "byte",
    "bytes",
    // no physical unit, said explicitly
    "dimensionless",
    "unitless",
    "count",
    "index",
    "indices",
    "fraction",
    "ratio",
];

/// Phrases (token sequences) that say what a unit-less number is: a count
/// (`number of`), a direction or rotation (`unit vector`, `unit
/// quaternion`), a code from a registry (`status code`).
const UNIT_PHRASES: &[&[&str]] =
    &[&["number", "of"], &["unit", "vector"], &["unit", "vectors"], &["unit", "quaternion"], &["status", "code"]];

/// Beyond this depth of `$ref`s and nesting, a schema is taken as not numeric
/// (guards against reference cycles).
const MAX_DEPTH: usize = 32;

/// The lowercase tokens of a description: runs of letters, digits and the
/// characters of unit symbols, without surrounding apostrophes (so `joint's`
/// stays one token and is not the unit `s`).
fn tokens(text: &str) -> Vec<String> {
    text.split(|c: char| !(c.is_alphanumeric() || "·²³/°'⁻¹".contains(c)))
        .map(|t| t.trim_matches('\'').to_lowercase())
        .filter(|t| !t.is_empty())
        .collect()
}

/// Whether `text` names a unit of [`UNITS`] or a phrase of [`UNIT_PHRASES`].
fn names_unit(text: &str) -> bool {
    let tokens = tokens(text);
    let is_unit = |t: &str| UNITS.contains(&t);
    let token_names_unit = |t: &String| {
        let without_number = t.trim_start_matches(|c: char| c.is_ascii_digit() || c == '.');
        is_unit(t) || is_unit(without_number) || t.split(['/', '·']).any(is_unit)
    };
    tokens.iter().any(token_names_unit)
        || UNIT_PHRASES
            .iter()
            .any(|phrase| tokens.windows(phrase.len()).any(|w| w.iter().zip(*phrase).all(|(a, b)| a == b)))
}

/// Appends one reference token to a JSON pointer (RFC 6901 escaping).
fn child(path: &str, key: &str) -> String {
    format!("{path}/{}", key.replace('~', "~0").replace('/', "~1"))
}

/// The entries of the object at `v[key]`, none when absent.
fn entries<'v>(v: &'v Value, key: &str) -> impl Iterator<Item = (&'v String, &'v Value)> {
    v.get(key).and_then(Value::as_object).into_iter().flatten()
}

fn description(v: &Value) -> Option<&str> {
    v.get("description").and_then(Value::as_str)
}

/// Where a schema sits.
#[derive(Clone, Copy)]
enum Role<'d> {
    /// The value of a named field (a component schema, a property, a map's
    /// values, a parameter, a header, a body): its unit is checked.
    /// `fallback` is a description that applies when it has none of its
    /// own (the map's, the parameter's, the header's).
    Field { fallback: Option<&'d str> },
    /// Part of another schema (array items, a oneOf branch): covered by
    /// the field it belongs to.
    Part,
}

struct Lint<'d> {
    doc: &'d Value,
    problems: Vec<String>,
}

impl<'d> Lint<'d> {
    /// Every problem of a whole OpenAPI document, each as `pointer: what`.
    fn document(doc: &'d Value) -> Vec<String> {
        let mut lint = Lint { doc, problems: Vec::new() };
        for (route, item) in entries(doc, "paths") {
            lint.path_item(item, &child("/paths", route));
        }
        for (name, item) in entries(doc, "webhooks") {
            lint.path_item(item, &child("/webhooks", name));
        }
        if let Some(components) = doc.get("components") {
            let at = |kind: &str, name: &str| child(&child("/components", kind), name);
            for (name, s) in entries(components, "schemas") {
                lint.schema(s, &at("schemas", name), Role::Field { fallback: None });
            }
            for (name, p) in entries(components, "parameters") {
                lint.parameter(p, &at("parameters", name));
            }
            for (name, h) in entries(components, "headers") {
                lint.parameter(h, &at("headers", name));
            }
            for (name, b) in entries(components, "requestBodies") {
                lint.body(b, &at("requestBodies", name));
            }
            for (name, r) in entries(components, "responses") {
                lint.body(r, &at("responses", name));
            }
            for (name, c) in entries(components, "callbacks") {
                lint.callback(c, &at("callbacks", name));
            }
            for (name, item) in entries(components, "pathItems") {
                lint.path_item(item, &at("pathItems", name));
            }
        }
        lint.problems
    }

    fn problem(&mut self, path: &str, what: impl std::fmt::Display) {
        self.problems.push(format!("{path}: {what}"));
    }

    /// The target of a local `$ref`.
    fn resolve(&self, reference: &Value) -> Option<&'d Value> {
        self.doc.pointer(reference.as_str()?.strip_prefix('#')?)
    }

    /// Reference Objects (`$ref` outside a schema) are linted where they point.
    fn is_reference(v: &Value) -> bool {
        v.get("$ref").is_some()
    }

    fn path_item(&mut self, item: &'d Value, path: &str) {
        if Self::is_reference(item) {
            return;
        }
        self.parameters(item, path);
        for method in ["get", "put", "post", "delete", "options", "head", "patch", "trace"] {
            if let Some(op) = item.get(method) {
                let at = child(path, method);
                self.parameters(op, &at);
                if let Some(body) = op.get("requestBody") {
                    self.body(body, &child(&at, "requestBody"));
                }
                for (status, response) in entries(op, "responses") {
                    self.body(response, &child(&child(&at, "responses"), status));
                }
                for (name, c) in entries(op, "callbacks") {
                    self.callback(c, &child(&child(&at, "callbacks"), name));
                }
            }
        }
    }

    fn parameters(&mut self, owner: &'d Value, path: &str) {
        let list = owner.get("parameters").and_then(Value::as_array).into_iter().flatten();
        for (i, p) in list.enumerate() {
            self.parameter(p, &child(&child(path, "parameters"), &i.to_string()));
        }
    }

    fn callback(&mut self, callback: &'d Value, path: &str) {
        if let Some(expressions) = callback.as_object().filter(|_| !Self::is_reference(callback)) {
            for (expression, item) in expressions {
                self.path_item(item, &child(path, expression));
            }
        }
    }

    /// A Parameter or Header Object: a `schema`, or `content`.
    fn parameter(&mut self, p: &'d Value, path: &str) {
        if Self::is_reference(p) {
            return;
        }
        if let Some(s) = p.get("schema") {
            self.schema(s, &child(path, "schema"), Role::Field { fallback: description(p) });
        }
        self.content(p, path);
    }

    /// A Request Body or Response Object: `headers` and `content`.
    fn body(&mut self, b: &'d Value, path: &str) {
        if Self::is_reference(b) {
            return;
        }
        for (name, h) in entries(b, "headers") {
            self.parameter(h, &child(&child(path, "headers"), name));
        }
        self.content(b, path);
    }

    /// The Media Type Objects of `owner.content`.
    fn content(&mut self, owner: &'d Value, path: &str) {
        for (media, m) in entries(owner, "content") {
            let at = child(&child(path, "content"), media);
            if let Some(s) = m.get("schema") {
                self.schema(s, &child(&at, "schema"), Role::Field { fallback: description(owner) });
            }
            for (property, encoding) in entries(m, "encoding") {
                for (name, h) in entries(encoding, "headers") {
                    let at = child(&child(&child(&child(&at, "encoding"), property), "headers"), name);
                    self.parameter(h, &at);
                }
            }
        }
    }

    fn schema(&mut self, s: &'d Value, path: &str, role: Role<'d>) {
        let map = match s {
            Value::Object(map) => map,
            Value::Bool(_) => return,
            other => return self.problem(path, format!("not a schema: {other}")),
        };
        for (key, value) in map {
            let at = child(path, key);
            if key == "nullable" {
                self.problem(&at, "`nullable` is OpenAPI 3.0, not 3.1: write `type: [T, 'null']`");
            } else if !key.starts_with("x-") && !SCHEMA_KEYWORDS.contains(&key.as_str()) {
                let hint = if value.is_null() { " (a description cut short by an unquoted comma?)" } else { "" };
                self.problem(&at, format!("`{key}` is not an OpenAPI 3.1 schema keyword{hint}"));
            }
            if key == "$ref" && self.resolve(value).is_none() {
                self.problem(&at, format!("{value} does not resolve in this document"));
            }
            self.children(map, key, value, &at);
        }
        if let Role::Field { fallback } = role {
            self.unit(s, path, fallback);
        }
    }

    /// Walks the subschemas of one keyword.
    fn children(&mut self, parent: &'d Map<String, Value>, key: &str, value: &'d Value, at: &str) {
        let map_values = Role::Field { fallback: parent.get("description").and_then(Value::as_str) };
        if ONE_SCHEMA.contains(&key) {
            if let (true, Some(list)) = (key == "items", value.as_array()) {
                self.problem(at, "`items` is one schema in 2020-12; a tuple is `prefixItems`");
                for (i, s) in list.iter().enumerate() {
                    self.schema(s, &child(at, &i.to_string()), Role::Part);
                }
            } else {
                let role = if key == "additionalProperties" { map_values } else { Role::Part };
                self.schema(value, at, role);
            }
        } else if SCHEMA_LISTS.contains(&key) {
            match value.as_array() {
                Some(list) => {
                    for (i, s) in list.iter().enumerate() {
                        self.schema(s, &child(at, &i.to_string()), Role::Part);
                    }
                }
                None => self.problem(at, format!("`{key}` must be an array of schemas")),
            }
        } else if SCHEMA_MAPS.contains(&key) {
            let role = match key {
                "properties" | "$defs" => Role::Field { fallback: None },
                "patternProperties" => map_values,
                _ => Role::Part,
            };
            match value.as_object() {
                Some(named) => {
                    for (name, s) in named {
                        self.schema(s, &child(at, name), role);
                    }
                }
                None => self.problem(at, format!("`{key}` must map names to schemas")),
            }
        }
    }

    /// A numeric field must name its unit.
    fn unit(&mut self, s: &'d Value, path: &str, fallback: Option<&'d str>) {
        if !self.numeric(s, 0) {
            return;
        }
        let text = self.description(s, 0).or(fallback);
        if text.is_some_and(names_unit) {
            return;
        }
        // A oneOf/anyOf whose numeric branches each name their own unit.
        let branches: Vec<&Value> = ["oneOf", "anyOf"]
            .iter()
            .filter_map(|k| s.get(*k).and_then(Value::as_array))
            .flatten()
            .filter(|b| self.numeric(b, 0))
            .collect();
        if !branches.is_empty() && branches.iter().all(|b| self.description(b, 0).is_some_and(names_unit)) {
            return;
        }
        let said = text.map_or_else(|| "no description".to_string(), |t| format!("description {t:?}"));
        self.problem(path, format!("a number without a unit: {said} names none"));
    }

    /// The description a client shows for a schema: its own, else that of
    /// what it refers to, else that of its items.
    fn description(&self, s: &'d Value, depth: usize) -> Option<&'d str> {
        if depth > MAX_DEPTH {
            return None;
        }
        description(s)
            .or_else(|| self.resolve(s.get("$ref")?).and_then(|t| self.description(t, depth + 1)))
            .or_else(|| self.description(s.get("items")?, depth + 1))
    }

    /// Whether a schema's values are numbers, or arrays (of arrays) of numbers.
    fn numeric(&self, s: &'d Value, depth: usize) -> bool {
        let Some(map) = s.as_object().filter(|_| depth <= MAX_DEPTH) else {
            return false;
        };
        let is_number_type = |t: &Value| matches!(t.as_str(), Some("number" | "integer"));
        let typed = map
            .get("type")
            .is_some_and(|t| is_number_type(t) || t.as_array().is_some_and(|a| a.iter().any(is_number_type)));
        let listed = map.get("const").is_some_and(Value::is_number)
            || map.get("enum").and_then(Value::as_array).is_some_and(|a| a.iter().any(Value::is_number));
        typed
            || listed
            || map.get("$ref").and_then(|r| self.resolve(r)).is_some_and(|t| self.numeric(t, depth + 1))
            || map.get("items").is_some_and(|i| self.numeric(i, depth + 1))
            || ["prefixItems", "oneOf", "anyOf", "allOf"]
                .iter()
                .filter_map(|k| map.get(*k).and_then(Value::as_array))
                .flatten()
                .any(|b| self.numeric(b, depth + 1))
    }
}

fn lint(yaml: &str) -> Vec<String> {
    let doc: Value = serde_norway::from_str(yaml).expect("valid YAML");
    Lint::document(&doc)
}

#[test]
fn openapi_yaml_schemas_use_only_keywords_and_name_their_units() {
    let problems = lint(OPENAPI_YAML);
    assert!(problems.is_empty(), "openapi.yaml: {} problem(s):\n{}", problems.len(), problems.join("\n"));
}

#[test]
fn the_lint_reports_stray_keys_and_numbers_without_units() {
    let bad = r#"
openapi: 3.1.0
info: { title: t, version: '1' }
paths:
  /v1/things:
    get:
      parameters:
        - { name: limit, in: query, schema: { type: integer } }
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  width: { type: number, description: Width, metres. }
                  label: { type: string, nullable: true }
components:
  schemas:
    Good:
      type: object
      properties:
        height: { type: number, description: 'Height, metres.' }
        count: { type: integer, description: Number of things. }
        at: { $ref: '#/components/schemas/Point' }
        pose:
          description: Angles in degrees.
          additionalProperties: { type: array, items: { type: number } }
    Point: { type: array, items: { type: number }, description: A point, metres. }
    Matrix:
      type: array
      items: { type: array, items: { type: number } }
"#;
    let problems = lint(bad);
    let width = "/paths/~1v1~1things/get/responses/200/content/application~1json/schema/properties/width";
    let expected = [
        format!("{width}/metres.: `metres.` is not an OpenAPI 3.1 schema keyword"),
        format!("{width}: a number without a unit: description \"Width\" names none"),
        "/paths/~1v1~1things/get/responses/200/content/application~1json/schema/properties/label/nullable: `nullable`"
            .to_string(),
        "/paths/~1v1~1things/get/parameters/0/schema: a number without a unit: no description".to_string(),
        "/components/schemas/Point/metres.: `metres.` is not".to_string(),
        "/components/schemas/Point: a number without a unit".to_string(),
        "/components/schemas/Matrix: a number without a unit".to_string(),
    ];
    for e in &expected {
        assert!(problems.iter().any(|p| p.starts_with(e.as_str())), "{e:?} not reported in:\n{}", problems.join("\n"));
    }
    // `Good.at` refers to Point, whose description lost its unit too.
    assert_eq!(problems.len(), expected.len() + 1, "{}", problems.join("\n"));
    assert!(problems.iter().any(|p| p.starts_with("/components/schemas/Good/properties/at: ")));
}

#[test]
fn the_unit_vocabulary_matches_whole_tokens() {
    for text in [
        "Lower limit, degrees.",
        "I(q), n×n, kg·m² per rad².",
        "Of W, ascending, 1/kg.",
        "Joint angles in **degrees**",
        "Metres a limb must stay away",
        "Speed, m/s.",
        "At most 90°.",
        "Wall-clock milliseconds",
        "Index into `candidates`",
        "Number of workers",
        "v₁, unit vector.",
    ] {
        assert!(names_unit(text), "{text:?} names a unit");
    }
    for text in ["Lower limit", "The joint's name", "Workers of the pool.", "A matrix as an array of rows.", "Msgs"] {
        assert!(!names_unit(text), "{text:?} names no unit");
    }
}
