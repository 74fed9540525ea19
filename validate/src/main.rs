//! `validate F.mcap... --rig R.toml [--mode closed-loop|valves] [--thresholds T.toml]
//! [--report DIR] [--export SIM.mcap] [--json]`
//!
//! Thin binary over the `validate` library: parses arguments, validates the files in
//! parallel (all cores, progress on stderr when it is a terminal), prints a summary
//! (or, with `--json`, one JSON object on stdout and the summary on stderr) whose last
//! line is `N passed, N failed`. Exit 0: every file passed; 1: a limit was violated
//! or a replay failed; 2: bad input (file, argument, rig or thresholds file), with a
//! message naming the file and the field.

use clap::Parser;
use config::rigfile::RigFile;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use validate::metrics::{FileResult, Violation};
use validate::thresholds::Thresholds;
use validate::{export, report, FileValidation, Mode, Options, ValidateError};

/// Replays bench recordings through the model and scores model against bench.
#[derive(Parser, Debug)]
#[command(name = "validate", version)]
struct Args {
    /// Recordings (MCAP, FORMAT.md).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// The rig file whose parameters the model uses.
    #[arg(long)]
    rig: PathBuf,
    /// closed-loop: the model's controller on the recorded reference; valves: the
    /// recorded valve commands drive the plant.
    #[arg(long, value_enum, default_value_t = Mode::ClosedLoop)]
    mode: Mode,
    /// Limits per metric and signal (TOML).
    #[arg(long)]
    thresholds: Option<PathBuf>,
    /// Write report.md and PNG overlays into this directory.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the simulated signals as a recording (several inputs: SIM-<input stem>.mcap).
    #[arg(long)]
    export: Option<PathBuf>,
    /// One JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// The export path of input `i` of `n`.
fn export_path(base: &Path, input: &Path, n: usize) -> PathBuf {
    if n == 1 {
        return base.to_path_buf();
    }
    let stem = base.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "sim".into());
    let ext = base.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "mcap".into());
    base.with_file_name(format!("{stem}-{}.{ext}", report::stem(&input.display().to_string())))
}

