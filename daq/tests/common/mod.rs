//! Helpers shared by the command-line tests (each test binary uses a subset).
#![allow(dead_code)]

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// The workspace root (the parent of `daq/`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("daq/ sits in the workspace").to_path_buf()
}

/// The documented UFSC rig file.
pub fn ufsc() -> PathBuf {
    workspace_root().join("rigs/ufsc-deha.toml")
}

/// The `daq` binary under test.
pub fn daq() -> Command {
    Command::new(env!("CARGO_BIN_EXE_daq"))
}

/// A closed-loop position experiment `name` of `seconds` (at least 2.6 s) with steps, a
/// ramp and a load change (the valves switch, the controller takes every branch),
/// written to `dir/steps.toml`.
pub fn steps_experiment(dir: &Path, name: &str, seconds: f64) -> PathBuf {
    let p = dir.join("steps.toml");
    let hold = (seconds - 2.5).max(0.1);
    std::fs::write(
        &p,
        format!(
            "kind = \"position\"\nname = \"{name}\"\nduration = \"{seconds} s\"\ntank_pressure = \"10 bar\"\n\
             [initial]\nx = \"50 mm\"\n\
             [[reference]]\nhold = {{ duration = \"0.5 s\" }}\n[[reference]]\nstep = {{ to = \"100 mm\" }}\n\
             [[reference]]\nhold = {{ duration = \"1 s\" }}\n[[reference]]\nramp = {{ to = \"60 mm\", duration = \"1 s\" }}\n\
             [[reference]]\nhold = {{ duration = \"{hold} s\" }}\n\
             [[load]]\nhold = {{ duration = \"1.8 s\" }}\n[[load]]\nstep = {{ to = \"5 kN\" }}\n\
             [[load]]\nhold = {{ duration = \"{} s\" }}\n",
            (seconds - 1.8).max(0.1)
        ),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    p
}
