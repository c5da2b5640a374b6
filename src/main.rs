//! `viapoint`: serve (the default), or answer one plan or mobility request
//! from a file. Parses settings and hands over; the work lives in the library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use viapoint::api::export::ExportFormat;
use viapoint::api::Engine;
use viapoint::service::{self, Settings};

/// mimalloc serves the worker threads' many short-lived allocations from
/// per-thread pages; built without its transparent-huge-page advice
/// (Cargo.toml) and set by `allocator::tune` to give freed pages back at
/// once. The figures against the system allocator are in BENCHMARKS.md.
#[cfg(feature = "mimalloc")]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's settings for a long-running service (docs/service.md,
/// "Allocator"; measured with loadtest/rss_after_peak.py).
#[cfg(feature = "mimalloc")]
mod allocator {
    use std::ffi::{c_int, c_long};

    /// `mi_option_purge_delay` of `mi_option_t` in mimalloc.h (the same in
    /// mimalloc 2 and 3; checked by the test below against its default).
    const MI_OPTION_PURGE_DELAY: c_int = 15;

    extern "C" {
        // Part of the mimalloc library the `mimalloc` crate links.
        #[cfg(test)]
        fn mi_option_get(option: c_int) -> c_long;
        fn mi_option_set(option: c_int, value: c_long);
    }

    /// Freed memory goes back to the system at once rather than after
    /// mimalloc's purge delay (1 s): delayed purges are carried out on later
    /// allocator activity, so a service idle after a peak kept tens of MiB
    /// (measured). `MIMALLOC_PURGE_DELAY` in the environment still decides
    /// when set.
    pub fn tune() {
        if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
            // SAFETY: sets one of mimalloc's options, which it reads atomically; any thread may.
            unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, 0) };
        }
    }

    /// The purge delay in force, milliseconds.
    #[cfg(test)]
    pub fn purge_delay_ms() -> c_long {
        // SAFETY: reads one of mimalloc's options.
        unsafe { mi_option_get(MI_OPTION_PURGE_DELAY) }
    }

    #[cfg(test)]
    mod tests {
        #[test]
        fn the_purge_delay_is_the_option_set() {
            if std::env::var_os("MIMALLOC_PURGE_DELAY").is_some() {
                return;
            }
            // mimalloc 3's default delay, 1000 ms (10 in mimalloc 2): the
            // index names that option.
            assert!(matches!(super::purge_delay_ms(), 1000 | 10), "{}", super::purge_delay_ms());
            super::tune();
            assert_eq!(super::purge_delay_ms(), 0);
        }
    }
}

