//! The binary glTF 2.0 container read defensively (glTF 2.0 §4.4, §3.6):
//! the header and chunk lengths checked against the bytes before anything
//! is parsed, the JSON chunk parsed once into a `serde_json::Value` (kept,
//! so the answer can edit it and keep every field it does not know), a
//! typed view of the few objects the rig reader needs, and accessors read
//! only after their element range has been checked to lie inside their
//! buffer view, the view inside the buffer and the buffer inside the BIN
//! chunk — with checked arithmetic, so no count or offset in a hostile
//! file can index out of bounds, overflow or make a large allocation.
//!
//! Memory is bounded by the file: the JSON value by its text (serde_json's
//! nesting limit bounds its depth), and an accessor's values by its range,
//! which the checks keep inside the BIN chunk: at most 8 bytes of `f64`
//! per byte of the chunk ([`READ_BYTES_PER_FILE_BYTE`] counts both).

use crate::api::problem::Problem;
use serde::Deserialize;
use serde_json::Value;
use std::collections::BTreeMap;

/// Bytes the reader may hold per byte of the file: the JSON value (a few
/// times its text) plus accessors read as `f64` (at most 8 per byte of the
/// BIN chunk, one-byte components) — what the service reserves before
/// reading a file.
pub const READ_BYTES_PER_FILE_BYTE: usize = 16;

/// Most nodes a rig may have: a game character has a few hundred bones
/// and a scene some props; far more is not a figure to plan.
pub const MAX_NODES: usize = 4096;

/// GLB chunk type of the JSON chunk (`JSON`).
pub const CHUNK_JSON: u32 = 0x4E4F_534A;
/// GLB chunk type of the binary chunk (`BIN\0`).
pub const CHUNK_BIN: u32 = 0x004E_4942;

/// A binary glTF file, its container checked.
#[derive(Debug)]
pub struct Glb<'a> {
    /// The JSON chunk as parsed, every field kept.
    pub doc: Value,
    /// The typed view of what the rig reader uses.
    pub gltf: Gltf,
    /// The BIN chunk's data, as it came (padding included); empty without one.
    pub bin: &'a [u8],
    /// Chunks after the BIN chunk, kept as they came (readers ignore them).
    pub tail: &'a [u8],
}

/// The glTF objects the rig reader needs; every other field stays in
/// [`Glb::doc`] only.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct Gltf {
    #[serde(default)]
    pub nodes: Vec<Node>,
    #[serde(default)]
    pub skins: Vec<Skin>,
    #[serde(default)]
    pub animations: Vec<Animation>,
    #[serde(default)]
    pub accessors: Vec<Accessor>,
    #[serde(default)]
    pub buffer_views: Vec<BufferView>,
    #[serde(default)]
    pub buffers: Vec<Buffer>,
    #[serde(default)]
    pub meshes: Vec<Mesh>,
    #[serde(default)]
    pub extras: Option<Value>,
}

/// A node: its place in the tree, its rest transform, and what it holds.
#[derive(Debug, Clone, Default, Deserialize)]
#[allow(missing_docs)]
pub struct Node {
    pub name: Option<String>,
    #[serde(default)]
    pub children: Vec<usize>,
    pub matrix: Option<[f64; 16]>,
    pub translation: Option<[f64; 3]>,
    pub rotation: Option<[f64; 4]>,
    pub scale: Option<[f64; 3]>,
    pub mesh: Option<usize>,
    pub skin: Option<usize>,
    pub extras: Option<Value>,
}

/// A skin: its joint nodes and their inverse bind matrices.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct Skin {
    pub joints: Vec<usize>,
    pub inverse_bind_matrices: Option<usize>,
    pub name: Option<String>,
}

/// An animation: channels onto node properties, and their samplers.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Animation {
    pub name: Option<String>,
    pub channels: Vec<Channel>,
    pub samplers: Vec<Sampler>,
}

/// A channel: one sampler driving one property of one node.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Channel {
    pub sampler: usize,
    pub target: Target,
}

/// What a channel drives.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Target {
    pub node: Option<usize>,
    pub path: String,
}

/// Keyframe times (`input`), values (`output`) and how to go between them.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Sampler {
    pub input: usize,
    pub output: usize,
    pub interpolation: Option<String>,
}

/// A typed view of a buffer view's bytes.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct Accessor {
    pub buffer_view: Option<usize>,
    #[serde(default)]
    pub byte_offset: u64,
    pub component_type: u32,
    #[serde(default)]
    pub normalized: bool,
    pub count: u64,
    #[serde(rename = "type")]
    pub kind: String,
    pub sparse: Option<Value>,
}

