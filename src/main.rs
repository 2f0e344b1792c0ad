//! `you2me-bench`: a thin command line over the library crates.
//!
//! Each subcommand parses its flags, calls one library entry point and prints where the
//! output went. Errors reach the user as one line (`error: ...`, exit status 1); bad usage
//! exits with 2 (clap's convention).

mod bench;
mod bench_kmeans;
mod cli;
mod commands;
mod demo;
mod failure;
mod pipeline;

use clap::Parser;

fn main() {
    // A panic is a bug; the user sees one clear line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        if you2me_core::format::in_guarded_parse() {
            return; // becomes an ordinary error naming the file
        }
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("error: internal error ({msg}{at}); please report it");
    }));
    // candle's CPU thread pool spin-waits, which costs this project's small networks more
    // than it gains (`cargo bench -p you2me-deconvnet` compares). The user's setting wins.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
    you2me_features::use_frame_parallelism();
    let args = cli::Cli::parse();
    let filter = if args.verbose { "debug" } else { "warn" };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| filter.into()),
        )
        .with_writer(std::io::stderr)
        .without_time()
        .try_init();
    let verbose = args.verbose;
    let outcome = run(args);
    bench::write_own_peak_memory();
    match outcome {
        Ok(()) => {}
        Err(failure::Failure::Usage(msg)) => {
            eprintln!("error: {msg}");
            std::process::exit(2);
        }
        Err(failure::Failure::Run(e)) => {
            if verbose {
                eprintln!("error: {e:?}");
            } else {
                eprintln!("error: {e:#}");
            }
            std::process::exit(1);
        }
    }
}

/// Run the subcommand of the parsed command line.
fn run(cli: cli::Cli) -> failure::CmdResult {
    use cli::Command;
    match cli.command {
        Command::Synth(a) => commands::synth(a),
        Command::Ingest(a) => commands::ingest(a),
        Command::IngestBag(a) => commands::ingest_bag(a),
        Command::Inspect(a) => commands::inspect(a),
        Command::Train(a) => pipeline::train(a),
        Command::Eval(a) => pipeline::eval(a),
        Command::Report(a) => pipeline::report(a),
        Command::Compare(a) => pipeline::compare(a),
        Command::Demo(a) => demo::demo(a),
        Command::Experiment(a) => pipeline::experiment(a),
        Command::Bench(a) => bench::bench(a),
        Command::View(a) => pipeline::view(a),
    }
}
