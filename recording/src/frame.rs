//! Polars DataFrames from [`Table`]s, and `daq export` (CSV / Parquet, one file per
//! topic). Behind the default `polars` feature so crates that only need f64 slices
//! can opt out of compiling polars.

use super::error::RecordingError;
use super::messages::Event;
use super::reader::Recording;
use super::schema::Topic;
use super::table::{phases, ColumnData, ColumnKind, Table};
use polars::prelude::*;
use std::path::{Path, PathBuf};

fn num_series(name: &str, v: &[f64]) -> Column {
    if v.iter().any(|x| x.is_nan()) {
        Float64Chunked::from_iter_options(name.into(), v.iter().map(|&x| (!x.is_nan()).then_some(x)))
            .into_series()
            .into()
    } else {
        Float64Chunked::from_vec(name.into(), v.to_vec()).into_series().into()
    }
}

fn int_series(name: &str, v: &[f64]) -> Column {
    if v.iter().any(|x| x.is_nan()) {
        Int64Chunked::from_iter_options(name.into(), v.iter().map(|&x| (!x.is_nan()).then_some(x as i64)))
            .into_series()
            .into()
    } else {
        Int64Chunked::from_vec(name.into(), v.iter().map(|&x| x as i64).collect()).into_series().into()
    }
}

impl Table {
    /// The table as a DataFrame: `seq` (UInt64, per-tick topics), `t` (Float64, s),
    /// then one column per field: Float64 for numbers, Int64 for integers and 0/1
    /// states, String for text; absent values are null.
    pub fn to_dataframe(&self) -> PolarsResult<DataFrame> {
        let mut cols: Vec<Column> = Vec::with_capacity(self.columns().len() + 2);
        if !self.seq().is_empty() {
            cols.push(UInt64Chunked::from_vec("seq".into(), self.seq().to_vec()).into_series().into());
        }
        cols.push(num_series("t", self.t()));
        for c in self.columns() {
            let col = match (c.kind(), c.data()) {
                (ColumnKind::Integer | ColumnKind::Binary, ColumnData::Num(v)) => int_series(c.name(), v),
                (_, ColumnData::Num(v)) => num_series(c.name(), v),
                (_, ColumnData::Text(t)) => {
                    StringChunked::from_iter_options(c.name().into(), t.iter()).into_series().into()
                }
            };
            cols.push(col);
        }
        DataFrame::new(self.len(), cols)
    }
}

/// Events as a DataFrame: `t`, `kind`, `name`, `data` (the object as JSON text).
pub fn events_dataframe(events: &[Event]) -> PolarsResult<DataFrame> {
    let t: Vec<f64> = events.iter().map(|e| e.t).collect();
    let kind = StringChunked::from_iter_values("kind".into(), events.iter().map(|e| e.kind.as_str()));
    let name = StringChunked::from_iter_values("name".into(), events.iter().map(|e| e.name.as_str()));
    let data: Vec<String> = events.iter().map(|e| serde_json::Value::Object(e.data.clone()).to_string()).collect();
    let data = StringChunked::from_iter_values("data".into(), data.iter().map(String::as_str));
    DataFrame::new(
        events.len(),
        vec![
            Float64Chunked::from_vec("t".into(), t).into_series().into(),
            kind.into_series().into(),
            name.into_series().into(),
            data.into_series().into(),
        ],
    )
}

/// Phases as a DataFrame: `name`, `t_start`, `t_end` (null if open), `experiment`,
/// `data` (JSON text).
pub fn phases_dataframe(events: &[Event]) -> PolarsResult<DataFrame> {
    let ph = phases(events);
    let n = ph.len();
    let name = StringChunked::from_iter_values("name".into(), ph.iter().map(|p| p.name.as_str()));
    let t0 = Float64Chunked::from_vec("t_start".into(), ph.iter().map(|p| p.t_start).collect());
    let t1 = Float64Chunked::from_iter_options("t_end".into(), ph.iter().map(|p| p.t_end));
    let exp = StringChunked::from_iter_options("experiment".into(), ph.iter().map(|p| p.experiment()));
    let data: Vec<String> = ph.iter().map(|p| serde_json::Value::Object(p.data.clone()).to_string()).collect();
    let data = StringChunked::from_iter_values("data".into(), data.iter().map(String::as_str));
    DataFrame::new(
        n,
        vec![
            name.into_series().into(),
            t0.into_series().into(),
            t1.into_series().into(),
            exp.into_series().into(),
            data.into_series().into(),
        ],
    )
}

impl Recording {
    /// Every topic as a DataFrame, keyed by topic name (events included; topics
    /// absent from the file are left out). Tables are converted in parallel.
    pub fn dataframes(&self) -> Result<Vec<(String, DataFrame)>, RecordingError> {
        let err = |e: PolarsError| RecordingError::Export { file: self.path.clone(), detail: e.to_string() };
        let wanted: Vec<(String, Topic)> =
            self.topics.iter().filter_map(|i| Topic::from_name(&i.topic).map(|t| (i.topic.clone(), t))).collect();
        let results: Vec<PolarsResult<DataFrame>> = std::thread::scope(|s| {
            let handles: Vec<_> = wanted
                .iter()
                .map(|(_, t)| {
                    let t = *t;
                    s.spawn(move || match self.table(t) {
                        Some(tb) => tb.to_dataframe(),
                        None => events_dataframe(&self.events),
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| Err(PolarsError::ComputeError("DataFrame thread panicked".into())))
                })
                .collect()
        });
        wanted.into_iter().zip(results).map(|((name, _), r)| r.map(|df| (name, df)).map_err(err)).collect()
    }
}

/// Output format of [`export`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// Comma-separated text with a header line.
    Csv,
    /// Apache Parquet (zstd).
    Parquet,
}

/// Writes one file per FORMAT.md topic of `recording` into `out_dir` (created if
/// needed): `sensors.csv`, `command.csv`, ..., `events.csv` (data as JSON text).
/// Topics absent from the file get no file; other topics are not exported.
/// Returns the files written.
pub fn export(recording: &Recording, format: ExportFormat, out_dir: &Path) -> Result<Vec<PathBuf>, RecordingError> {
    std::fs::create_dir_all(out_dir).map_err(|e| RecordingError::io(out_dir, e))?;
    let ext = match format {
        ExportFormat::Csv => "csv",
        ExportFormat::Parquet => "parquet",
    };
    let mut written = Vec::new();
    for (topic, mut df) in recording.dataframes()? {
        let short = topic.rsplit('/').next().unwrap_or(&topic);
        let path = out_dir.join(format!("{short}.{ext}"));
        let tmp = out_dir.join(format!(".{short}.{ext}.partial"));
        let file = std::fs::File::create(&tmp).map_err(|e| RecordingError::io(&tmp, e))?;
        let mut w = std::io::BufWriter::new(file);
        let r = match format {
            ExportFormat::Csv => CsvWriter::new(&mut w).finish(&mut df),
            ExportFormat::Parquet => ParquetWriter::new(&mut w).finish(&mut df).map(|_| ()),
        };
        r.map_err(|e| RecordingError::Export { file: path.clone(), detail: e.to_string() })?;
        use std::io::Write;
        w.flush().map_err(|e| RecordingError::io(&tmp, e))?;
        drop(w);
        std::fs::rename(&tmp, &path).map_err(|e| RecordingError::io(&path, e))?;
        written.push(path);
    }
    Ok(written)
}
