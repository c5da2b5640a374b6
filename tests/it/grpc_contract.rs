//! `openapi.yaml` and `proto/viapoint/v1/*.proto` describe the same
//! contract: every OpenAPI object schema has a protobuf message of the same
//! name with exactly its properties as fields, every shape variant is a
//! message of the `Shape` oneof, and every OpenAPI enum has a protobuf
//! enum with the same values (`collision_free` ↔ `PLAN_STATUS_COLLISION_FREE`).
//! The descriptors checked are the ones the server embeds and reflects.

use prost::Message;
use prost_types::field_descriptor_proto::Type;
use prost_types::{DescriptorProto, EnumDescriptorProto, FileDescriptorSet};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use viapoint::service::grpc::proto::FILE_DESCRIPTOR_SET;

/// Schemas that are arrays or maps in JSON and messages (or map values) in
/// protobuf, HTTP-only answers with a gRPC twin of another shape, and the
/// HTTP-only BVH import (`POST /v1/import/bvh`, the CLI's `import-bvh`).
const NOT_MESSAGES: &[&str] = &[
    "Vec3",
    "Quaternion",
    "Interval",
    "Matrix",
    "Pose",
    "Rotations",
    "Shape",
    "Health",
    "Ready",
    "ImportBvhRequest",
    "BoneMap",
    "ImportedClip",
];

struct Proto {
    messages: BTreeMap<String, DescriptorProto>,
    enums: BTreeMap<String, EnumDescriptorProto>,
}

fn proto() -> Proto {
    let set = FileDescriptorSet::decode(FILE_DESCRIPTOR_SET).unwrap();
    let mut messages = BTreeMap::new();
    let mut enums = BTreeMap::new();
    for file in set.file.iter().filter(|f| f.package() == "viapoint.v1") {
        for m in &file.message_type {
            messages.insert(m.name().to_string(), m.clone());
        }
        for e in &file.enum_type {
            enums.insert(e.name().to_string(), e.clone());
        }
    }
    Proto { messages, enums }
}

fn openapi() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml")).unwrap();
    serde_norway::from_str(&text).unwrap()
}

fn properties(schema: &Value) -> BTreeSet<String> {
    schema["properties"].as_object().map(|o| o.keys().cloned().collect()).unwrap_or_default()
}

/// The object schemas a schema stands for: itself, or each variant of a
/// `oneOf` of objects (a message whose fields are set per kind, as
/// `Warning`); `None` for anything else.
fn object_variants(schema: &Value) -> Option<Vec<&Value>> {
    if schema["type"] == "object" {
        return Some(vec![schema]);
    }
    let variants: Vec<&Value> = schema["oneOf"].as_array()?.iter().collect();
    variants.iter().all(|v| v["type"] == "object").then_some(variants)
}

fn fields(m: &DescriptorProto) -> BTreeSet<String> {
    m.field.iter().map(|f| f.name().to_string()).collect()
}

/// An enum's values in the JSON contract's spelling: `PLAN_STATUS_COLLISION_FREE` → `collision_free`.
fn enum_values(e: &EnumDescriptorProto) -> BTreeSet<String> {
    let mut prefix = String::new();
    for (i, c) in e.name().chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            prefix.push('_');
        }
        prefix.push(c.to_ascii_uppercase());
    }
    prefix.push('_');
    e.value
        .iter()
        .filter(|v| v.number() != 0)
        .map(|v| v.name().strip_prefix(&prefix).unwrap_or_else(|| panic!("{} lacks {prefix}", v.name())).to_lowercase())
        .collect()
}

/// The OpenAPI enum values of a property (`enum` or `const`), without `null`.
fn openapi_enum(prop: &Value) -> Option<BTreeSet<String>> {
    if let Some(c) = prop.get("const").and_then(Value::as_str) {
        return Some([c.to_string()].into());
    }
    let list = prop.get("enum").or_else(|| prop["oneOf"].as_array()?.iter().find_map(|v| v.get("enum")))?;
    Some(list.as_array()?.iter().filter_map(Value::as_str).map(str::to_string).collect())
}

