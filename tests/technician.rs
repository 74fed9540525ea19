//! A technician's day, with the built binaries as the lab types them: the card's
//! `identify` commands on the archived datasets, then a bench of one's own — a rig file
//! copied into the lab's folder, every experiment recorded on the virtual rig,
//! identified into a new rig file, validated against the documented one — and the
//! export a researcher opens in Python.

use end_to_end::{command, daq, python, run_json, run_ok, ufsc, workspace_root};
use recording::Recording;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Stdio;

/// What each card command must print: the subcommand, the dataset, and parameter
/// names of its report.
const CARD: [(&str, &[&str]); 4] = [
    ("friction", &["F_S", "F_C", "sigma2", "v_s"]),
    ("valve-timing", &["t_SOD", "t_SCD"]),
    ("flow-coefficient", &["k_v", "V_PA"]),
    ("pump-leakage", &["pump 1", "D =", "k ="]),
];

#[test]
fn the_cards_identify_commands_work_verbatim_from_the_repository_root() {
    for (kind, words) in CARD {
        let file = format!("datasets/{kind}.mcap");
        assert!(workspace_root().join(&file).is_file(), "{file} is archived under the name the card uses");
        let (stdout, stderr) = run_ok(command("identify").args([kind, &file]), &format!("identify {kind} {file}"));
        assert!(stdout.is_empty(), "identify {kind}: human text goes to stderr, stdout: {stdout}");
        assert!(stderr.contains("the recording's own rig file"), "identify {kind} says whose rig it used:\n{stderr}");
        for w in words {
            assert!(stderr.contains(w), "identify {kind}: no {w:?} in the report:\n{stderr}");
        }
    }
}

/// Every experiment a technician runs on a new bench, with the rig it is recorded on.
const EXPERIMENTS: [&str; 6] =
    ["friction-map", "flow-coefficient", "pump-leakage", "valve-timing", "position-load", "position-noload"];

/// `daq run` of every experiment on the virtual rig at once (two cores, six runs).
fn record_all(rig: &Path, dir: &Path, seed: u64) -> Vec<PathBuf> {
    let children: Vec<_> = EXPERIMENTS
        .iter()
        .map(|e| {
            let out = dir.join(format!("{e}.mcap"));
            let child = daq()
                .args(["run", "--rig"])
                .arg(rig)
                .args(["--virtual-rig", "rigs/virtual/ufsc-deha.toml", "--experiment"])
                .arg(format!("experiments/{e}.toml"))
                .arg("--out")
                .arg(&out)
                .args(["--speed", "max", "--seed", &seed.to_string()])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            (e, out, child)
        })
        .collect();
    children
        .into_iter()
        .map(|(e, out, child)| {
            let o = child.wait_with_output().unwrap();
            assert!(o.status.success(), "daq run {e}: {}", String::from_utf8_lossy(&o.stderr));
            out
        })
        .collect()
}

/// Per recording: (x RMSE [m], mean fit of the pressure signals [%]) from `validate --json`.
fn scores(report: &Value) -> Vec<(String, f64, f64)> {
    report["files"]
        .as_array()
        .expect("validate --json lists its files")
        .iter()
        .map(|f| {
            let s = f["signals"].as_object().unwrap();
            let p: Vec<f64> =
                s.iter().filter(|(k, _)| k.starts_with("p_")).map(|(_, v)| v["fit"].as_f64().unwrap()).collect();
            let name = f["file"].as_str().unwrap().rsplit('/').next().unwrap().to_string();
            (name, s["x"]["rmse"].as_f64().unwrap(), p.iter().sum::<f64>() / p.len() as f64)
        })
        .collect()
}

