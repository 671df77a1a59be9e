//! The `roadtruth` binary: argument parsing and dispatch only. Each subcommand lives in
//! `commands/`; the exit code is decided here, in one place, from the kind of failure.

mod cli;
mod commands;
mod exit;

use clap::Parser;

use crate::cli::{Cli, Command};

fn main() -> std::process::ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout and usage errors to stderr, with its own code.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return std::process::ExitCode::from(code);
        }
    };
    // The admin commands print what was asked for; the service's progress (starting the
    // embedded database, migrating) is no news there. `RUST_LOG` still overrides.
    let default_level = match &cli.command {
        Command::Token(_) => "warn",
        _ => "info",
    };
    init_logging(cli.log_json, default_level);
    match &cli.command {
        Command::Serve(_) | Command::Demo(_) => large_buffers_from_mmap(SERVER_MMAP_THRESHOLD),
        Command::Eval(_) | Command::Labels(_) | Command::Work(_) => {
            large_buffers_from_mmap(DRIVE_MMAP_THRESHOLD);
        }
        _ => {}
    }
    let result = match cli.command {
        Command::Inspect(args) => commands::inspect::run(&args),
        Command::Simulate(args) => commands::simulate::run(&args),
        Command::Model(args) => commands::model::run(&args),
        Command::Eval(args) => commands::eval::run(&args),
        Command::Labels(args) => commands::labels::run(&args),
        Command::Migrate(args) => commands::migrate::run(&args),
        Command::Work(args) => commands::work::run(&args),
        Command::Serve(args) => commands::serve::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Add(args) => commands::add::run(&args),
        Command::Token(args) => commands::token::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(failure) => {
            failure.report();
            std::process::ExitCode::from(failure.code())
        }
    }
}

/// Logs go to stderr, so stdout stays clean for `--json`. `RUST_LOG` overrides `default_level`.
fn init_logging(json: bool, default_level: &str) {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_level));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false);
    if json {
        builder.json().init();
    } else {
        builder.without_time().init();
    }
}

/// The server's threshold (`serve`, `demo`): uploads and object-store parts are buffers of
/// megabytes; a 2 GiB upload took the server from 22 MB to 208 MB resident before it.
const SERVER_MMAP_THRESHOLD: i32 = 1 << 20;

/// The drive's threshold (`eval`, `labels`, `work`): the lidar scans (1.8 MB each on KITTI,
/// ~40 held for the 4 s path look-ahead), the still-encoded images waiting for their truth
/// (~0.7 MB KITTI PNGs), decoded images and model tensors. `labels` on a 108-frame KITTI drive
/// peaked at 282 MiB with glibc's dynamic threshold, 198 MiB at 1 MiB, 188 MiB at 256 KiB
/// (`eval` with ESPNet: BENCHMARKS.md).
const DRIVE_MMAP_THRESHOLD: i32 = 256 << 10;

/// Large buffers each in their own mapping, returned to the system when dropped. glibc serves
/// allocations above `M_MMAP_THRESHOLD` from `mmap` at first, but its dynamic threshold then
/// rises to the size of the first one freed, and later ones come from the per-thread heaps,
/// which keep freed memory; a fixed threshold stops that.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn large_buffers_from_mmap(threshold: i32) {
    #[allow(
        unsafe_code,
        reason = "mallopt has no preconditions; it runs before the program starts any thread"
    )]
    // SAFETY: a plain C call with an integer argument, before the program starts any thread.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, threshold);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn large_buffers_from_mmap(_threshold: i32) {}
