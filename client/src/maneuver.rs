//! Maneuvers from CSV files (the columns of `client/maneuvers/README.md`), as wire states.

use std::path::Path;

use motion_proto::csv::{CsvError, CsvStates};
use motion_proto::v1::VehicleState;

/// A maneuver file that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManeuverError {
    /// The file could not be opened.
    #[error("opening {path}: {error}")]
    Open {
        /// The file.
        path: String,
        /// Why.
        error: std::io::Error,
    },
    /// The file is not a vehicle-state CSV.
    #[error("{path}: {error}")]
    Csv {
        /// The file.
        path: String,
        /// What is wrong, with the line and column.
        error: CsvError,
    },
}

/// Every state of a maneuver file, `seq` counting rows from 0.
pub fn read(path: &Path) -> Result<Vec<VehicleState>, ManeuverError> {
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|error| ManeuverError::Open {
        path: shown.clone(),
        error,
    })?;
    let csv_err = |error| ManeuverError::Csv {
        path: shown.clone(),
        error,
    };
    CsvStates::read_all(std::io::BufReader::new(file)).map_err(csv_err)
}
