//! Reading vehicle states from CSV, the interchange format of logged maneuvers.
//!
//! A header row names the columns, in any order: `t,fx,fy,fz,p,q,r` are required;
//! `phi,theta,psi,on_ground,ground_speed,task_error` are optional (the attitude is used only when
//! all three angles are present). Units and axes as in `client/maneuvers/README.md`. A field that
//! is not a number, a missing required column or a short row is a malformed file: the error names
//! the line and the column. `NaN` and `inf` *are* numbers — such a row is a state the service
//! refuses and counts. Each row becomes a `VehicleState` whose `seq` is its row index (from 0).

use std::io::Read;

use crate::v1::{EulerAngles, Vector3, VehicleState};

/// A CSV file that cannot be read as vehicle states.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The header lacks a required column.
    #[error("line 1: missing required column `{column}` (header has: {header})")]
    MissingColumn {
        /// The column.
        column: &'static str,
        /// The header as read.
        header: String,
    },
    /// A field is not what its column needs.
    #[error("line {line}, column `{column}`: {message}")]
    Field {
        /// 1-based line.
        line: u64,
        /// Column name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// The CSV layer failed (I/O, bad UTF-8, ragged row).
    #[error("line {line}: {error}")]
    Csv {
        /// 1-based line, 0 when unknown.
        line: u64,
        /// The parser's error.
        error: csv::Error,
    },
}

const REQUIRED: [&str; 7] = ["t", "fx", "fy", "fz", "p", "q", "r"];
const OPTIONAL: [&str; 6] = [
    "phi",
    "theta",
    "psi",
    "on_ground",
    "ground_speed",
    "task_error",
];

/// Column positions of one file.
#[derive(Debug, Clone)]
struct Columns {
    required: [usize; 7],
    optional: [Option<usize>; 6],
}

/// Vehicle states read one row at a time.
pub struct CsvStates<R: Read> {
    reader: csv::Reader<R>,
    columns: Columns,
    record: csv::StringRecord,
    seq: u64,
}