#[derive(Parser)]
#[command(name = "viapoint", version, about = "Collision-free keyframe animation of human arms, the way people move")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP service (the default with no subcommand).
    Serve(Box<Settings>),
    /// Plan one request (JSON file, `-` for stdin); prints the response of POST /v1/plan,
    /// or writes it as glTF or BVH for game engines. A glTF scene (.glb) with a rig is
    /// planned as it is and written back corrected with -o.
    Plan {
        /// Request file (JSON, or a .glb scene), or `-` for standard input.
        file: PathBuf,
        /// For a .glb scene: write the scene with the animation `corrected` added here.
        #[arg(short = 'o', long, value_name = "OUT.glb")]
        output: Option<PathBuf>,
        /// For a .glb scene: the bone map, `adult-50th` (default), `mixamo`, `rigify`,
        /// `cmu`, `unity` (Unity's humanoid bone names), `vrm` (the avatar's own VRM
        /// humanoid extension), or a JSON file.
        #[arg(long)]
        map: Option<String>,
        /// For a .glb scene: the animation to plan, by name (default: the first).
        #[arg(long)]
        animation: Option<String>,
        /// For a .glb scene: keyframe times, seconds, comma-separated (default: the
        /// animation's own).
        #[arg(long, value_name = "T,T,...", allow_hyphen_values = true)]
        times: Option<String>,
        /// For a .glb scene: mesh nodes to plan as obstacles, by name, comma-separated
        /// (besides those marked with the custom property `viapoint` = `obstacle`).
        #[arg(long, value_name = "NAME,NAME,...")]
        obstacles: Option<String>,
        /// For a .glb scene: a plan option, as a JSON request's `options` takes it
        /// (`--option clearance=0.02`); repeat for more (over the file's
        /// `extras.viapoint_options`).
        #[arg(long = "option", value_name = "KEY=VALUE")]
        options: Vec<String>,
        /// Indent the output.
        #[arg(long)]
        pretty: bool,
        /// Also write the plan as binary glTF 2.0 (.glb) to this file (`-`: to standard
        /// output, instead of the JSON).
        #[arg(long, value_name = "OUT.glb")]
        gltf: Option<PathBuf>,
        /// Also write the corrected motion as BVH to this file (`-`: to standard output,
        /// instead of the JSON).
        #[arg(long, value_name = "OUT.bvh")]
        bvh: Option<PathBuf>,
        /// Frame rate of --gltf and --bvh, Hz (default 30).
        #[arg(long, value_name = "HZ")]
        rate_hz: Option<f64>,
    },
    /// Keyframes for adult-50th from a BVH motion-capture clip, at the times named;
    /// prints `{"keyframes": [...]}` (docs/engines.md).
    ImportBvh {
        /// The BVH clip, or `-` for standard input.
        clip: PathBuf,
        /// Bone map: `cmu`, `mixamo`, or a JSON file (see docs/engines.md).
        #[arg(long)]
        map: String,
        /// Times, seconds from the clip's first frame, comma-separated, increasing.
        #[arg(long, value_name = "T,T,...", allow_hyphen_values = true)]
        times: String,
        /// Also write each keyframe's `root` (the figure placed and turned as the clip's
        /// root bone), in glTF axes and metres.
        #[arg(long)]
        root: bool,
        /// The clip's length unit in metres, for --root (default 1; centimetres 0.01,
        /// CMU's 0.056444).
        #[arg(long, value_name = "METRES", allow_hyphen_values = true)]
        scale: Option<f64>,
        /// Indent the output.
        #[arg(long)]
        pretty: bool,
    },
    /// Mobility of one arm posture; prints the response of POST /v1/mobility.
    Mobility {
        /// Request file, or `-` for standard input.
        file: PathBuf,
        /// Indent the output.
        #[arg(long)]
        pretty: bool,
    },
}

fn main() -> ExitCode {
    #[cfg(feature = "mimalloc")]
    allocator::tune();
    let cli = Cli::parse();
    let settings = match cli.command {
        Some(Command::Plan { file, output, map, animation, times, obstacles, options, pretty, gltf, bvh, rate_hz }) => {
            let rig = viapoint::cli::RigArgs { output, map, animation, times, obstacles, options };
            if rig.given() || viapoint::cli::is_glb(&file) {
                return viapoint::cli::plan_glb(&Engine::default(), &file, rig, rate_hz, pretty);
            }
            let outputs: Vec<(ExportFormat, PathBuf)> = [(ExportFormat::Gltf, gltf), (ExportFormat::Bvh, bvh)]
                .into_iter()
                .filter_map(|(f, o)| Some((f, o?)))
                .collect();
            if outputs.is_empty() {
                if rate_hz.is_some() {
                    eprintln!("viapoint: --rate-hz sets the frame rate of --gltf and --bvh; give one of them");
                    return ExitCode::from(viapoint::cli::EXIT_INVALID);
                }
                return viapoint::cli::plan(&Engine::default(), &file, pretty);
            }
            return viapoint::cli::export(&Engine::default(), &file, &outputs, rate_hz, pretty);
        }
        Some(Command::ImportBvh { clip, map, times, root, scale, pretty }) => {
            return viapoint::cli::import_bvh(&clip, &map, &times, (root, scale), pretty)
        }
        Some(Command::Mobility { file, pretty }) => return viapoint::cli::mobility(&Engine::default(), &file, pretty),
        Some(Command::Serve(settings)) => *settings,
        None => Settings::parse_default(),
    };
    service::init_tracing(&settings);
    service::serve(settings)
}
