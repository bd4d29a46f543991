//! `motion-cli`: the command line of the motion-cueing client.
//!
//! Streaming a maneuver to a running service (`motion-cli stream`) arrives with the service
//! itself; until then the tool prints its version and help.

use clap::Parser;

#[derive(Parser)]
#[command(
    name = "motion-cli",
    version,
    about = "Client of the motion-cueing service"
)]
struct Cli {}

fn main() {
    let _ = Cli::parse();
    println!(
        "motion-cli {}: no commands yet; see `motion-server --help` for offline replay",
        env!("CARGO_PKG_VERSION")
    );
}
