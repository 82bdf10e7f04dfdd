//! `honeycut`: the command line. It parses arguments into the workflows' requests, runs
//! them and prints their reports; every workflow lives in the `workflows` crate (see
//! ARCHITECTURE.md).

mod args;
mod output;

use anyhow::{bail, Context, Result};
use args::*;
use clap::{Parser, Subcommand};
use output::Output;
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
    Generate(GenerateArgs),
    /// Statistics of a block map, or the contours, areas and errors of a pattern.
    Inspect(InspectArgs),
    /// Draw a block (and optionally a part placed on it, or a plan) to SVG or PNG.
    Render(RenderArgs),
    /// Place a part on a block map, choose every cut and knife angle, write G-code.
    Plan(PlanArgs),
    /// Run a G-code program on the machine twin: cycle time, plunges (faster than real time).
    Simulate(SimulateArgs),
    /// Run a program on the twin or a GRBL/grblHAL controller: journal, safe stop, resume.
    Run(RunArgs),
    /// What a controller is and where it stands: firmware, axes, state, the position in
    /// machine and work coordinates, its travel; optionally unlock, home or reset first.
    Connect(ConnectArgs),
    /// Serve the machine twin on a pseudo-terminal as a grblHAL controller (for any sender).
    TwinServe(TwinServeArgs),
    /// Scan a block with the (twin) camera: recognise nodes, walls and double walls into a block map.
    Scan(ScanArgs),
    /// Calibrate a camera's lens from pictures of a checkerboard (OpenCV), or check the
    /// procedure on the twin camera.
    Calibrate(CalibrateArgs),
    /// Simulate every cut of a plan (knife plunge on a physical model) and list the worst.
    Score(ScoreArgs),
    /// In-plane compression test of a patch of core: curve and effective modulus.
    Compress(CompressArgs),
    /// Why the physics scorer places a cut where it does: one square plunge at each
    /// distance from a node of a regular block's wall, the damage and its terms.
    NodeDistance(NodeDistanceArgs),
    /// Validate the planner on blocks of core (presets, your own --params, recorded maps):
    /// plan, check, Monte Carlo, score and cut every run on the twin; clean, came free with
    /// flagged problems, failed, with intervals, and one command per run listed.
    Validate(ValidateArgs),
    /// Combine the shards of a study (`validate --shard I/N`) into the study.
    Merge(MergeArgs),
    /// Tune a setting: the same study at every value of it (`--set key=FROM:TO:STEP`),
    /// side by side, with plots and a recommendation.
    Sweep(SweepArgs),
    /// List the bundled test shapes (use them as `builtin:NAME`).
    Shapes,
    /// Open the operator console: Machine, Load, Scan, Plan, Validate, Simulate and Start
    /// in one window (on the twin, or a controller on a serial port).
    Console(ConsoleArgs),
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

fn run(command: Command, out: &Output) -> Result<()> {
    use workflows::*;
    match command {
        Command::Generate(a) => {
            let r = generate::GenerateRequest::from(&a);
            if a.print_params {
                let params = serde_json::to_string_pretty(&generate::params_of(&r)?)?;
                return out.print(&format!("{params}\n"));
            }
            out.report(&generate::generate(&r, out)?)
        }
        Command::Inspect(a) => out.report(&inspect::inspect(&a.file, &(&a.pattern).into())?),
        Command::Render(a) => out.report(&picture::render(&(&a).into(), out)?),
        Command::Plan(a) => {
            let r = plan::PlanRequest::from(&a);
            if a.print_settings {
                return out.print(&plan::settings_of(&r)?.to_toml());
            }
            let report = plan::plan(&r, out)?;
            out.report(&report)?;
            if !report.problems.is_empty() && !a.allow_problems {
                bail!(
                    "{} problem point(s) remain (listed above); the plan was still written — check them, then pass --allow-problems to accept them",
                    report.problems.len()
                );
            }
            Ok(())
        }
        Command::Simulate(a) => out.report(&simulate::simulate(&(&a).into(), out)?),
        Command::Run(a) => out.report(&machine::run(&(&a).try_into()?, out)?),
        Command::Connect(a) => out.report(&workflows::controller::connect(&(&a).into())?),
        Command::TwinServe(a) => {
            let r = machine::TwinServeRequest::from(&a);
            if !out.json {
                let speed = if a.speed > 0.0 {
                    a.speed.to_string()
                } else {
                    "∞".into()
                };
                let kind = if r.grbl11 {
                    "GRBL 1.1 (X Y Z, unlisted)"
                } else {
                    "grblHAL"
                };
                eprintln!(
                    "twin-serve: {kind} twin on {} ({} baud, {speed}× real time); Ctrl-C stops",
                    r.link.display(),
                    a.baud
                );
            }
            out.report(&machine::twin_serve(&r, out)?)
        }
        Command::Scan(a) => out.report(&scan::scan(&(&a).into(), out)?),
        Command::Calibrate(a) => out.report(&scan::calibrate(&(&a).into(), out)?),
        Command::Score(a) => out.report(&score::score(&(&a).into(), out)?),
        Command::Compress(a) => out.report(&compress::compress(&(&a).into(), out)?),
        Command::NodeDistance(a) => {
            out.report(&workflows::node_distance::node_distance(&(&a).into(), out)?)
        }
        Command::Validate(a) if a.plan.is_some() => {
            let report = risk::plan_risk(&a.plan_risk()?, out)?;
            out.report(&report)?;
            if !report.go {
                bail!("the plan is a no-go (above); fix the cuts at risk, or accept the risk with higher --max-cut-risk / --max-job-risk");
            }
            Ok(())
        }
        Command::Validate(a) => out.report(&validate::validate(&(&a).into(), out)?),
        Command::Merge(a) => out.report(&validate::merge(&a.shards, &a.out)?),
        Command::Sweep(a) => out.report(&sweep::sweep(&(&a).try_into()?, out)?),
        Command::Shapes => out.report(&inspect::shapes()?),
        Command::Console(a) => console::run((&a).into()).map_err(anyhow::Error::msg),
        Command::Demo { out: dir, seed } => {
            let report = demo::demo(&dir, seed, out, &mut |step| {
                if !out.json {
                    let _ = out.print(&step.to_string());
                }
            })?;
            if out.json {
                out.print(&format!("{}\n", serde_json::to_string_pretty(&report)?))?;
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let out = Output::new(cli.json, workflows::Cancel::new());
    // Ctrl-C asks the running workflow to stop: a job on a machine ends with the safe
    // stop (knife up) and its journal; twin-serve stops serving.
    let stop = out.stop.clone();
    let result = ctrlc::set_handler(move || stop.set())
        .context("cannot catch Ctrl-C")
        .and_then(|()| run(cli.command, &out));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", describe(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, each said once ([`workflows::in_words`]).
fn describe(e: &anyhow::Error) -> String {
    workflows::in_words(e.as_ref())
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_the_message_already_says_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = anyhow::Error::from(workflows::Error::File {
            path: "out/plot.svg".into(),
            what: "cannot write",
            source: io,
        });
        assert_eq!(
            super::describe(&e),
            "out/plot.svg: cannot write: No such file or directory"
        );
        // A context above a cause it does not repeat keeps both.
        let e = anyhow::anyhow!("the port is busy").context("connecting to /dev/ttyUSB0");
        assert_eq!(
            super::describe(&e),
            "connecting to /dev/ttyUSB0: the port is busy"
        );
    }
}
