//! The `plan` and `mobility` subcommands: the same answers as `POST /v1/plan`
//! and `POST /v1/mobility`, from a file or standard input; `plan --gltf` and
//! `plan --bvh` write the plan for game engines instead (docs/engines.md).

use crate::api::export::ExportFormat;
use crate::api::problem::Problem;
use crate::api::Engine;
use serde::Serialize;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit code for input that breaks the contract.
pub const EXIT_INVALID: u8 = 2;

/// Exit code when an output file cannot be written.
pub const EXIT_IO: u8 = 1;

/// Reads `path` (`-` for stdin).
fn read_input(path: &Path) -> Result<Vec<u8>, String> {
    if path == Path::new("-") {
        let mut buf = Vec::new();
        std::io::stdin().read_to_end(&mut buf).map_err(|e| format!("cannot read standard input: {e}"))?;
        Ok(buf)
    } else {
        std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
    }
}

fn run<T: Serialize>(path: &Path, pretty: bool, f: impl FnOnce(&[u8]) -> Result<T, Problem>) -> ExitCode {
    let result = read_input(path)
        .map_err(|msg| Problem::new(400, "unreadable-input", "Unreadable input", msg))
        .and_then(|body| f(&body));
    match result {
        Ok(v) => {
            let text = if pretty { serde_json::to_string_pretty(&v) } else { serde_json::to_string(&v) };
            // Plans hold only finite numbers and strings: serialising cannot fail.
            let text = text.expect("answers serialise");
            // A closed stdout (e.g. `| head`) is not worth a panic.
            let _ = writeln!(std::io::stdout().lock(), "{text}");
            ExitCode::SUCCESS
        }
        Err(p) => {
            eprintln!("{}", p.to_json());
            ExitCode::from(EXIT_INVALID)
        }
    }
}

/// `viapoint plan FILE`: prints the plan JSON; exit 0 also for `unresolved`,
/// 2 with a problem object on stderr for invalid input.
pub fn plan(engine: &Engine, path: &Path, pretty: bool) -> ExitCode {
    run(path, pretty, |b| engine.plan_bytes(b))
}

/// `viapoint mobility FILE`: prints the mobility JSON.
pub fn mobility(engine: &Engine, path: &Path, pretty: bool) -> ExitCode {
    run(path, pretty, |b| engine.mobility_bytes(b))
}