#[test]
fn every_object_schema_is_a_message_with_the_same_fields() {
    let (api, pb) = (openapi(), proto());
    let schemas = api["components"]["schemas"].as_object().unwrap();
    let mut checked = 0;
    for (name, schema) in schemas {
        if NOT_MESSAGES.contains(&name.as_str()) {
            continue;
        }
        let variants = object_variants(schema)
            .unwrap_or_else(|| panic!("{name}: not an object schema; add it to NOT_MESSAGES if it is not a message"));
        let m = pb.messages.get(name).unwrap_or_else(|| panic!("no protobuf message {name}"));
        let all: BTreeSet<String> = variants.iter().flat_map(|v| properties(v)).collect();
        assert_eq!(fields(m), all, "fields of {name}");
        checked += 1;
    }
    assert!(checked >= 20, "{checked} schemas checked");
    // Nested objects of the JSON schemas.
    let nested = [
        ("Positions", &schemas["MobilityResponse"]["properties"]["positions"]),
        ("FieldError", &schemas["Problem"]["properties"]["errors"]["items"]),
    ];
    for (name, schema) in nested {
        assert_eq!(fields(&pb.messages[name]), properties(schema), "fields of {name}");
    }
    let results = &schemas["BatchResponse"]["properties"]["results"]["items"]["oneOf"];
    let variants: BTreeSet<String> = results.as_array().unwrap().iter().flat_map(properties).collect();
    assert_eq!(fields(&pb.messages["BatchResult"]), variants);
}

#[test]
fn every_shape_is_a_variant_of_the_shape_oneof() {
    let (api, pb) = (openapi(), proto());
    let variants = api["components"]["schemas"]["Shape"]["oneOf"].as_array().unwrap();
    let shape = &pb.messages["Shape"];
    assert_eq!(
        fields(shape),
        variants.iter().map(|v| v["title"].as_str().unwrap().to_string()).collect::<BTreeSet<_>>()
    );
    for v in variants {
        let title = v["title"].as_str().unwrap();
        let field = shape.field.iter().find(|f| f.name() == title).unwrap();
        let message = field.type_name().rsplit('.').next().unwrap();
        let mut props = properties(v);
        props.remove("type");
        assert_eq!(fields(&pb.messages[message]), props, "shape {title}");
    }
}

#[test]
fn every_enum_has_the_same_values() {
    let (api, pb) = (openapi(), proto());
    let schemas = api["components"]["schemas"].as_object().unwrap();
    let mut checked = 0;
    for (name, schema) in schemas {
        let Some(m) = pb.messages.get(name) else { continue };
        if NOT_MESSAGES.contains(&name.as_str()) {
            continue; // `Shape`: its variants are checked on their own above
        }
        // A property's values over every variant (a `kind` is one const per variant).
        let mut props: BTreeMap<&String, BTreeSet<String>> = BTreeMap::new();
        for v in object_variants(schema).into_iter().flatten() {
            for (prop, p) in v["properties"].as_object().into_iter().flatten() {
                if let Some(values) = openapi_enum(p) {
                    props.entry(prop).or_default().extend(values);
                }
            }
        }
        for (prop, values) in props {
            let field = m.field.iter().find(|f| f.name() == prop).unwrap_or_else(|| panic!("{name}.{prop}: no field"));
            let enum_name = match field.r#type() {
                Type::Enum => field.type_name().rsplit('.').next().unwrap().to_string(),
                // Limb.inertia: a message whose `model` is the enum.
                Type::Message => {
                    let inner = &pb.messages[field.type_name().rsplit('.').next().unwrap()];
                    let model = inner.field.iter().find(|f| f.r#type() == Type::Enum).expect("an enum field");
                    model.type_name().rsplit('.').next().unwrap().to_string()
                }
                other => panic!("{name}.{prop}: an OpenAPI enum carried as {other:?}"),
            };
            assert_eq!(enum_values(&pb.enums[&enum_name]), values, "{name}.{prop} ↔ {enum_name}");
            checked += 1;
        }
    }
    // status, task, candidate status, ellipsoid ×2, reason, kind, interpolation,
    // point, inertia model, convention.
    assert!(checked >= 11, "{checked} enums checked");
}

#[test]
fn the_service_has_the_issue_s_methods() {
    let set = FileDescriptorSet::decode(FILE_DESCRIPTOR_SET).unwrap();
    let planner = set.file.iter().flat_map(|f| &f.service).find(|s| s.name() == "Planner").unwrap();
    let methods: BTreeMap<&str, (bool, bool)> =
        planner.method.iter().map(|m| (m.name(), (m.client_streaming(), m.server_streaming()))).collect();
    assert_eq!(methods["Plan"], (false, false));
    assert_eq!(methods["PlanBatch"], (false, false));
    assert_eq!(methods["PlanStream"], (true, true));
    assert_eq!(methods["Mobility"], (false, false));
    assert_eq!(methods["ListSkeletons"], (false, false));
    assert_eq!(methods["GetSkeleton"], (false, false));
    assert_eq!(methods["Export"], (false, false));
    // Comments travel with the descriptors (for `grpcurl describe`).
    assert!(set.file.iter().all(|f| f.source_code_info.is_some()), "source info embedded");
}
