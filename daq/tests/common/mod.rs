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
