//! `game`: the seed scene in a window (the default), or rendered headless
//! with `game render`; `game stress` reports numerical stability; `game
//! schedule` prints the order of a frame's systems; `game calibrate`
//! measures the frontier `--budget-ms` runs on. Exit codes:
//! 0 success, 1 a `stress --check` over its limits, 2 invalid input (bad flags
//! or values, no display), 3 a failure at run time (no adapter, GPU error, I/O).

mod accuracy_cmd;
mod bench_cmd;
mod budget_cmd;
mod calibrate_cmd;
mod cli;
mod controls;
mod fonts;
mod output;
mod panel;
mod perf_cmd;
mod plots;
mod render_cmd;
mod scene_cmd;
mod schedule_cmd;
mod script;
mod stress_cmd;
mod window;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("warn,engine=info,game=info,egui_wgpu=error"),
    )
    .init();
    let cli = cli::Cli::parse();
    let result = match cli.command {
        Some(cli::Command::Render(args)) => render_cmd::run(&args),
        Some(cli::Command::Stress(args)) => stress_cmd::run(&args),
        Some(cli::Command::Bench(args)) => bench_cmd::run(&args),
        Some(cli::Command::Scene(args)) => scene_cmd::run(&args),
        Some(cli::Command::Schedule(args)) => schedule_cmd::run(&args),
        Some(cli::Command::Calibrate(args)) => calibrate_cmd::run(&args),
        None => window::run(&cli.window),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
