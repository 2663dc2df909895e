//! The `foftsim` binary: a thin shell over the library.

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "foftsim",
    version,
    about = "Fractional fixed-time sliding-mode control simulations"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run one experiment spec (JSON file, or - for stdin) and print the result.
    Simulate {
        /// Path of the JSON spec, or `-` for standard input.
        spec: String,
        /// Output format: json (spec, metrics, trajectory) or csv (trajectory).
        #[arg(long, default_value = "json")]
        format: String,
    },
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let command = cli.command.unwrap_or(Command::Simulate {
        spec: "-".into(),
        format: "json".into(),
    });
    match command {
        Command::Simulate { spec, format } => {
            let code = foftsim::cli::simulate(&foftsim::cli::SimulateArgs { spec, format })?;
            std::process::exit(code);
        }
    }
}
