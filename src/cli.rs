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
