//! The `obstacles` of a plan request, read with the path of every field.
//!
//! An obstacle's shape is tagged by `type`. serde's own reading of a tagged
//! enum buffers the whole object first and loses the path of any mistake
//! inside it (`obstacles[0].shape` for a bad radius); here each field of a
//! shape is read in place instead. That works because each field has one
//! JSON shape whatever the `type` (`radius` is always a number), and a field
//! the `type` does not have is refused as soon as both are known.

use crate::core::collision::{ObstacleSpec, ShapeSpec};
use crate::core::error::did_you_mean;
use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, Visitor};
use serde::Deserialize;
use std::fmt;

/// The `obstacles` array (`deserialize_with` of [`super::PlanRequest`]).
pub(super) fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<ObstacleSpec>, D::Error> {
    let read: Vec<ObstacleIn> = Vec::deserialize(d)?;
    Ok(read
        .into_iter()
        .map(|o| ObstacleSpec { id: o.id, shape: o.shape.0, position: o.position, rotation: o.rotation })
        .collect())
}

/// [`ObstacleSpec`] as read.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, expecting = "an obstacle object")]
struct ObstacleIn {
    id: String,
    shape: ShapeIn,
    position: [f64; 3],
    #[serde(default)]
    rotation: Option<[f64; 4]>,
}

/// A [`ShapeSpec`], read field by field (see the module's documentation).
struct ShapeIn(ShapeSpec);

/// The shape types, as `type` names them.
const SHAPE_TYPES: &[&str] = &["cylinder", "sphere", "box", "capsule", "convex", "mesh"];
/// Every field a shape may have: `type`, then the others.
const SHAPE_FIELDS: &[&str] = &["type", "radius", "half_height", "half_extents", "points", "vertices", "indices"];

/// A shape's `type`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ShapeType {
    Cylinder,
    Sphere,
    Box,
    Capsule,
    Convex,
    Mesh,
}

impl ShapeType {
    fn named(name: &str) -> Option<Self> {
        Some(match name {
            "cylinder" => Self::Cylinder,
            "sphere" => Self::Sphere,
            "box" => Self::Box,
            "capsule" => Self::Capsule,
            "convex" => Self::Convex,
            "mesh" => Self::Mesh,
            _ => return None,
        })
    }

    /// The fields of this type besides `type`.
    fn fields(self) -> &'static [&'static str] {
        match self {
            Self::Cylinder | Self::Capsule => &["radius", "half_height"],
            Self::Sphere => &["radius"],
            Self::Box => &["half_extents"],
            Self::Convex => &["points"],
            Self::Mesh => &["vertices", "indices"],
        }
    }
}

/// The fields of one shape object, as read so far.
#[derive(Default)]
struct ShapeFields {
    radius: Option<f64>,
    half_height: Option<f64>,
    half_extents: Option<[f64; 3]>,
    points: Option<Vec<[f64; 3]>>,
    vertices: Option<Vec<[f64; 3]>>,
    indices: Option<Vec<[u32; 3]>>,
}