/// A range of a buffer.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct BufferView {
    pub buffer: usize,
    #[serde(default)]
    pub byte_offset: u64,
    pub byte_length: u64,
    pub byte_stride: Option<u64>,
}

/// A buffer: in a GLB, buffer 0 without a `uri` is the BIN chunk.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct Buffer {
    pub byte_length: u64,
    pub uri: Option<String>,
}

/// A mesh: its primitives' attributes.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Mesh {
    pub primitives: Vec<Primitive>,
}

/// One primitive of a mesh: its attribute accessors.
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Primitive {
    pub attributes: BTreeMap<String, usize>,
}

/// A 422 about the file, its JSON path in the glTF document when known.
pub fn bad(path: impl Into<String>, reason: impl Into<String>) -> Problem {
    Problem::field(path, reason)
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    let bytes = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
}

/// Reads the container and the JSON chunk of `bytes`, at most `max_bytes`
/// long (checked before anything is parsed).
///
/// # Errors
/// 413-like 422 at `glb` for a file over `max_bytes`; 422 at `glb` for a
/// header, a chunk length or a chunk type that is not binary glTF 2.0, and
/// at the JSON path of the first field of the document that does not read
/// (`nodes[3].children`).
pub fn read(bytes: &[u8], max_bytes: usize) -> Result<Glb<'_>, Problem> {
    if bytes.len() > max_bytes {
        return Err(bad("glb", format!("the file is {} bytes; the limit is {max_bytes}", bytes.len())));
    }
    let not = |why: &str| bad("glb", format!("not a binary glTF 2.0 file: {why}"));
    if bytes.get(0..4) != Some(b"glTF") {
        return Err(not("it does not start with the magic 'glTF'"));
    }
    let version = u32_at(bytes, 4).ok_or_else(|| not("the header is cut short"))?;
    if version != 2 {
        return Err(not(&format!("version {version}, not 2")));
    }
    let declared = u32_at(bytes, 8).ok_or_else(|| not("the header is cut short"))? as usize;
    if declared != bytes.len() {
        return Err(not(&format!("the header declares {declared} bytes, the file has {}", bytes.len())));
    }
    let chunk = |at: usize| -> Result<(u32, &[u8], usize), Problem> {
        let len = u32_at(bytes, at).ok_or_else(|| not(&format!("the chunk header at byte {at} is cut short")))?;
        let kind = u32_at(bytes, at + 4).ok_or_else(|| not(&format!("the chunk header at byte {at} is cut short")))?;
        let start = at + 8;
        let end = start
            .checked_add(len as usize)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| not(&format!("the chunk at byte {at} declares {len} bytes, past the end of the file")))?;
        Ok((kind, &bytes[start..end], end))
    };
    let (kind, json, mut at) = chunk(12)?;
    if kind != CHUNK_JSON {
        return Err(not("the first chunk is not JSON"));
    }
    let doc: Value =
        serde_json::from_slice(json).map_err(|e| bad("glb", format!("the JSON chunk does not parse: {e}")))?;
    if !doc.is_object() {
        return Err(bad("glb", "the JSON chunk is not an object"));
    }
    let mut bin: &[u8] = &[];
    if at < bytes.len() {
        let (kind, data, end) = chunk(at)?;
        if kind == CHUNK_BIN {
            bin = data;
            at = end;
        }
    }
    let gltf: Gltf = serde_path_to_error::deserialize(&doc).map_err(|e| {
        let path = e.path().to_string();
        bad(if path == "." { "glb".to_owned() } else { path }, e.into_inner().to_string())
    })?;
    if gltf.nodes.len() > MAX_NODES {
        return Err(bad("nodes", format!("{} nodes; a rig may have at most {MAX_NODES}", gltf.nodes.len())));
    }
    Ok(Glb { doc, gltf, bin, tail: &bytes[at..] })
}

/// Components of an accessor type.
fn width(kind: &str) -> Option<usize> {
    Some(match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" | "MAT2" => 4,
        "MAT3" => 9,
        "MAT4" => 16,
        _ => return None,
    })
}

/// Decodes one component to `f64`; the flag is `normalized`.
type Decode = fn(&[u8], bool) -> f64;

