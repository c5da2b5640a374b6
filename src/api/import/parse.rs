//! A BVH reader: the HIERARCHY (joints, offsets, channels) and the MOTION
//! (frame count, frame time, one row of channel values per frame), every
//! error naming its line.

use crate::api::problem::Problem;
use nalgebra::{UnitQuaternion, Vector3};

/// Most joints a clip may have: motion-capture skeletons have up to a few
/// hundred (fingers, face), so more is not a skeleton.
pub const MAX_BVH_JOINTS: usize = 1024;

/// Most frames a clip sent to the service may have ([`parse_bvh_within`]):
/// 55 minutes at 30 Hz, 14 at 120 Hz — any one take — while bounding the
/// rows a body can make (a frame of one channel is two bytes of text).
pub const MAX_BVH_FRAMES: usize = 100_000;

/// Largest magnitude of any number in a clip (offsets, channel values,
/// centimetres or degrees): a billion is past any stage in millimetres and
/// any unwound angle, and keeps scaling and rotation arithmetic finite
/// (1e308° was read, and a root at ±1e308 became NaN after scaling).
pub const MAX_BVH_VALUE: f64 = 1.0e9;

/// One channel of a BVH joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along axis 0, 1, 2 (X, Y, Z).
    Position(usize),
    /// Rotation about axis 0, 1, 2 (X, Y, Z), degrees.
    Rotation(usize),
}

/// A joint of the clip.
#[derive(Debug, Clone)]
pub struct BvhJoint {
    /// Name as written.
    pub name: String,
    /// Parent index (earlier in the list).
    pub parent: Option<usize>,
    /// Offset from the parent, the file's units.
    pub offset: Vector3<f64>,
    /// Channels in the order listed.
    pub channels: Vec<Channel>,
    /// Index of this joint's first value in a frame row.
    pub first: usize,
}

/// A parsed clip.
#[derive(Debug, Clone)]
pub struct BvhClip {
    /// Joints, parents first (file order).
    pub joints: Vec<BvhJoint>,
    /// Seconds between frames.
    pub frame_time: f64,
    /// Channel values, one row per frame.
    pub frames: Vec<Vec<f64>>,
}

impl BvhClip {
    /// The joint named `name`, also when the file prefixes names with a
    /// namespace (`mixamorig:Hips` for `Hips`).
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .or_else(|| self.joints.iter().position(|j| j.name.rsplit_once(':').is_some_and(|(_, n)| n == name)))
    }

    /// Joint `j`'s local rotation at frame `f`: its rotation channels in
    /// the order listed, each about an axis of the joint's frame.
    pub fn local_rotation(&self, j: usize, f: usize) -> UnitQuaternion<f64> {
        let joint = &self.joints[j];
        let mut r = UnitQuaternion::identity();
        for (k, c) in joint.channels.iter().enumerate() {
            if let Channel::Rotation(a) = c {
                let axis = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()][*a];
                r *= UnitQuaternion::from_axis_angle(&axis, self.frames[f][joint.first + k].to_radians());
            }
        }
        r
    }

    /// Joint `j`'s local translation at frame `f`: its `OFFSET` plus its
    /// position channels, in the file's units.
    pub fn local_translation(&self, j: usize, f: usize) -> Vector3<f64> {
        let joint = &self.joints[j];
        let mut p = joint.offset;
        for (k, c) in joint.channels.iter().enumerate() {
            if let Channel::Position(a) = c {
                p[*a] += self.frames[f][joint.first + k];
            }
        }
        p
    }

    /// The clip's length, seconds (first frame at 0).
    pub fn duration(&self) -> f64 {
        (self.frames.len().saturating_sub(1)) as f64 * self.frame_time
    }
}

fn bad(line: usize, why: impl std::fmt::Display) -> Problem {
    Problem::new(422, "invalid-bvh", "Invalid BVH", format!("line {line}: {why}"))
}

fn number(line: usize, word: Option<&str>, what: &str) -> Result<f64, Problem> {
    let w = word.ok_or_else(|| bad(line, format!("{what} is missing")))?;
    let v: f64 = w.parse().map_err(|_| bad(line, format!("{what} '{w}' is not a number")))?;
    if v.is_finite() && v.abs() <= MAX_BVH_VALUE {
        Ok(v)
    } else {
        Err(bad(line, format!("{what} must be finite and within ±{MAX_BVH_VALUE:e}, got {w}")))
    }
}