impl ShapeFields {
    /// Reads the value of field `name` (one of [`SHAPE_FIELDS`] but `type`).
    fn read<'de, A: MapAccess<'de>>(&mut self, name: &'static str, map: &mut A) -> Result<(), A::Error> {
        fn once<'de, T: Deserialize<'de>, A: MapAccess<'de>>(
            slot: &mut Option<T>,
            name: &'static str,
            map: &mut A,
        ) -> Result<(), A::Error> {
            if slot.is_some() {
                return Err(de::Error::duplicate_field(name));
            }
            *slot = Some(map.next_value()?);
            Ok(())
        }
        match name {
            "radius" => once(&mut self.radius, name, map),
            "half_height" => once(&mut self.half_height, name, map),
            "half_extents" => once(&mut self.half_extents, name, map),
            "points" => once(&mut self.points, name, map),
            "vertices" => once(&mut self.vertices, name, map),
            _ => once(&mut self.indices, "indices", map),
        }
    }

    /// The names of the fields present.
    fn present(&self) -> impl Iterator<Item = &'static str> {
        [
            ("radius", self.radius.is_some()),
            ("half_height", self.half_height.is_some()),
            ("half_extents", self.half_extents.is_some()),
            ("points", self.points.is_some()),
            ("vertices", self.vertices.is_some()),
            ("indices", self.indices.is_some()),
        ]
        .into_iter()
        .filter_map(|(name, here)| here.then_some(name))
    }

    /// The shape of type `t`, every field of it required.
    fn build<E: de::Error>(self, t: ShapeType) -> Result<ShapeSpec, E> {
        fn need<T, E: de::Error>(v: Option<T>, name: &'static str) -> Result<T, E> {
            v.ok_or_else(|| E::missing_field(name))
        }
        Ok(match t {
            ShapeType::Cylinder => ShapeSpec::Cylinder {
                radius: need(self.radius, "radius")?,
                half_height: need(self.half_height, "half_height")?,
            },
            ShapeType::Sphere => ShapeSpec::Sphere { radius: need(self.radius, "radius")? },
            ShapeType::Box => ShapeSpec::Box { half_extents: need(self.half_extents, "half_extents")? },
            ShapeType::Capsule => ShapeSpec::Capsule {
                radius: need(self.radius, "radius")?,
                half_height: need(self.half_height, "half_height")?,
            },
            ShapeType::Convex => ShapeSpec::Convex { points: need(self.points, "points")? },
            ShapeType::Mesh => {
                ShapeSpec::Mesh { vertices: need(self.vertices, "vertices")?, indices: need(self.indices, "indices")? }
            }
        })
    }
}

/// A key of a shape object, checked against the `type` when it is known.
struct ShapeKey(Option<ShapeType>);

/// What a shape key is.
enum ShapeField {
    Type,
    Other(&'static str),
}

impl<'de> DeserializeSeed<'de> for ShapeKey {
    type Value = ShapeField;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<ShapeField, D::Error> {
        d.deserialize_identifier(self)
    }
}

impl<'de> Visitor<'de> for ShapeKey {
    type Value = ShapeField;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a shape field name")
    }

    fn visit_str<E: de::Error>(self, key: &str) -> Result<ShapeField, E> {
        if key == "type" {
            return Ok(ShapeField::Type);
        }
        let allowed = self.0.map_or(&SHAPE_FIELDS[1..], ShapeType::fields);
        match allowed.iter().find(|&&f| f == key) {
            Some(f) => Ok(ShapeField::Other(f)),
            None if self.0.is_none() => Err(E::unknown_field(key, SHAPE_FIELDS)),
            None => Err(E::unknown_field(key, allowed)),
        }
    }
}

/// A shape's `type` value.
struct TypeName;

impl<'de> DeserializeSeed<'de> for TypeName {
    type Value = ShapeType;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<ShapeType, D::Error> {
        d.deserialize_str(self)
    }
}

impl<'de> Visitor<'de> for TypeName {
    type Value = ShapeType;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a shape type: cylinder, sphere, box, capsule, convex or mesh")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<ShapeType, E> {
        ShapeType::named(v).ok_or_else(|| {
            let listed: Vec<String> = SHAPE_TYPES.iter().map(|t| format!("`{t}`")).collect();
            E::custom(format!(
                "unknown variant `{v}`, expected one of {}{}",
                listed.join(", "),
                did_you_mean(v, SHAPE_TYPES.iter().copied())
            ))
        })
    }
}

impl<'de> Deserialize<'de> for ShapeIn {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_map(ShapeVisitor)
    }
}

struct ShapeVisitor;

impl<'de> Visitor<'de> for ShapeVisitor {
    type Value = ShapeIn;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a shape object with a `type` (cylinder, sphere, box, capsule, convex or mesh)")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<ShapeIn, A::Error> {
        let mut kind = None;
        let mut fields = ShapeFields::default();
        while let Some(key) = map.next_key_seed(ShapeKey(kind))? {
            match key {
                ShapeField::Type if kind.is_some() => return Err(de::Error::duplicate_field("type")),
                ShapeField::Type => kind = Some(map.next_value_seed(TypeName)?),
                ShapeField::Other(name) => fields.read(name, &mut map)?,
            }
        }
        let Some(kind) = kind else { return Err(de::Error::missing_field("type")) };
        // Fields given before the `type`: checked now.
        let allowed = kind.fields();
        if let Some(extra) = fields.present().find(|f| !allowed.contains(f)) {
            return Err(de::Error::unknown_field(extra, allowed));
        }
        fields.build(kind).map(ShapeIn)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{plan, KF};
    use super::super::{parse_json, PlanRequest};
    use super::*;

