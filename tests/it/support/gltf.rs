//! A reader of binary glTF 2.0 written from the specification (not from
//! the writer's code): the GLB container with every length checked,
//! accessors inside their buffer views and the buffer, animation channels,
//! and the world transform of every node at an animation sample.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

/// The channels of an animation: target node, path and output rows.
pub type Channels = Vec<(usize, String, Vec<Vec<f64>>)>;

/// A parsed GLB: its JSON document and BIN chunk.
pub struct Glb {
    /// The JSON chunk.
    pub doc: Value,
    /// The BIN chunk.
    pub bin: Vec<u8>,
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// Reads the container (glTF 2.0 §4.4), checking every length.
pub fn parse(bytes: &[u8]) -> Glb {
    assert_eq!(&bytes[0..4], b"glTF", "magic");
    assert_eq!(u32_at(bytes, 4), 2, "version");
    assert_eq!(u32_at(bytes, 8) as usize, bytes.len(), "declared length");
    let json_len = u32_at(bytes, 12) as usize;
    assert_eq!(u32_at(bytes, 16), 0x4E4F_534A, "first chunk is JSON");
    assert_eq!(json_len % 4, 0, "JSON chunk aligned");
    let json = &bytes[20..20 + json_len];
    let at = 20 + json_len;
    let bin_len = u32_at(bytes, at) as usize;
    assert_eq!(u32_at(bytes, at + 4), 0x004E_4942, "second chunk is BIN");
    assert_eq!(bin_len % 4, 0, "BIN chunk aligned");
    assert_eq!(at + 8 + bin_len, bytes.len(), "nothing after the BIN chunk");
    let doc: Value = serde_json::from_slice(json).expect("JSON chunk parses");
    let declared = doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize;
    assert!(declared <= bin_len && bin_len - declared < 4, "buffer {declared} in chunk {bin_len}");
    Glb { doc, bin: bytes[at + 8..at + 8 + bin_len].to_vec() }
}

fn components(kind: &str) -> usize {
    match kind {
        "SCALAR" => 1,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        other => panic!("unexpected accessor type {other}"),
    }
}

impl Glb {
    /// Accessor `i` as f64 rows, after checking it lies inside its view and
    /// the view inside the buffer.
    pub fn accessor(&self, i: usize) -> Vec<Vec<f64>> {
        let a = &self.doc["accessors"][i];
        let view = &self.doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let (v_off, v_len) =
            (view["byteOffset"].as_u64().unwrap_or(0) as usize, view["byteLength"].as_u64().unwrap() as usize);
        assert!(v_off + v_len <= self.doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize, "view in buffer");
        let size = match a["componentType"].as_u64().unwrap() {
            5126 | 5125 => 4,
            5123 => 2,
            5121 => 1,
            c => panic!("component type {c}"),
        };
        let width = components(a["type"].as_str().unwrap());
        let count = a["count"].as_u64().unwrap() as usize;
        let offset = a["byteOffset"].as_u64().unwrap_or(0) as usize;
        assert!(offset + count * width * size <= v_len, "accessor {i} inside its view");
        assert_eq!((v_off + offset) % size, 0, "accessor {i} aligned");
        let data = &self.bin[v_off + offset..v_off + offset + count * width * size];
        let value = |k: usize| -> f64 {
            let b = &data[k * size..(k + 1) * size];
            match a["componentType"].as_u64().unwrap() {
                5126 => f64::from(f32::from_le_bytes(b.try_into().unwrap())),
                5125 => f64::from(u32::from_le_bytes(b.try_into().unwrap())),
                5123 => f64::from(u16::from_le_bytes(b.try_into().unwrap())),
                _ => f64::from(b[0]),
            }
        };
        let rows: Vec<Vec<f64>> = (0..count).map(|r| (0..width).map(|c| value(r * width + c)).collect()).collect();
        if let (Some(min), Some(max)) = (a["min"].as_array(), a["max"].as_array()) {
            for c in 0..width {
                let lo = rows.iter().map(|r| r[c]).fold(f64::INFINITY, f64::min);
                let hi = rows.iter().map(|r| r[c]).fold(f64::NEG_INFINITY, f64::max);
                assert_eq!((min[c].as_f64().unwrap(), max[c].as_f64().unwrap()), (lo, hi), "accessor {i} bounds");
            }
        }
        rows
    }

    pub fn animation(&self, name: &str) -> &Value {
        self.doc["animations"].as_array().unwrap().iter().find(|a| a["name"] == name).expect("animation present")
    }

    /// The channels of an animation: target node, path and output rows.
    pub fn channels(&self, animation: &Value) -> Channels {
        animation["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|ch| {
                let sampler = &animation["samplers"][ch["sampler"].as_u64().unwrap() as usize];
                let out = self.accessor(sampler["output"].as_u64().unwrap() as usize);
                (
                    ch["target"]["node"].as_u64().unwrap() as usize,
                    ch["target"]["path"].as_str().unwrap().to_owned(),
                    out,
                )
            })
            .collect()
    }

    /// World transform of every node at sample `s` of an animation's
    /// `channels`: the nodes' TRS with each animated property replaced by
    /// its sample.
    pub fn world_at(&self, channels: &[(usize, String, Vec<Vec<f64>>)], s: usize) -> Vec<Isometry3<f64>> {
        let nodes = self.doc["nodes"].as_array().unwrap();
        let mut local: Vec<Isometry3<f64>> = nodes
            .iter()
            .map(|n| {
                let t = n["translation"].as_array().map_or(Vector3::zeros(), |t| {
                    Vector3::new(t[0].as_f64().unwrap(), t[1].as_f64().unwrap(), t[2].as_f64().unwrap())
                });
                let r = n["rotation"].as_array().map_or(UnitQuaternion::identity(), |r| {
                    let q = Quaternion::new(
                        r[3].as_f64().unwrap(),
                        r[0].as_f64().unwrap(),
                        r[1].as_f64().unwrap(),
                        r[2].as_f64().unwrap(),
                    );
                    UnitQuaternion::new_unchecked(q)
                });
                Isometry3::from_parts(Translation3::from(t), r)
            })
            .collect();
        for (node, path, out) in channels {
            let node = *node;
            match path.as_str() {
                "rotation" => {
                    let q = &out[s];
                    local[node].rotation = UnitQuaternion::new_unchecked(Quaternion::new(q[3], q[0], q[1], q[2]));
                }
                "translation" => local[node].translation = Translation3::new(out[s][0], out[s][1], out[s][2]),
                p => panic!("unexpected path {p}"),
            }
        }
        let mut parent = vec![None; nodes.len()];
        for (i, n) in nodes.iter().enumerate() {
            for c in n["children"].as_array().into_iter().flatten() {
                parent[c.as_u64().unwrap() as usize] = Some(i);
            }
        }
        (0..nodes.len())
            .map(|mut i| {
                let mut w = local[i];
                while let Some(p) = parent[i] {
                    w = local[p] * w;
                    i = p;
                }
                w
            })
            .collect()
    }

    pub fn node_index(&self, name: &str) -> usize {
        self.doc["nodes"].as_array().unwrap().iter().position(|n| n["name"] == name).expect("node present")
    }
}