/// Reads a BVH file.
///
/// # Errors
/// 422 naming the line of the first thing that is not BVH: an unknown
/// keyword, unbalanced braces, a bad number, a channel name other than
/// `[XYZ]position`/`[XYZ]rotation`, a frame row of the wrong length, a
/// frame count that does not match, a frame time that is not positive.
pub fn parse_bvh(text: &str) -> Result<BvhClip, Problem> {
    parse_bvh_within(text, usize::MAX)
}

/// [`parse_bvh`] of at most `max_frames` frames.
///
/// # Errors
/// Those of [`parse_bvh`], and 422 at the first frame row past the limit.
pub fn parse_bvh_within(text: &str, max_frames: usize) -> Result<BvhClip, Problem> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    match lines.next() {
        Some((_, "HIERARCHY")) => {}
        Some((n, _)) => return Err(bad(n, "a BVH file starts with HIERARCHY")),
        None => return Err(bad(1, "the file is empty")),
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    // Open braces: Some(joint) for a joint's block, None for an End Site's.
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut pending: Option<Option<usize>> = None;
    let mut width = 0;
    let mut last = 1;
    loop {
        let Some((n, line)) = lines.next() else { return Err(bad(last, "MOTION is missing")) };
        last = n;
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or("");
        match key {
            "ROOT" | "JOINT" => {
                if (key == "ROOT") != stack.is_empty() {
                    return Err(bad(n, "ROOT must be the outermost joint and JOINT inside another"));
                }
                if key == "ROOT" && !joints.is_empty() {
                    return Err(bad(n, "only one ROOT is supported"));
                }
                if joints.len() == MAX_BVH_JOINTS {
                    return Err(bad(n, format!("more than {MAX_BVH_JOINTS} joints")));
                }
                let name: Vec<&str> = words.collect();
                if name.is_empty() {
                    return Err(bad(n, format!("{key} needs a name")));
                }
                let parent = match stack.last() {
                    Some(Some(p)) => Some(*p),
                    Some(None) => return Err(bad(n, "an End Site cannot have joints")),
                    None => None,
                };
                joints.push(BvhJoint {
                    name: name.join(" "),
                    parent,
                    offset: Vector3::zeros(),
                    channels: Vec::new(),
                    first: width,
                });
                pending = Some(Some(joints.len() - 1));
            }
            "End" => pending = Some(None),
            "{" => {
                let Some(p) = pending.take() else { return Err(bad(n, "'{' without a joint before it")) };
                stack.push(p);
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(bad(n, "'}' without a matching '{'"));
                }
            }
            "OFFSET" => {
                let Some(&top) = stack.last() else { return Err(bad(n, "OFFSET outside a joint")) };
                let v = Vector3::new(
                    number(n, words.next(), "OFFSET x")?,
                    number(n, words.next(), "OFFSET y")?,
                    number(n, words.next(), "OFFSET z")?,
                );
                if let Some(j) = top {
                    joints[j].offset = v;
                }
            }
            "CHANNELS" => {
                let Some(&Some(j)) = stack.last() else { return Err(bad(n, "CHANNELS outside a joint")) };
                let count = number(n, words.next(), "the channel count")?;
                let names: Vec<&str> = words.collect();
                if count != names.len() as f64 {
                    return Err(bad(n, format!("CHANNELS says {count} but lists {}", names.len())));
                }
                // Each of the six at most once: a joint has three axes to
                // move along and three to turn about. (A clip declaring
                // 450,000 channels on one joint held a worker 13.7 s.)
                if names.len() > 6 {
                    return Err(bad(
                        n,
                        format!(
                            "CHANNELS lists {} channels; a joint has at most 6 (X/Y/Z position and rotation)",
                            names.len()
                        ),
                    ));
                }
                let mut channels = Vec::with_capacity(names.len());
                for &c in &names {
                    let axis = match c.get(..1) {
                        Some("X" | "x") => 0,
                        Some("Y" | "y") => 1,
                        Some("Z" | "z") => 2,
                        _ => return Err(bad(n, format!("unknown channel '{c}'"))),
                    };
                    channels.push(match c[1..].to_ascii_lowercase().as_str() {
                        "position" => Channel::Position(axis),
                        "rotation" => Channel::Rotation(axis),
                        _ => return Err(bad(n, format!("unknown channel '{c}'"))),
                    });
                }
                if let Some(k) = (0..channels.len()).find(|&k| channels[..k].contains(&channels[k])) {
                    return Err(bad(n, format!("channel '{}' appears twice: each may appear once", names[k])));
                }
                joints[j].first = width;
                width += channels.len();
                joints[j].channels = channels;
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(bad(n, "MOTION before the hierarchy's braces close"));
                }
                break;
            }
            other => return Err(bad(n, format!("unexpected '{other}' in the hierarchy"))),
        }
    }
    if joints.is_empty() {
        return Err(bad(last, "the hierarchy has no ROOT"));
    }
    // Channel offsets follow file order, which CHANNELS lines may not
    // (a JOINT's CHANNELS after its children's is unusual but legal).
    let mut at = 0;
    for j in &mut joints {
        j.first = at;
        at += j.channels.len();
    }
    let (n, line) = lines.next().ok_or_else(|| bad(last, "Frames: is missing"))?;
    let count = line.strip_prefix("Frames:").ok_or_else(|| bad(n, "expected 'Frames: N'"))?.trim();
    let count: usize = count.parse().map_err(|_| bad(n, format!("frame count '{count}' is not a whole number")))?;
    let (n, line) = lines.next().ok_or_else(|| bad(n, "Frame Time: is missing"))?;
    let ft = line.strip_prefix("Frame Time:").ok_or_else(|| bad(n, "expected 'Frame Time: SECONDS'"))?.trim();
    let frame_time = number(n, Some(ft), "the frame time")?;
    if frame_time <= 0.0 {
        return Err(bad(n, format!("the frame time must be positive, got {frame_time}")));
    }
    let mut frames = Vec::with_capacity(count.min(max_frames).min(1 << 16));
    for (n, line) in lines {
        if frames.len() == max_frames {
            return Err(bad(n, format!("more than {max_frames} frames; split the clip")));
        }
        let row: Vec<f64> =
            line.split_whitespace().map(|w| number(n, Some(w), "a channel value")).collect::<Result<_, _>>()?;
        if row.len() != at {
            return Err(bad(n, format!("a frame has {} values; the hierarchy has {at} channels", row.len())));
        }
        frames.push(row);
    }
    if frames.len() != count || count == 0 {
        return Err(bad(last, format!("'Frames: {count}' but {} frame rows", frames.len())));
    }
    Ok(BvhClip { joints, frame_time, frames })
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLIP: &str = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 90 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n  JOINT mixamorig:Spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n0 90 0 0 0 0 10 20 30\n1 90 0 0 0 0 -10 0 45\n";

    #[test]
    fn a_small_clip_parses() {
        let c = parse_bvh(CLIP).unwrap();
        assert_eq!(c.joints.len(), 2);
        assert_eq!(c.joints[1].parent, Some(0));
        assert_eq!(c.joints[1].first, 6);
        assert_eq!(c.joint("Spine"), Some(1), "namespace prefixes are ignored");
        assert_eq!(c.duration(), 0.5);
        let r = c.local_rotation(1, 0);
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 10f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians());
        assert!(r.angle_to(&expected) < 1e-12);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("", "line 1: the file is empty"),
            (
                &CLIP.replace("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation Wrotation"),
                "line 9: unknown channel 'Wrotation'",
            ),
            (&CLIP.replace("-10 0 45", "-10 0"), "line 20: a frame has 8 values; the hierarchy has 9 channels"),
            (&CLIP.replace("Frames: 2", "Frames: 3"), "'Frames: 3' but 2 frame rows"),
            (&CLIP.replace("Frame Time: 0.5", "Frame Time: 0"), "line 18: the frame time must be positive, got 0"),
            (&CLIP.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), "line 8: OFFSET y 'ten' is not a number"),
            (
                &CLIP.replace("3 Zrotation Xrotation Yrotation", &format!("7{}", " Xrotation".repeat(7))),
                "line 9: CHANNELS lists 7 channels; a joint has at most 6",
            ),
            (
                &CLIP.replace("3 Zrotation Xrotation Yrotation", "3 Zrotation Xrotation Zrotation"),
                "line 9: channel 'Zrotation' appears twice",
            ),
            (
                &CLIP.replace("-10 0 45", "-10 0 1e308"),
                "line 20: a channel value must be finite and within ±1e9, got 1e308",
            ),
            (&CLIP.replace("OFFSET 0 90 0", "OFFSET 0 -2e9 0"), "must be finite and within ±1e9, got -2e9"),
        ];
        for (text, want) in cases {
            let p = parse_bvh(text).unwrap_err();
            assert_eq!(p.status, 422);
            assert!(p.detail.contains(want), "{want}: {}", p.detail);
        }
    }
}