    fn obstacle(o: &str) -> String {
        format!(r#"{{{KF},"obstacles":[{o}]}}"#)
    }

    #[test]
    fn obstacle_shapes_keep_their_paths() {
        let cases = [
            (r#"{"id":"a","shape":{"type":"sphere","radius":"x"},"position":[0,0,0]}"#, "obstacles[0].shape.radius", "invalid type: string \"x\", expected a number"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1,"colour":1},"position":[0,0,0]}"#, "obstacles[0].shape.colour", "unknown field `colour`, expected `radius`"),
            (r#"{"id":"a","shape":{"type":"sphere","half_height":1},"position":[0,0,0]}"#, "obstacles[0].shape.half_height", "unknown field `half_height`, expected `radius`"),
            (r#"{"id":"a","shape":{"half_height":1,"type":"sphere"},"position":[0,0,0]}"#, "obstacles[0].shape", "unknown field `half_height`, expected `radius`"),
            (r#"{"id":"a","shape":{"type":"cylindr","radius":1},"position":[0,0,0]}"#, "obstacles[0].shape.type", "unknown variant `cylindr`, expected one of `cylinder`, `sphere`, `box`, `capsule`, `convex`, `mesh`; did you mean 'cylinder'?"),
            (r#"{"id":"a","shape":{"radius":1},"position":[0,0,0]}"#, "obstacles[0].shape.type", "missing field `type`"),
            (r#"{"id":"a","shape":{"type":"capsule","radius":1},"position":[0,0,0]}"#, "obstacles[0].shape.half_height", "missing field `half_height`"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1,"radius":2},"position":[0,0,0]}"#, "obstacles[0].shape.radius", "duplicate key `radius`"),
            (r#"{"id":"a","shape":{"type":"box","half_extents":[1,1]},"position":[0,0,0]}"#, "obstacles[0].shape.half_extents", "invalid length 2, expected an array of length 3"),
            (r#"{"id":"a","shape":{"type":"mesh","vertices":[[0,0,0]],"indices":[[0,0,-1]]},"position":[0,0,0]}"#, "obstacles[0].shape.indices[0][2]", "expected an integer from 0 to 4294967295"),
            (r#"{"id":"a","shape":"sphere","position":[0,0,0]}"#, "obstacles[0].shape", "expected a shape object with a `type`"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1},"position":[0,0,0],"rotation":"identity"}"#, "obstacles[0].rotation", "invalid type: string \"identity\", expected an array of length 4"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1},"position":[0,0,0],"rotate":[0,0,0,1]}"#, "obstacles[0].rotate", "unknown field `rotate`, expected one of `id`, `shape`, `position`, `rotation`"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1},"position":[0,0,0,1]}"#, "obstacles[0].position", "too many elements"),
            (r#"{"id":"a","shape":{"type":"sphere","radius":1}}"#, "obstacles[0].position", "missing field `position`"),
        ];
        for (o, path, reason) in cases {
            let (status, p, r) = plan(&obstacle(o));
            assert_eq!((status, p.as_str()), (422, path), "{o}: {r}");
            assert!(r.contains(reason), "{o}: {r}");
        }
    }

    #[test]
    fn every_shape_reads_as_before() {
        let shapes = [
            r#"{"type":"cylinder","radius":0.1,"half_height":0.2}"#,
            r#"{"half_height":0.2,"radius":0.1,"type":"capsule"}"#,
            r#"{"type":"sphere","radius":0.1}"#,
            r#"{"type":"box","half_extents":[0.1,0.2,0.3]}"#,
            r#"{"type":"convex","points":[[0,0,0],[1,0,0],[0,1,0],[0,0,1]]}"#,
            r#"{"type":"mesh","vertices":[[0,0,0],[1,0,0],[0,1,0]],"indices":[[0,1,2]]}"#,
        ];
        for s in shapes {
            let ours: PlanRequest =
                parse_json(obstacle(&format!(r#"{{"id":"a","shape":{s},"position":[0,0,0]}}"#)).as_bytes()).unwrap();
            let serde_own: ShapeSpec = serde_json::from_str(s).unwrap();
            assert_eq!(ours.obstacles[0].shape, serde_own, "{s}");
        }
    }
}