/// `viapoint plan FILE --gltf OUT --bvh OUT [--rate-hz HZ] [--pretty]`:
/// plans once and writes the plan in each format asked for, with a
/// one-line summary per file on stderr; the JSON answer is printed on
/// stdout as without them, unless an export writes there (`-`, at most
/// one). Exit 0 also for `unresolved`; 2 with a problem on stderr for
/// invalid input (the rate included); 1 when a file cannot be written.
pub fn export(
    engine: &Engine,
    path: &Path,
    outputs: &[(ExportFormat, PathBuf)],
    rate_hz: Option<f64>,
    pretty: bool,
) -> ExitCode {
    let to_stdout = outputs.iter().filter(|(_, o)| o == Path::new("-")).count();
    if to_stdout > 1 {
        eprintln!("viapoint: at most one of --gltf and --bvh can write to standard output (-)");
        return ExitCode::from(EXIT_INVALID);
    }
    let formats: Vec<ExportFormat> = outputs.iter().map(|(f, _)| *f).collect();
    let result = read_input(path)
        .map_err(|msg| Problem::new(400, "unreadable-input", "Unreadable input", msg))
        .and_then(|body| engine.export(&body, &formats, rate_hz, "--rate-hz"));
    let exports = match result {
        Ok(e) => e,
        Err(p) => {
            eprintln!("{}", p.to_json());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let status = serde_json::to_value(exports.plan.status).ok().and_then(|v| v.as_str().map(str::to_owned));
    for ((format, out), bytes) in outputs.iter().zip(&exports.files) {
        let written =
            if out == Path::new("-") { std::io::stdout().lock().write_all(bytes) } else { std::fs::write(out, bytes) };
        if let Err(e) = written {
            eprintln!("viapoint: cannot write {}: {e}", out.display());
            return ExitCode::from(EXIT_IO);
        }
        eprintln!(
            "viapoint: wrote {} ({}, {} bytes at {} Hz); plan {}",
            out.display(),
            format.media_type(),
            bytes.len(),
            rate_hz.unwrap_or(crate::api::export::DEFAULT_RATE_HZ),
            status.as_deref().unwrap_or_default()
        );
    }
    if to_stdout == 0 {
        let text =
            if pretty { serde_json::to_string_pretty(&exports.plan) } else { serde_json::to_string(&exports.plan) };
        // Plans hold only finite numbers and strings: serialising cannot fail.
        let _ = writeln!(std::io::stdout().lock(), "{}", text.expect("answers serialise"));
    }
    ExitCode::SUCCESS
}

/// `viapoint import-bvh CLIP.bvh --map cmu|mixamo|MAP.json --times T,T,…
/// [--root [--scale METRES]]`: prints `{"keyframes": [...]}` for
/// `adult-50th` (ready to merge into a plan request; with `--root` each has
/// its `root`) and, on stderr, every angle that had to be clamped into its
/// limits. Exit 2 with a problem on stderr for an unreadable clip, map,
/// time list or scale.
pub fn import_bvh(clip: &Path, map: &str, times: &str, (root, scale): (bool, Option<f64>), pretty: bool) -> ExitCode {
    use crate::api::import::{self, parse::parse_bvh, BoneMap};
    let result = (|| -> Result<import::Imported, Problem> {
        let unreadable = |msg: String| Problem::new(400, "unreadable-input", "Unreadable input", msg);
        let scale = import::root_scale(root, scale, "--scale")?;
        let text = String::from_utf8(read_input(clip).map_err(unreadable)?)
            .map_err(|_| Problem::new(422, "invalid-bvh", "Invalid BVH", "the clip is not UTF-8 text"))?;
        let clip = parse_bvh(&text)?;
        let map: BoneMap = match import::builtin_map(map) {
            Some(m) => m,
            None if map.ends_with(".json") || Path::new(map).exists() => {
                let bytes = std::fs::read(map).map_err(|e| unreadable(format!("cannot read the map {map}: {e}")))?;
                crate::api::parse_json(&bytes)?
            }
            None => {
                return Err(Problem::field(
                    "map",
                    format!("'{map}' is neither a built-in map ({}) nor a JSON file", import::BUILTIN_MAPS.join(", ")),
                ))
            }
        };
        let times = times
            .split(',')
            .enumerate()
            .map(|(k, t)| {
                t.trim().parse::<f64>().map_err(|_| {
                    Problem::field(format!("times[{k}]"), format!("'{}' is not a number of seconds", t.trim()))
                })
            })
            .collect::<Result<Vec<f64>, Problem>>()?;
        // The built-in skeleton is valid (a unit test pins it).
        let sk = crate::core::skeleton::builtin(crate::api::DEFAULT_SKELETON).expect("the built-in skeleton");
        let imported = import::import_with(&sk, &clip, &map, &times, scale)?;
        import::check_roots(&imported, crate::core::limits::Limits::default().max_abs_coordinate, "--scale")?;
        Ok(imported)
    })();
    match result {
        Ok(imported) => {
            for c in &imported.clamped {
                eprintln!(
                    "viapoint: at {} s, {}.{} {:.3}° is outside its limits; kept {}°",
                    c.time, c.joint, c.dof, c.asked, c.kept
                );
            }
            #[derive(Serialize)]
            struct Out<'a> {
                keyframes: &'a [import::ImportedKeyframe],
            }
            let out = Out { keyframes: &imported.keyframes };
            let text = if pretty { serde_json::to_string_pretty(&out) } else { serde_json::to_string(&out) };
            // Keyframes hold finite numbers and names: serialising cannot fail.
            let _ = writeln!(std::io::stdout().lock(), "{}", text.expect("keyframes serialise"));
            ExitCode::SUCCESS
        }
        Err(p) => {
            eprintln!("{}", p.to_json());
            ExitCode::from(EXIT_INVALID)
        }
    }
}

/// The `plan` flags of a glTF scene.
#[derive(Debug, Clone, Default)]
pub struct RigArgs {
    /// `-o`: where the corrected scene goes.
    pub output: Option<PathBuf>,
    /// `--map`: a built-in map's name or a JSON file.
    pub map: Option<String>,
    /// `--animation`.
    pub animation: Option<String>,
    /// `--times`.
    pub times: Option<String>,
    /// `--obstacles`: mesh nodes to plan as obstacles, by name.
    pub obstacles: Option<String>,
    /// `--option KEY=VALUE`, each a plan option.
    pub options: Vec<String>,
}

impl RigArgs {
    /// Whether any flag of a glTF scene was given.
    pub fn given(&self) -> bool {
        self.output.is_some()
            || self.map.is_some()
            || self.animation.is_some()
            || self.times.is_some()
            || self.obstacles.is_some()
            || !self.options.is_empty()
    }
}

/// Whether `path` is a file that starts as binary glTF does.
pub fn is_glb(path: &Path) -> bool {
    let mut magic = [0u8; 4];
    path != Path::new("-")
        && std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok()
        && &magic == b"glTF"
}

/// `viapoint plan SCENE.glb -o CORRECTED.glb [--map M] [--animation A]
/// [--times T,…] [--obstacles NAME,…] [--option KEY=VALUE]… [--rate-hz HZ]`: plans the rig of a glTF scene and writes
/// the scene with the animation `corrected` added; prints the plan JSON.
/// Exit 0 also for `unresolved`; 2 with a problem on stderr for a scene
/// or flags that do not read; 1 when the file cannot be written.
pub fn plan_glb(engine: &Engine, path: &Path, args: RigArgs, rate_hz: Option<f64>, pretty: bool) -> ExitCode {
    use crate::api::rig::{self, RigQuery};
    let Some(output) = args.output.clone() else {
        eprintln!("viapoint: a glTF scene is answered as a file: give -o OUT.glb");
        return ExitCode::from(EXIT_INVALID);
    };
    let result = (|| -> Result<(Vec<u8>, crate::api::response::Plan), Problem> {
        let unreadable = |msg: String| Problem::new(400, "unreadable-input", "Unreadable input", msg);
        let bytes = read_input(path).map_err(unreadable)?;
        let map = match args.map.as_deref() {
            None => None,
            Some(m) if rig::RIG_MAPS.contains(&m) || m.trim_start().starts_with('{') => Some(rig::parse_map(m)?),
            Some(m) if m.ends_with(".json") || Path::new(m).exists() => {
                let text =
                    std::fs::read_to_string(m).map_err(|e| unreadable(format!("cannot read the map {m}: {e}")))?;
                Some(rig::parse_map(&text)?)
            }
            Some(m) => Some(rig::parse_map(m)?),
        };
        let times = args.times.as_deref().map(|t| rig::parse_times(t, "--times")).transpose()?;
        let obstacles = args.obstacles.as_deref().map(|n| rig::parse_names(n, "--obstacles")).transpose()?;
        let names = rig::option_names();
        let mut options = serde_json::Map::new();
        for o in &args.options {
            let (key, value) = o.split_once('=').unwrap_or((o.as_str(), ""));
            if !names.iter().any(|n| n == key) {
                return Err(Problem::field(
                    "--option",
                    format!(
                        "unknown plan option '{key}'; the options are {}{}",
                        names.join(", "),
                        crate::core::error::did_you_mean(key, names.iter().map(String::as_str))
                    ),
                ));
            }
            if options.insert(key.to_owned(), rig::parse_option(key, value)?).is_some() {
                return Err(Problem::field(key, "given twice: give it once"));
            }
        }
        let query = RigQuery { map, animation: args.animation.clone(), times, rate_hz, obstacles, options };
        engine.plan_glb(&bytes, &query, rig::MAX_RIG_BYTES)
    })();
    let (file, plan) = match result {
        Ok(v) => v,
        Err(p) => {
            eprintln!("{}", p.to_json());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let written = if output == Path::new("-") {
        std::io::stdout().lock().write_all(&file)
    } else {
        std::fs::write(&output, &file)
    };
    if let Err(e) = written {
        eprintln!("viapoint: cannot write {}: {e}", output.display());
        return ExitCode::from(EXIT_IO);
    }
    let status = serde_json::to_value(plan.status).ok().and_then(|v| v.as_str().map(str::to_owned));
    eprintln!(
        "viapoint: wrote {} (model/gltf-binary, {} bytes); plan {}",
        output.display(),
        file.len(),
        status.as_deref().unwrap_or_default()
    );
    if output != Path::new("-") {
        let text = if pretty { serde_json::to_string_pretty(&plan) } else { serde_json::to_string(&plan) };
        // Plans hold only finite numbers and strings: serialising cannot fail.
        let _ = writeln!(std::io::stdout().lock(), "{}", text.expect("answers serialise"));
    }
    ExitCode::SUCCESS
}