impl<R: Read> CsvStates<R> {
    /// Reads and checks the header.
    pub fn new(input: R) -> Result<Self, CsvError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(input);
        let header = reader
            .headers()
            .map_err(|error| CsvError::Csv { line: 1, error })?
            .clone();
        let find = |name: &str| header.iter().position(|h| h == name);
        let mut required = [0; 7];
        for (slot, name) in required.iter_mut().zip(REQUIRED) {
            *slot = find(name).ok_or_else(|| CsvError::MissingColumn {
                column: name,
                header: header.iter().collect::<Vec<_>>().join(","),
            })?;
        }
        let optional = OPTIONAL.map(find);
        Ok(Self {
            reader,
            columns: Columns { required, optional },
            record: csv::StringRecord::new(),
            seq: 0,
        })
    }

    /// Every state of `input`, in order (a maneuver file read whole).
    pub fn read_all(input: R) -> Result<Vec<VehicleState>, CsvError> {
        let mut states = Self::new(input)?;
        let mut out = Vec::new();
        while let Some((_, state)) = states.next_state()? {
            out.push(state);
        }
        Ok(out)
    }

    /// The next state and its 1-based line, or `None` at the end.
    pub fn next_state(&mut self) -> Result<Option<(u64, VehicleState)>, CsvError> {
        let more = self.reader.read_record(&mut self.record).map_err(|error| {
            let line = error.position().map_or(0, |p| p.line());
            CsvError::Csv { line, error }
        })?;
        if !more {
            return Ok(None);
        }
        let line = self.record.position().map_or(0, |p| p.line());
        let c = &self.columns;
        let number = |index: usize, name: &str| -> Result<f64, CsvError> {
            let text = self.record.get(index).unwrap_or("");
            text.parse::<f64>().map_err(|_| CsvError::Field {
                line,
                column: name.to_owned(),
                message: format!("`{text}` is not a number"),
            })
        };
        let optional_number = |slot: usize| -> Result<Option<f64>, CsvError> {
            match c.optional[slot] {
                Some(index) if !self.record.get(index).unwrap_or("").is_empty() => {
                    number(index, OPTIONAL[slot]).map(Some)
                }
                _ => Ok(None),
            }
        };
        let r: [f64; 7] = {
            let mut r = [0.0; 7];
            for (i, value) in r.iter_mut().enumerate() {
                *value = number(c.required[i], REQUIRED[i])?;
            }
            r
        };
        let attitude = match (
            optional_number(0)?,
            optional_number(1)?,
            optional_number(2)?,
        ) {
            (Some(roll), Some(pitch), Some(yaw)) => Some(EulerAngles { roll, pitch, yaw }),
            _ => None,
        };
        let on_ground = match c.optional[3].and_then(|i| self.record.get(i)) {
            None | Some("") | Some("0") | Some("false") => false,
            Some("1") | Some("true") => true,
            Some(other) => {
                return Err(CsvError::Field {
                    line,
                    column: "on_ground".into(),
                    message: format!("`{other}` is not 0, 1, true or false"),
                });
            }
        };
        let state = VehicleState {
            seq: self.seq,
            time_s: r[0],
            specific_force: Some(Vector3 {
                x: r[1],
                y: r[2],
                z: r[3],
            }),
            angular_velocity: Some(Vector3 {
                x: r[4],
                y: r[5],
                z: r[6],
            }),
            angular_acceleration: None,
            attitude,
            on_ground,
            ground_speed: optional_number(4)?.unwrap_or(0.0),
            task_error: optional_number(5)?,
        };
        self.seq += 1;
        Ok(Some((line, state)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(text: &str) -> Result<Vec<(u64, VehicleState)>, CsvError> {
        let mut states = CsvStates::new(text.as_bytes())?;
        let mut out = Vec::new();
        while let Some(s) = states.next_state()? {
            out.push(s);
        }
        Ok(out)
    }

    #[test]
    fn columns_in_any_order_with_optional_ones() {
        let rows = all("r,q,p,fz,fy,fx,t,on_ground,phi,theta,psi\n0.3,0.2,0.1,-9.8,0.5,1.5,0.0,1,0.01,0.02,0.03\n").expect("valid");
        let (line, s) = &rows[0];
        assert_eq!(*line, 2);
        assert_eq!(s.seq, 0);
        assert_eq!(
            s.specific_force,
            Some(Vector3 {
                x: 1.5,
                y: 0.5,
                z: -9.8
            })
        );
        assert_eq!(
            s.angular_velocity,
            Some(Vector3 {
                x: 0.1,
                y: 0.2,
                z: 0.3
            })
        );
        assert_eq!(
            s.attitude,
            Some(EulerAngles {
                roll: 0.01,
                pitch: 0.02,
                yaw: 0.03
            })
        );
        assert!(s.on_ground);
    }

    #[test]
    fn a_missing_column_is_named() {
        let err = all("t,fx,fy,fz,p,q\n0,0,0,0,0,0\n")
            .map(|_| ())
            .expect_err("no r")
            .to_string();
        assert_eq!(
            err,
            "line 1: missing required column `r` (header has: t,fx,fy,fz,p,q)"
        );
    }

    #[test]
    fn a_bad_field_names_line_and_column() {
        let err = all("t,fx,fy,fz,p,q,r\n0,0,0,-9.8,0,0,0\n0.005,0,zero,-9.8,0,0,0\n")
            .map(|_| ())
            .expect_err("bad")
            .to_string();
        assert_eq!(err, "line 3, column `fy`: `zero` is not a number");
    }

    #[test]
    fn a_short_row_names_the_line() {
        let err = all("t,fx,fy,fz,p,q,r\n0,0,0,-9.8,0,0\n")
            .map(|_| ())
            .expect_err("short")
            .to_string();
        assert!(err.starts_with("line 2:"), "{err}");
    }

    #[test]
    fn nan_is_a_number_for_the_engine_to_refuse() {
        let rows = all("t,fx,fy,fz,p,q,r\n0,NaN,0,-9.8,0,0,inf\n").expect("parses");
        let state = &rows[0].1;
        assert!(state.specific_force.as_ref().is_some_and(|f| f.x.is_nan()));
        assert!(
            state
                .angular_velocity
                .as_ref()
                .is_some_and(|w| w.z.is_infinite())
        );
    }
}