/// One element of `files` in the JSON: a scored file, or a file that could not be
/// scored (its error is also its one violation, so `violations` is never empty for a
/// failed file).
#[derive(Serialize)]
#[serde(untagged)]
enum Entry {
    Scored(Box<FileResult>),
    Failed { file: String, mode: &'static str, error: String, violations: Vec<Violation> },
}

/// The `--json` document (fields serialised in this order).
#[derive(Serialize)]
struct Doc {
    files: Vec<Entry>,
    passed: usize,
    failed: usize,
}

struct Outcome {
    result: Result<FileResult, ValidateError>,
    report_section: Option<String>,
}

fn run_one(path: &Path, rig: &RigFile, opts: &Options, args: &Args, n: usize, bar: &ProgressBar) -> Outcome {
    let mut progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let v: FileValidation = match validate::validate_file(path, rig, opts, &mut progress) {
        Ok(v) => v,
        Err(e) => return Outcome { result: Err(e), report_section: None },
    };
    bar.finish_and_clear();
    if let Some(base) = &args.export {
        let out = export_path(base, path, n);
        let ctx = export::ExportContext {
            metadata: &v.metadata,
            experiment: v.experiment.as_ref(),
            rig_text: &rig.text,
            rig_path: &rig.path,
            mode: opts.mode,
        };
        if let Err(e) = export::write(&out, &v.aligned, &v.sim, &ctx) {
            return Outcome { result: Err(e), report_section: None };
        }
    }
    let mut report_section = None;
    if let Some(dir) = &args.report {
        match report::plots(dir, &v) {
            Ok(plots) => report_section = Some(report::markdown(&v.result, &plots)),
            Err(e) => return Outcome { result: Err(e), report_section: None },
        }
    }
    Outcome { result: Ok(v.result), report_section }
}

fn human(r: &FileResult) -> String {
    let mut s = format!(
        "{}: {} ({} mode, rig {}, {:.1} s, replay {:.2} s)\n",
        r.file,
        if r.passed() { "passed" } else { "FAILED" },
        r.mode.as_str(),
        r.rig,
        r.duration,
        r.replay.wall_time
    );
    for (name, m) in &r.signals.0 {
        let (k, u) = validate::display_scale(name);
        s += &format!(
            "  {name:<4} RMSE {:>8.3} {u:<3} fit {:>7} %  max {:>8.3} {u:<3} outside tube {:>6.2} %\n",
            m.rmse * k,
            m.fit.map_or("—".into(), |f| format!("{f:.2}")),
            m.max_abs * k,
            m.tube_outside * 100.0
        );
    }
    for st in &r.steps {
        let f = |v: Option<f64>, k: f64, d: usize| v.map_or("—".to_string(), |v| format!("{:.*}", d, v * k));
        s += &format!(
            "  step {:>6.2} s {:>5.1} → {:>5.1} mm: start delay {} / {} ms, settling {} / {} s, overshoot {:.2} / {:.2} mm, steady-state error {} / {} mm (model / bench)\n",
            st.t,
            st.from * 1e3,
            st.to * 1e3,
            f(st.model.start_delay, 1e3, 0),
            f(st.bench.start_delay, 1e3, 0),
            f(st.model.settling_time, 1.0, 2),
            f(st.bench.settling_time, 1.0, 2),
            st.model.overshoot * 1e3,
            st.bench.overshoot * 1e3,
            f(st.model.steady_state_error, 1e3, 3),
            f(st.bench.steady_state_error, 1e3, 3),
        );
    }
    for n in &r.notes {
        s += &format!("  note: {n}\n");
    }
    for v in &r.violations {
        s += &format!("  violated: {}\n", v.message);
    }
    s
}

fn main() -> ExitCode {
    let args = Args::parse();
    let rig = match config::rigfile::load(&args.rig) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("validate: {e}");
            return ExitCode::from(2);
        }
    };
    let thresholds = match &args.thresholds {
        Some(p) => match Thresholds::load(p) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("validate: {e}");
                return ExitCode::from(2);
            }
        },
        None => Thresholds::default(),
    };
    if let Some(dir) = &args.report {
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!("validate: {}: cannot create the report directory: {e}", dir.display());
            return ExitCode::from(2);
        }
    }
    let mode = args.mode;
    let opts = Options { mode, thresholds };
    let n = args.files.len();

    // Bars on a terminal only, and never under --json (a caller may be reading stderr).
    let multi = MultiProgress::with_draw_target(if std::io::stderr().is_terminal() && !args.json {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let style = ProgressStyle::with_template("{prefix:30!} [{bar:30}] {percent:>3}% {elapsed}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    let bars: Vec<ProgressBar> = args
        .files
        .iter()
        .map(|f| {
            let b = multi.add(ProgressBar::new(1));
            b.set_style(style.clone());
            b.set_prefix(f.display().to_string());
            b
        })
        .collect();
    let outcomes: Vec<Outcome> = args
        .files
        .par_iter()
        .zip(bars.par_iter())
        .map(|(f, bar)| {
            let o = run_one(f, &rig, &opts, &args, n, bar);
            bar.finish_and_clear();
            o
        })
        .collect();
    let _ = multi.clear();

    let mut bad_input = false;
    let (mut passed, mut failed) = (0usize, 0usize);
    let mut text = String::new();
    let mut files_json = Vec::new();
    let mut sections = Vec::new();
    for (f, o) in args.files.iter().zip(outcomes) {
        match o.result {
            Ok(r) => {
                if r.passed() {
                    passed += 1;
                } else {
                    failed += 1;
                }
                text += &human(&r);
                sections.extend(o.report_section);
                files_json.push(Entry::Scored(Box::new(r)));
            }
            Err(e) => {
                failed += 1;
                if e.is_bad_input() {
                    bad_input = true;
                    eprintln!("validate: bad input: {e}");
                } else {
                    text += &format!("{}: FAILED: {e}\n", f.display());
                }
                let kind = if e.is_bad_input() { "input" } else { "replay" };
                files_json.push(Entry::Failed {
                    file: f.display().to_string(),
                    mode: mode.as_str(),
                    error: e.to_string(),
                    violations: vec![Violation {
                        signal: String::new(),
                        metric: kind.into(),
                        limit_key: String::new(),
                        value: f64::NAN,
                        limit: f64::NAN,
                        message: e.to_string(),
                    }],
                });
            }
        }
    }
    if let Some(dir) = &args.report {
        match report::write_markdown(dir, &sections, passed, failed) {
            Ok(p) => text += &format!("report: {}\n", p.display()),
            Err(e) => {
                eprintln!("validate: {e}");
                return ExitCode::from(1);
            }
        }
    }
    text += &format!("{passed} passed, {failed} failed\n");
    if args.json {
        let doc = Doc { files: files_json, passed, failed };
        match serde_json::to_string(&doc) {
            Ok(j) => println!("{j}"),
            Err(e) => {
                eprintln!("validate: cannot serialise the results: {e}");
                return ExitCode::from(1);
            }
        }
        eprint!("{text}");
    } else {
        print!("{text}");
    }
    if bad_input {
        ExitCode::from(2)
    } else if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
