//! The lines of a target stream (`tita task stream`): `x,y,z` per line, sent as it arrives, or
//! `t,x,y,z` (a CSV whose first column is the time, s), sent at its time. Blank lines and lines
//! starting with `#` are skipped, and so is a header line before the first row. The first row
//! sets the number of columns; every later row must have as many.

/// One target of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamRow {
    /// Line number in the input, from 1.
    pub line: usize,
    /// The row's time (`t,x,y,z`), s.
    pub time_s: Option<f64>,
    /// EE target in the world, m.
    pub target_m: [f64; 3],
}

/// Why a line is not a target.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LineError {
    #[error("{found} fields; a row is x,y,z or t,x,y,z")]
    Fields { found: usize },
    #[error("{found} fields where the first row had {expected}")]
    Columns { found: usize, expected: usize },
    #[error("field {field} ({text:?}) is not a finite number")]
    NotANumber { field: usize, text: String },
    #[error("time {time_s} s is not after the previous row's {previous_s} s")]
    TimeNotIncreasing { time_s: f64, previous_s: f64 },
}

/// Parses the stream's lines in order.
#[derive(Debug, Default)]
pub struct LineParser {
    /// Columns of the first row (3 or 4).
    columns: Option<usize>,
    previous_time_s: Option<f64>,
}

impl LineParser {
    /// Line `line` (from 1) of the input: `None` for a blank line, a comment, or a header
    /// before the first row.
    pub fn parse(&mut self, line: usize, text: &str) -> Option<Result<StreamRow, LineError>> {
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            return None;
        }
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        let numbers: Vec<Option<f64>> = fields
            .iter()
            .map(|f| f.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        let is_header = numbers.iter().any(|n| n.is_none())
            && fields.iter().any(|f| f.chars().any(char::is_alphabetic))
            && !fields
                .iter()
                .any(|f| f.eq_ignore_ascii_case("nan") || f.contains("inf"));
        if self.columns.is_none() && is_header {
            return None;
        }
        Some(self.row(line, &fields, &numbers))
    }

    fn row(
        &mut self,
        line: usize,
        fields: &[&str],
        numbers: &[Option<f64>],
    ) -> Result<StreamRow, LineError> {
        let found = fields.len();
        match self.columns {
            None if found == 3 || found == 4 => {}
            None => return Err(LineError::Fields { found }),
            Some(expected) if expected != found => {
                return Err(LineError::Columns { found, expected })
            }
            Some(_) => {}
        }
        let mut values = [0.0; 4];
        for (i, n) in numbers.iter().enumerate() {
            values[i] = n.ok_or_else(|| LineError::NotANumber {
                field: i + 1,
                text: fields[i].to_owned(),
            })?;
        }
        let (time_s, target_m) = if found == 4 {
            let t = values[0];
            if let Some(previous_s) = self.previous_time_s.filter(|p| t <= *p) {
                return Err(LineError::TimeNotIncreasing {
                    time_s: t,
                    previous_s,
                });
            }
            self.previous_time_s = Some(t);
            (Some(t), [values[1], values[2], values[3]])
        } else {
            (None, [values[0], values[1], values[2]])
        };
        self.columns = Some(found);
        Ok(StreamRow {
            line,
            time_s,
            target_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_all(text: &str) -> Vec<Result<StreamRow, LineError>> {
        let mut p = LineParser::default();
        text.lines()
            .enumerate()
            .filter_map(|(i, l)| p.parse(i + 1, l))
            .collect()
    }

    #[test]
    fn rows_with_and_without_a_time_column() {
        let rows = parse_all("# a stream\n1.0, 0.2, 0.8\n\n1.1,0.2,0.8\n");
        assert_eq!(rows.len(), 2);
        assert_eq!(
            rows[1],
            Ok(StreamRow {
                line: 4,
                time_s: None,
                target_m: [1.1, 0.2, 0.8]
            })
        );
        let rows = parse_all("t,x,y,z\n0.0,1,0,0.8\n0.02,1.01,0,0.8\n");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].as_ref().map(|r| r.time_s), Ok(Some(0.02)));
    }

    #[test]
    fn bad_lines_are_named_and_the_stream_goes_on() {
        let rows = parse_all("1,0,0.8\n1,0\n1,nan,0.8\n1,x,0.8\n0,1,0,0.8\n1.2,0,0.8\n");
        assert_eq!(
            rows[1],
            Err(LineError::Columns {
                found: 2,
                expected: 3
            })
        );
        assert!(matches!(
            rows[2],
            Err(LineError::NotANumber { field: 2, .. })
        ));
        assert!(matches!(
            rows[3],
            Err(LineError::NotANumber { field: 2, .. })
        ));
        assert_eq!(
            rows[4],
            Err(LineError::Columns {
                found: 4,
                expected: 3
            })
        );
        assert!(rows[5].is_ok());
        let rows = parse_all("0.1,1,0,0.8\n0.1,1,0,0.8\n0.05,1,0,0.8\n0.2,1,0,0.8\n");
        assert!(matches!(rows[1], Err(LineError::TimeNotIncreasing { .. })));
        assert!(matches!(rows[2], Err(LineError::TimeNotIncreasing { .. })));
        assert!(rows[3].is_ok());
        assert_eq!(parse_all("1,2\n")[0], Err(LineError::Fields { found: 2 }));
        // "inf" is a value that is not finite, not a header.
        assert!(parse_all("inf,0,0.8\n")[0].is_err());
    }
}