/// Bytes of a component type, and its decoder to `f64` (normalised
/// integers as glTF 2.0 §3.11 maps them).
fn component(ty: u32, normalized: bool) -> Option<(usize, Decode)> {
    fn i8v(b: &[u8], n: bool) -> f64 {
        let v = f64::from(i8::from_le_bytes([b[0]]));
        if n {
            (v / 127.0).max(-1.0)
        } else {
            v
        }
    }
    fn u8v(b: &[u8], n: bool) -> f64 {
        let v = f64::from(b[0]);
        if n {
            v / 255.0
        } else {
            v
        }
    }
    fn i16v(b: &[u8], n: bool) -> f64 {
        let v = f64::from(i16::from_le_bytes([b[0], b[1]]));
        if n {
            (v / 32767.0).max(-1.0)
        } else {
            v
        }
    }
    fn u16v(b: &[u8], n: bool) -> f64 {
        let v = f64::from(u16::from_le_bytes([b[0], b[1]]));
        if n {
            v / 65535.0
        } else {
            v
        }
    }
    fn u32v(b: &[u8], _: bool) -> f64 {
        f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32v(b: &[u8], _: bool) -> f64 {
        f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    Some(match (ty, normalized) {
        (5120, _) => (1, i8v),
        (5121, _) => (1, u8v),
        (5122, _) => (2, i16v),
        (5123, _) => (2, u16v),
        (5125, false) => (4, u32v),
        (5126, false) => (4, f32v),
        _ => return None,
    })
}

impl Glb<'_> {
    /// The bytes of buffer 0 (the BIN chunk), checked to be what the
    /// document says: no `uri`, a length within the chunk.
    fn buffer(&self, index: usize, path: &str) -> Result<&[u8], Problem> {
        if index != 0 {
            return Err(bad(path, format!("buffer {index}: only the GLB's own BIN chunk (buffer 0) is read")));
        }
        let b = self.gltf.buffers.first().ok_or_else(|| bad(path, "the file has no buffers"))?;
        if b.uri.is_some() {
            return Err(bad(
                "buffers[0].uri",
                "external or data-URI buffers are not read: send a .glb with a BIN chunk",
            ));
        }
        let len = usize::try_from(b.byte_length).ok().filter(|&l| l <= self.bin.len()).ok_or_else(|| {
            bad("buffers[0].byteLength", format!("{} bytes, past the BIN chunk's {}", b.byte_length, self.bin.len()))
        })?;
        Ok(&self.bin[..len])
    }

    /// Accessor `index` as rows of `f64`, each of its type's width, after
    /// checking that every element lies inside its buffer view and the
    /// view inside the buffer. `want` lists the accepted types.
    ///
    /// # Errors
    /// 422 at `accessors[index]…` for an accessor that does not exist, is
    /// sparse or has no buffer view, of a type not in `want`, a component
    /// type glTF does not define for it, or any byte out of range.
    pub fn rows(&self, index: usize, want: &[&str]) -> Result<Vec<Vec<f64>>, Problem> {
        let path = format!("accessors[{index}]");
        let a = self
            .gltf
            .accessors
            .get(index)
            .ok_or_else(|| bad(&path, format!("no such accessor: the file has {}", self.gltf.accessors.len())))?;
        if !want.contains(&a.kind.as_str()) {
            return Err(bad(format!("{path}.type"), format!("{}, where {} is needed", a.kind, want.join(" or "))));
        }
        let w = width(&a.kind).ok_or_else(|| bad(format!("{path}.type"), "not a glTF accessor type"))?;
        let (size, decode) = component(a.component_type, a.normalized)
            .ok_or_else(|| bad(format!("{path}.componentType"), format!("{} is not read here", a.component_type)))?;
        if size < 4 && a.kind.starts_with("MAT") {
            return Err(bad(format!("{path}.componentType"), "matrices of 1- or 2-byte components are not read"));
        }
        if a.sparse.is_some() {
            return Err(bad(format!("{path}.sparse"), "sparse accessors are not read"));
        }
        let view_index = a.buffer_view.ok_or_else(|| bad(format!("{path}.bufferView"), "missing"))?;
        let vpath = format!("bufferViews[{view_index}]");
        let view = self
            .gltf
            .buffer_views
            .get(view_index)
            .ok_or_else(|| bad(format!("{path}.bufferView"), format!("no such buffer view ({view_index})")))?;
        let buffer = self.buffer(view.buffer, &format!("{vpath}.buffer"))?;
        let view_end = view.byte_offset.checked_add(view.byte_length).filter(|&e| e <= buffer.len() as u64);
        let Some(view_end) = view_end else {
            return Err(bad(
                &vpath,
                format!("bytes {}+{} are past the buffer's {}", view.byte_offset, view.byte_length, buffer.len()),
            ));
        };
        let data = &buffer[view.byte_offset as usize..view_end as usize];
        let element = (w * size) as u64;
        let stride = view.byte_stride.unwrap_or(element);
        if stride < element || stride > 252 {
            return Err(bad(format!("{vpath}.byteStride"), format!("{stride} for elements of {element} bytes")));
        }
        if a.count == 0 {
            return Err(bad(format!("{path}.count"), "must be at least 1"));
        }
        // The last element's end: offset + stride·(count−1) + element.
        let end = (a.count - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(element))
            .and_then(|x| x.checked_add(a.byte_offset))
            .filter(|&e| e <= data.len() as u64);
        if end.is_none() {
            return Err(bad(
                &path,
                format!(
                    "{} elements of {element} bytes from byte {} are past its buffer view's {} bytes",
                    a.count,
                    a.byte_offset,
                    data.len()
                ),
            ));
        }
        // Every element is inside `data` now; `count` is at most its length.
        let mut out = Vec::with_capacity(a.count as usize);
        for i in 0..a.count {
            let at = (a.byte_offset + i * stride) as usize;
            out.push((0..w).map(|k| decode(&data[at + k * size..at + (k + 1) * size], a.normalized)).collect());
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A small valid file: one float VEC3 accessor of two elements.
    fn small() -> Vec<u8> {
        let doc = serde_json::json!({
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": 24}],
            "bufferViews": [{"buffer": 0, "byteLength": 24}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"}],
        });
        let bin: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0].iter().flat_map(|x| x.to_le_bytes()).collect();
        container(&doc, &bin)
    }

    fn container(doc: &Value, bin: &[u8]) -> Vec<u8> {
        let mut json = serde_json::to_vec(doc).unwrap();
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut out = b"glTF".to_vec();
        out.extend(2u32.to_le_bytes());
        out.extend((total as u32).to_le_bytes());
        out.extend((json.len() as u32).to_le_bytes());
        out.extend(CHUNK_JSON.to_le_bytes());
        out.extend(json);
        out.extend((bin.len() as u32).to_le_bytes());
        out.extend(CHUNK_BIN.to_le_bytes());
        out.extend(bin);
        out
    }

    #[test]
    fn a_valid_accessor_reads() {
        let f = small();
        let g = read(&f, 1 << 20).unwrap();
        assert_eq!(g.rows(0, &["VEC3"]).unwrap(), vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        assert_eq!(g.rows(0, &["VEC4"]).unwrap_err().errors[0].path, "accessors[0].type");
        assert_eq!(g.rows(1, &["VEC3"]).unwrap_err().errors[0].path, "accessors[1]");
    }

    #[test]
    fn huge_counts_and_offsets_are_refused_without_allocating() {
        for (field, value) in [
            ("count", serde_json::json!(u64::MAX)),
            ("count", serde_json::json!(3)),
            ("byteOffset", serde_json::json!(u64::MAX - 3)),
            ("byteOffset", serde_json::json!(4)),
        ] {
            let mut doc = serde_json::json!({
                "asset": {"version": "2.0"},
                "buffers": [{"byteLength": 24}],
                "bufferViews": [{"buffer": 0, "byteLength": 24, "byteStride": 12}],
                "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"}],
            });
            doc["accessors"][0][field] = value;
            let f = container(&doc, &[0; 24]);
            let g = read(&f, 1 << 20).unwrap();
            assert_eq!(g.rows(0, &["VEC3"]).unwrap_err().status, 422, "{field}");
        }
        for (field, value) in [("byteOffset", u64::MAX), ("byteLength", u64::MAX), ("byteLength", 28)] {
            let mut doc = serde_json::json!({
                "asset": {"version": "2.0"},
                "buffers": [{"byteLength": 24}],
                "bufferViews": [{"buffer": 0, "byteLength": 24}],
                "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"}],
            });
            doc["bufferViews"][0][field] = value.into();
            let f = container(&doc, &[0; 24]);
            let g = read(&f, 1 << 20).unwrap();
            assert_eq!(g.rows(0, &["VEC3"]).unwrap_err().status, 422, "{field}");
        }
    }

    #[test]
    fn oversized_files_are_refused_before_parsing() {
        let f = small();
        let p = read(&f, f.len() - 1).unwrap_err();
        assert!(p.errors[0].reason.contains("the limit is"), "{p:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]

        /// Any truncation, any byte overwritten, any 32-bit field replaced:
        /// an answer or a 422, never a panic.
        #[test]
        fn hostile_files_never_panic(cut in 0usize..200, at in 0usize..200, byte in any::<u8>(), word in any::<u32>(), word_at in 0usize..50) {
            let mut f = small();
            if at < f.len() {
                f[at] = byte;
            }
            let w = (word_at * 4).min(f.len().saturating_sub(4));
            f[w..w + 4].copy_from_slice(&word.to_le_bytes());
            f.truncate(cut.min(f.len()));
            if let Ok(g) = read(&f, 1 << 20) {
                for i in 0..2 {
                    let _ = g.rows(i, &["VEC3", "SCALAR", "VEC4", "MAT4"]);
                }
            }
        }
    }
}
