//! `honeycut`: the command line. It parses arguments, wires the library crates together
//! and prints; every capability lives in a crate (see ARCHITECTURE.md).

mod commands;
mod machine_commands;
mod output;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "honeycut", version, about = "Cut precise shapes out of irregular honeycomb core", long_about = None)]
struct Cli {
    /// Print the figures as JSON on stdout (for scripts) instead of text.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate an irregular honeycomb block map (HOBE process) and save it as JSON.
    Generate(commands::GenerateArgs),
    /// Statistics of a block map, or the contours, areas and errors of a pattern.
    Inspect(commands::InspectArgs),
    /// Draw a block (and optionally a part placed on it, or a plan) to SVG or PNG.
    Render(commands::RenderArgs),
    /// Place a part on a block map, choose every cut and knife angle, write G-code.
    Plan(commands::PlanArgs),
    /// Run a G-code program on the machine twin: cycle time, plunges (faster than real time).
    Simulate(commands::SimulateArgs),
    /// Run a program on the twin or a GRBL/grblHAL controller: journal, safe stop, resume.
    Run(machine_commands::RunArgs),
    /// Serve the machine twin on a pseudo-terminal as a grblHAL controller (for any sender).
    TwinServe(machine_commands::TwinServeArgs),
    /// Scan a block with the (twin) camera: recognise nodes, walls and double walls into a block map.
    Scan(machine_commands::ScanArgs),
    /// Calibrate a camera's lens from pictures of a checkerboard (OpenCV), or check the
    /// procedure on the twin camera.
    Calibrate(machine_commands::CalibrateArgs),
    /// Simulate every cut of a plan (knife plunge on a physical model) and list the worst.
    Score(commands::ScoreArgs),
    /// In-plane compression test of a patch of core: curve and effective modulus.
    Compress(commands::CompressArgs),
    /// List the bundled test shapes (use them as `builtin:NAME`).
    Shapes,
    /// Run the pipeline as far as it reaches today on an embedded default, into a folder.
    Demo {
        /// Folder for the demo's files.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
        /// Seed of the generated block.
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let out = output::Output { json: cli.json };
    let result = match cli.command {
        Command::Generate(a) => commands::generate(&a, &out),
        Command::Inspect(a) => commands::inspect(&a, &out),
        Command::Render(a) => commands::render(&a, &out),
        Command::Plan(a) => commands::plan(&a, &out),
        Command::Simulate(a) => commands::simulate(&a, &out),
        Command::Run(a) => machine_commands::run(&a, &out),
        Command::TwinServe(a) => machine_commands::twin_serve(&a, &out),
        Command::Scan(a) => machine_commands::scan(&a, &out),
        Command::Calibrate(a) => machine_commands::calibrate(&a, &out),
        Command::Score(a) => commands::score(&a, &out),
        Command::Compress(a) => commands::compress(&a, &out),
        Command::Shapes => commands::shapes(&out),
        Command::Demo { out: dir, seed } => commands::demo(&dir, seed, &out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
