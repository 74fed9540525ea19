//! Writes one recording of each experiment into `$IDENTIFY_SAMPLES` (ignored by
//! default): sample data for trying the CLI by hand and for timing it in release.
//! `IDENTIFY_SAMPLES=/tmp/s cargo test -p identify --test samples -- --ignored`

mod common;

use common::*;
use model::rig::Valve;

#[test]
#[ignore]
fn write_sample_recordings() {
    let Ok(dir) = std::env::var("IDENTIFY_SAMPLES") else { return };
    let dir = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    let t = truth_a();
    friction_trace(&t).write(&dir.join("friction.mcap"), 1, "friction-map", |_, _| {});
    flow_trace(&t, &[Valve::PA, Valve::RA, Valve::P1]).write(&dir.join("flow.mcap"), 1, "flow-coefficient", |_, _| {});
    leakage_trace(&t, &[0, 1, 2], &model::rig::reference::ufsc()).write(
        &dir.join("leakage.mcap"),
        1,
        "pump-leakage",
        |_, _| {},
    );
    timing_trace(&t, &[Valve::PA, Valve::RB, Valve::P1], 5).0.write(
        &dir.join("timing.mcap"),
        1,
        "valve-timing",
        |_, _| {},
    );
}
