//! Benchmark: generating the 70 s loaded position experiment as `daq run --speed max`
//! does (the whole daemon: virtual rig, sensor models, calibration, safety, controller,
//! MCAP writer; `daq::session::prepare` and `execute` in this process, so no process
//! start is counted), against two baselines of the model alone simulating the experiment in
//! this process (`model::experiment::run_closed_loop`): on the documented rig, and on
//! the rig the daemon's sim backend actually simulates (the virtual twin: valve
//! scatter, dynamic check-valve poppets, entrained air — a stiffer, slower plant).
//! The second is the daemon's own simulation without sensors, loop and logger, so the
//! ratio to it is what the daemon adds. Prints wall times, real-time factors and both
//! ratios; the daemon's figure is the median of three runs (seeds 1, 2, 3, each from
//! reading the files to the closed recording); the acceptance target is < 2 s.
//!
//! `cargo bench -p daq --bench loaded_run`

use daq::runner::{RunControl, Speed};
use daq::session::{self, BackendChoice, RunSpec};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let rig_path = root.join("rigs/ufsc-deha.toml");
    let exp_path = root.join("experiments/position-load.toml");
    let rf = config::rigfile::load(&rig_path).expect("rig");
    let exp = config::experiment::load(&exp_path).expect("experiment");
    let pos = exp.position().expect("a position experiment");
    let rig = pos.rig(&rf.rig);
    let cfg = pos.config(&rig);

    let model_s = median_of_3(|| {
        std::hint::black_box(model::experiment::run_closed_loop(&rig, &cfg).expect("model run"));
    });

    let twin_path = rf.require_virtual_twin().expect("the documented rig names its virtual twin");
    let twin = config::virtual_rig::load(twin_path).expect("virtual twin");
    let twin_rig = pos.rig(&twin.truth.rig);
    let twin_cfg = pos.config(&twin_rig);
    let twin_s = median_of_3(|| {
        std::hint::black_box(model::experiment::run_closed_loop(&twin_rig, &twin_cfg).expect("model run on the twin"));
    });

    let dir = std::env::temp_dir().join(format!("daq-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut runs = Vec::new();
    for seed in 1..=3 {
        // A recording is never overwritten: one file per run.
        let out = dir.join(format!("position-load-{seed}.mcap"));
        let spec = RunSpec {
            rig: rig_path.clone(),
            experiment: exp_path.clone(),
            backend: BackendChoice::Sim { virtual_rig: None, seed },
            out,
            speed: Speed::Max,
            pressure_limit: None,
        };
        let t0 = Instant::now();
        let prepared = session::prepare(&spec).expect("the run is prepared");
        let summary = session::execute(prepared, &Arc::new(RunControl::default()), &AtomicBool::new(false), |_| {})
            .expect("the run completes");
        let s = t0.elapsed().as_secs_f64();
        assert!(summary.recording_error.is_none() && summary.report.trips.is_empty(), "daq run failed: {summary}");
        runs.push(s);
    }
    let _ = std::fs::remove_dir_all(&dir);
    runs.sort_by(f64::total_cmp);
    let daq_s = runs[runs.len() / 2];
    let duration = cfg.duration;
    println!(
        "model alone, documented rig (baseline, median of 3): {model_s:.3} s for {duration} s simulated ({:.0}x real time)",
        duration / model_s
    );
    println!(
        "model alone, the virtual twin the daemon simulates (baseline, median of 3): {twin_s:.3} s ({:.0}x real time)",
        duration / twin_s
    );
    println!(
        "daq run --speed max, in process (median of {}): {daq_s:.3} s ({:.0}x real time), {:.2}x the documented-rig model, \
         {:.2}x the twin's model; targets < 2 s: {}, at most 1.5x the twin's model: {}",
        runs.len(),
        duration / daq_s,
        daq_s / model_s,
        daq_s / twin_s,
        if daq_s < 2.0 { "met" } else { "NOT met" },
        if daq_s <= 1.5 * twin_s { "met" } else { "NOT met" }
    );
    println!(
        "{{\"model_s\":{model_s:.4},\"twin_model_s\":{twin_s:.4},\"daq_s\":{daq_s:.4},\"ratio\":{:.3},\"twin_ratio\":{:.3},\"simulated_s\":{duration}}}",
        daq_s / model_s,
        daq_s / twin_s
    );
}

/// Wall time of `f`, the median of three runs (as for the daemon: one slow run on a
/// shared machine does not decide the ratio).
fn median_of_3(mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..3)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[1]
}
