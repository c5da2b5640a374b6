//! `viapoint`: serve (the default), or answer one plan or mobility request
//! from a file. Parses settings and hands over; the work lives in the library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use viapoint::api::Engine;
use viapoint::service::{self, Settings};

/// mimalloc serves the worker threads' many short-lived allocations from
/// per-thread pages and gives freed pages back to the system; the figures
/// against the system allocator are in BENCHMARKS.md.
#[cfg(feature = "mimalloc")]
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
    /// Plan one request (JSON file, `-` for stdin); prints the response of POST /v1/plan.
    Plan {
        /// Request file, or `-` for standard input.
        file: PathBuf,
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
    let cli = Cli::parse();
    let settings = match cli.command {
        Some(Command::Plan { file, pretty }) => return viapoint::cli::plan(&Engine::default(), &file, pretty),
        Some(Command::Mobility { file, pretty }) => return viapoint::cli::mobility(&Engine::default(), &file, pretty),
        Some(Command::Serve(settings)) => *settings,
        None => Settings::parse_default(),
    };
    service::init_tracing(&settings);
    service::serve(settings)
}
