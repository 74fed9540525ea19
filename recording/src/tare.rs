//! The tare phase's layout (docs/recording-format.md): one place for the daemon that
//! writes it and the tools that read it.
//!
//! A phase named `tare` with `data = {"experiment": "tare", "rest_channels": [name,
//! ...], "rest_values": [SI, ...]}`: the bench at rest, each listed channel at the
//! true value beside it (gauge Pa for pressures), so a reader can measure each
//! transmitter's zero offset without knowing the bench.

use crate::Phase;
use serde_json::{Map, Value};

/// Phase name and `data.experiment` of the tare phase.
pub const PHASE: &str = "tare";

/// The tare phase's `data` for the channels at rest and their true values (SI).
pub fn data(rest: &[(&str, f64)]) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("experiment".into(), PHASE.into());
    m.insert("rest_channels".into(), rest.iter().map(|(c, _)| Value::from(*c)).collect::<Vec<_>>().into());
    m.insert("rest_values".into(), rest.iter().map(|(_, v)| Value::from(*v)).collect::<Vec<_>>().into());
    m
}

/// What is wrong with a tare phase's `data`: the member and why.
#[derive(Debug, Clone, PartialEq)]
pub struct BadTareData {
    /// The `data` member (e.g. `rest_channels[2]`).
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

/// The channels at rest and their true values (SI) of a tare phase.
pub fn rest(phase: &Phase) -> Result<Vec<(String, f64)>, BadTareData> {
    let list = |k: &str| {
        phase.data.get(k).and_then(Value::as_array).ok_or_else(|| BadTareData {
            field: k.into(),
            reason: "missing or not a list (docs/recording-format.md, phase \"tare\")".into(),
        })
    };
    let (names, values) = (list("rest_channels")?, list("rest_values")?);
    if names.len() != values.len() {
        return Err(BadTareData {
            field: "rest_values".into(),
            reason: format!("{} values for {} rest_channels", values.len(), names.len()),
        });
    }
    names
        .iter()
        .zip(values)
        .enumerate()
        .map(|(i, (n, v))| match (n.as_str(), v.as_f64()) {
            (Some(c), Some(r)) => Ok((c.to_string(), r)),
            _ => Err(BadTareData {
                field: format!("rest_channels[{i}]"),
                reason: format!("expected a channel name and an SI number, got {n} and {v}"),
            }),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn phase(data: Map<String, Value>) -> Phase {
        Phase { name: PHASE.into(), t_start: 0.0, t_end: Some(1.0), data }
    }

    #[test]
    fn what_the_writer_lays_out_the_reader_reads_back() {
        let d = data(&[("p_v1", 0.0), ("q_m", 0.0), ("p_T", 1e5)]);
        assert_eq!(d["experiment"], PHASE);
        let r = rest(&phase(d)).unwrap();
        assert_eq!(r, vec![("p_v1".into(), 0.0), ("q_m".into(), 0.0), ("p_T".into(), 1e5)]);
    }

    #[test]
    fn bad_data_names_the_member() {
        let mut d = data(&[("p_v1", 0.0)]);
        d.remove("rest_values");
        assert_eq!(rest(&phase(d)).unwrap_err().field, "rest_values");
        let mut d = data(&[("p_v1", 0.0), ("p_v2", 0.0)]);
        d["rest_values"] = Value::from(vec![0.0]);
        assert!(rest(&phase(d)).unwrap_err().reason.contains("1 values for 2"));
        let mut d = data(&[("p_v1", 0.0)]);
        d["rest_values"] = Value::from(vec!["zero"]);
        assert_eq!(rest(&phase(d)).unwrap_err().field, "rest_channels[0]");
    }
}