#[test]
fn a_bench_of_ones_own_recorded_identified_written_back_and_validated() {
    let dir = tempfile::tempdir().unwrap();
    // The lab keeps its rig file in its own folder, far from rigs/virtual/.
    let lab = dir.path().join("benches");
    std::fs::create_dir(&lab).unwrap();
    let rig = lab.join("deha.toml");
    std::fs::copy(ufsc(), &rig).unwrap();
    let (out, _) = run_ok(daq().args(["rig", "check"]).arg(&rig), "daq rig check on a copied rig file");
    assert!(out.contains("not found"), "rig check notes the twin it cannot find:\n{out}");

    // Only a simulated run without --virtual-rig needs the twin, and says which.
    let o = daq()
        .args(["run", "--rig"])
        .arg(&rig)
        .args(["--experiment", "experiments/position-load.toml", "--out"])
        .arg(dir.path().join("never.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("rig.virtual_twin") && err.contains("benches/virtual/ufsc-deha.toml"), "{err}");

    let recs = record_all(&rig, dir.path(), 11);
    let [friction, flow, leakage, timing, load, noload] = &recs[..] else { unreachable!() };

    // The identification chain, each result written back into the lab's new rig file.
    let identified = lab.join("deha-identified.toml");
    std::fs::copy(&rig, &identified).unwrap();
    let bench = ["--bench-volume", "5e-5", "--bench-flow", "2.3333e-4"];
    for (kind, rec, extra) in [
        ("friction", friction, &[][..]),
        ("flow-coefficient", flow, &[][..]),
        ("pump-leakage", leakage, &[][..]),
        ("valve-timing", timing, &bench[..]),
    ] {
        let j = run_json(
            command("identify")
                .arg(kind)
                .arg(rec)
                .arg("--rig")
                .arg(&identified)
                .arg("--write-rig")
                .arg(&identified)
                .args(extra)
                .arg("--json"),
            &format!("identify {kind} --write-rig"),
        );
        let changes = j["rig_changes"].as_array().map_or(0, Vec::len);
        assert!(changes > 0, "identify {kind} wrote nothing back: {j}");
    }
    run_ok(daq().args(["rig", "check"]).arg(&identified), "daq rig check on the identified rig");

    // The identified rig must agree better with the bench than the documented one:
    // replaying the recorded valve commands (the physics alone), in position and in
    // every pressure; and in closed loop with the daemon's controller, in position.
    // (A closed-loop replay's pressures hinge on which discrete velocity the
    // controller picks when model and bench drift apart, so they score the controller's
    // choices as much as the rig file.)
    let validate = |r: &Path, mode: &str| {
        let mut c = command("validate");
        c.arg(load).arg(noload).arg("--rig").arg(r).args(["--mode", mode, "--json"]);
        scores(&run_json(&mut c, &format!("validate --mode {mode} --json")))
    };
    let mut worse = Vec::new();
    for mode in ["valves", "closed-loop"] {
        for ((file, x_doc, p_doc), (_, x_ide, p_ide)) in validate(&rig, mode).iter().zip(&validate(&identified, mode)) {
            eprintln!(
                "{mode:11} {file:20}: x RMSE {:.3} -> {:.3} mm, mean pressure fit {p_doc:.1} -> {p_ide:.1} %",
                x_doc * 1e3,
                x_ide * 1e3
            );
            if x_ide >= x_doc {
                worse.push(format!("{mode} {file}: x RMSE {x_ide} m against {x_doc} m"));
            }
            if mode == "valves" && p_ide <= p_doc {
                worse.push(format!("{mode} {file}: pressure fit {p_ide} % against {p_doc} %"));
            }
        }
    }
    assert!(worse.is_empty(), "the identified rig agrees worse than the documented one: {worse:#?}");
}

#[test]
fn a_parquet_export_opens_in_python() {
    let Some(py) = python("a_parquet_export_opens_in_python") else { return };
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("short.toml");
    std::fs::write(
        &exp,
        "kind = \"position\"\nname = \"export\"\nduration = \"2 s\"\n[initial]\nx = \"50 mm\"\n\
         [[reference]]\nhold = { duration = \"0.5 s\" }\n[[reference]]\nstep = { to = \"60 mm\" }\n\
         [[reference]]\nhold = { duration = \"1.5 s\" }\n",
    )
    .unwrap();
    let rec = dir.path().join("run.mcap");
    run_ok(
        daq()
            .args(["run", "--rig"])
            .arg(ufsc())
            .arg("--experiment")
            .arg(&exp)
            .arg("--out")
            .arg(&rec)
            .args(["--speed", "max"]),
        "daq run",
    );
    let out = dir.path().join("parquet");
    run_ok(daq().arg("export").arg(&rec).args(["--format", "parquet", "--out"]).arg(&out), "daq export");

    let o = std::process::Command::new(&py)
        .arg(workspace_root().join("tests/python/read_parquet.py"))
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", py.display()));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "Python cannot read the Parquet export: {stderr}");
    let j: Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {stderr}"));

    let r = Recording::open(&rec).unwrap();
    let sensors = &j["sensors"];
    assert_eq!(sensors["rows"], r.sensors.len() as u64, "{sensors}");
    assert_eq!(sensors["rows"], 2000);
    for c in ["seq", "t", "x", "p_A", "p_S"] {
        assert!(sensors["columns"].as_array().unwrap().iter().any(|n| n == c), "sensors.{c}: {sensors}");
    }
    let x = r.sensors.column("x").unwrap().as_f64().unwrap();
    let ends = &sensors["ends"]["x"];
    assert_eq!(ends[0].as_f64(), Some(x[0]), "first x, bit for bit");
    assert_eq!(ends[1].as_f64(), Some(x[x.len() - 1]), "last x, bit for bit");
    assert_eq!(j["command"]["rows"], r.command.len() as u64);
    assert_eq!(j["events"]["rows"], r.events.len() as u64);
}
