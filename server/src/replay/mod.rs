//! Offline replay: vehicle states from a CSV file through an engine, commands to CSV, and the
//! fidelity report — for tuning a washout on logged data (issue #2, §4).
//!
//! A malformed file stops the replay with an error naming the line and column; a refused row does
//! not: it is answered with the held command (`rejected = 1`), counted, and handed to the caller's
//! `on_refused` so it can be reported. Same input and configuration give byte-identical output.

pub mod input;
pub mod output;

use std::io::{Read, Write};

use motion_cueing::{Engine, FidelityReport, RejectReason};

pub use input::{CsvError, CsvSamples};

/// Why a replay stopped.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The input is not a vehicle-state CSV.
    #[error(transparent)]
    Input(#[from] CsvError),
    /// The output could not be written.
    #[error("writing the output: {0}")]
    Output(std::io::Error),
}

/// Replays every row of `input` through `engine`, writing one command row per input row to
/// `output`. Returns the fidelity report.
pub fn replay_csv(
    input: impl Read,
    output: impl Write,
    engine: &mut Engine,
    mut on_refused: impl FnMut(u64, &RejectReason),
) -> Result<FidelityReport, ReplayError> {
    let mut samples = CsvSamples::new(input)?;
    let mut out = std::io::BufWriter::new(output);
    output::write_header(&mut out).map_err(ReplayError::Output)?;
    while let Some((line, sample)) = samples.next_sample()? {
        let command = engine.step(&sample);
        if let Some(reason) = &command.rejection {
            on_refused(line, reason);
        }
        output::write_row(&mut out, &command).map_err(ReplayError::Output)?;
    }
    out.flush().map_err(ReplayError::Output)?;
    Ok(engine.report())
}
