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

/// Phase name and `data.experiment` of the span phase: the bench at rest with groups
/// of channels that each see one pressure (its value not known), so a reader can
/// match the gains within each group.
pub const SPAN_PHASE: &str = "span";

/// The span phase's `data` for its groups of channels (each group one pressure).
pub fn span_data(groups: &[&[&str]]) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("experiment".into(), SPAN_PHASE.into());
    let g: Vec<Value> = groups.iter().map(|g| g.iter().map(|c| Value::from(*c)).collect::<Vec<_>>().into()).collect();
    m.insert("groups".into(), g.into());
    m
}

/// The groups of channels of a span phase.
pub fn span_groups(phase: &Phase) -> Result<Vec<Vec<String>>, BadTareData> {
    let bad = |field: String, reason: &str| BadTareData { field, reason: reason.into() };
    let groups = phase
        .data
        .get("groups")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("groups".into(), "missing or not a list (docs/recording-format.md, phase \"span\")"))?;
    groups
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let list = g.as_array().ok_or_else(|| bad(format!("groups[{i}]"), "not a list of channel names"))?;
            list.iter()
                .enumerate()
                .map(|(j, c)| {
                    c.as_str().map(str::to_string).ok_or_else(|| bad(format!("groups[{i}][{j}]"), "not a channel name"))
                })
                .collect()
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
    fn the_span_groups_read_back_and_bad_ones_name_the_member() {
        let d = span_data(&[&["p_A", "p_C"], &["p_B", "p_D"]]);
        assert_eq!(d["experiment"], SPAN_PHASE);
        let ph = Phase { name: SPAN_PHASE.into(), t_start: 0.0, t_end: Some(1.0), data: d };
        assert_eq!(span_groups(&ph).unwrap(), vec![vec!["p_A", "p_C"], vec!["p_B", "p_D"]]);
        let mut bad = ph.clone();
        bad.data.insert("groups".into(), serde_json::json!([["p_A", 3]]));
        assert_eq!(span_groups(&bad).unwrap_err().field, "groups[0][1]");
        bad.data.remove("groups");
        assert_eq!(span_groups(&bad).unwrap_err().field, "groups");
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
