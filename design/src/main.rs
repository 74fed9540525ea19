//! The `design` binary: argument parsing and printing only; the work is in the
//! library. Human text on stderr, `--json` one object on stdout; exit 0 ok, 1 failed,
//! 2 bad input.

use clap::{Args, Parser, Subcommand};
use design::{report, DesignError, Requirements, Result, SearchOptions, TargetSpec};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Size a digital electro-hydrostatic actuator (MODEL.md §9).
#[derive(Parser)]
#[command(name = "design", version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Search settings shared by the subcommands.
#[derive(Args, Clone, Copy)]
struct SearchArgs {
    /// Seed of the multi-start (Latin hypercube) search.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of Nelder–Mead starts.
    #[arg(long, default_value_t = SearchOptions::default().starts)]
    starts: usize,
}

impl SearchArgs {
    fn options(self) -> SearchOptions {
        SearchOptions { seed: self.seed, starts: self.starts, ..SearchOptions::default() }
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Areas A_A..A_D and displacements D_1 ≤ D_2 ≤ D_3 from a requirements file.
    Size {
        /// Requirements file (e.g. design/examples/case-study.toml).
        requirements: PathBuf,
        /// Desired distribution: linear, nonlinear or a target file (overrides the file's [target]).
        #[arg(long)]
        target: Option<String>,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write the figures (PNG) into this directory.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Write the design as a rig file (from --template).
        #[arg(long)]
        write_rig: Option<PathBuf>,
        /// Template rig for --write-rig and --verify (its other parameters are kept).
        #[arg(long, default_value = "rigs/ufsc-deha.toml")]
        template: PathBuf,
        /// Run the loaded 70 s position experiment on the design and report tracking and efficiency.
        #[arg(long)]
        verify: bool,
        #[command(flatten)]
        search: SearchArgs,
    },
    /// Displacements only, for the cylinder of an existing rig.
    Pumps {
        /// The rig whose cylinder is kept.
        #[arg(long)]
        rig: PathBuf,
        /// Pump speed (e.g. 600rpm); default the rig's.
        #[arg(long)]
        speed: Option<String>,
        /// Desired distribution between the rig's extreme velocities: linear, nonlinear or a target file.
        #[arg(long, default_value = "linear")]
        target: String,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write the figures (PNG) into this directory.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        search: SearchArgs,
    },
    /// The DEHA, the EHA and the SHA on one position experiment (MODEL.md §8).
    Compare {
        /// Position experiment file.
        #[arg(long, default_value = "experiments/position-load.toml")]
        experiment: PathBuf,
        /// Which actuators, comma-separated (deha, eha, sha).
        #[arg(long, default_value = "deha,eha,sha")]
        actuators: String,
        /// DEHA rig file.
        #[arg(long, default_value = "rigs/ufsc-deha.toml")]
        deha_rig: PathBuf,
        /// EHA rig file.
        #[arg(long, default_value = "rigs/eha.toml")]
        eha_rig: PathBuf,
        /// SHA rig file.
        #[arg(long, default_value = "rigs/sha.toml")]
        sha_rig: PathBuf,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write the comparison figures (positions.png, energy-time.png, energy-bars.png,
        /// efficiency.png, losses.png) into this directory.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Sizes against load.
    Sweep {
        /// Requirements file.
        requirements: PathBuf,
        /// Loads FROM:TO:STEP, e.g. 5kN:40kN:5kN.
        #[arg(long)]
        load: String,
        /// Desired distribution: linear, nonlinear or a target file.
        #[arg(long)]
        target: Option<String>,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Write the sizes-against-load figure (sweep.png) into this directory.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        search: SearchArgs,
    },
}

fn target_of(req: &Requirements, arg: &Option<String>) -> TargetSpec {
    arg.as_deref().map(TargetSpec::from_arg).unwrap_or_else(|| req.target.clone())
}

fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string(v).unwrap_or_default());
}

fn plots_done(files: &[PathBuf]) {
    for f in files {
        eprintln!("plot: {}", f.display());
    }
}

#[allow(clippy::too_many_arguments)]
fn size(
    req_path: &Path,
    target: &Option<String>,
    json: bool,
    plot: &Option<PathBuf>,
    write_rig: &Option<PathBuf>,
    template: &Path,
    verify: bool,
    search: SearchArgs,
) -> Result<()> {
    let req = Requirements::load(req_path)?;
    let target = target_of(&req, target);
    eprintln!(
        "sizing {}: v_max = {:.4} m/s, A_e = {:.3} cm², {} starts (seed {})…",
        req.name,
        req.v_max(),
        req.equivalent_area() * 1e4,
        search.starts,
        search.seed
    );
    let s = design::size(&req, &target, &search.options())?;
    let r = report::Report::new(&s);
    eprint!("{}", report::text(&s, &r));
    let violations = s.problem.violations(&s.actuator, req.bounds.area, 1e-7);
    if !violations.is_empty() {
        return Err(DesignError::Failed(format!("the design breaks: {}", violations.join("; "))));
    }
    eprintln!(
        "constraints: all hold (bounds, mode constraints, A_B = A_e, A_C = A_B/alpha, A_A relation, D_1 ≤ D_2 ≤ D_3)"
    );
    if let Some(dir) = plot {
        plots_done(&design::plot::sizing_plots(dir, &s.name, &r)?);
    }
    if let Some(out) = write_rig {
        let w = design::rigwrite::write(&s, &r, template, out)?;
        eprintln!("wrote {} from {}:", out.display(), template.display());
        for c in &w.changes {
            eprintln!("  {c}");
        }
        for warn in &w.warnings {
            eprintln!("  warning: {warn}");
        }
    }
    if verify {
        let rf = config::rigfile::load(template)?;
        let v = design::verify::verify(&s, &rf.rig)?;
        eprint!("{}", design::verify::text(&v));
    }
    if json {
        print_json(&report::json(&s, &r));
    }
    Ok(())
}

fn pumps(
    rig: &Path,
    speed: &Option<String>,
    target: &str,
    json: bool,
    plot: &Option<PathBuf>,
    search: SearchArgs,
) -> Result<()> {
    let rf = config::rigfile::load(rig)?;
    let n = match speed {
        None => rf.rig.pump.speed,
        Some(s) => config::units::parse_as(s, config::units::Kind::RotationalSpeed)
            .ok()
            .filter(|n| *n > 0.0)
            .ok_or_else(|| {
                DesignError::argument(
                    "--speed",
                    format!("expected a positive rotational speed (e.g. 600rpm), got {s:?}"),
                )
            })?,
    };
    eprintln!("pumps for the cylinder of {} at {:.0} rpm…", rig.display(), n * 60.0);
    let s = design::pumps(&rf.rig, n, &TargetSpec::from_arg(target), &search.options())?;
    let r = report::Report::new(&s);
    eprint!("{}", report::text(&s, &r));
    if let Some(dir) = plot {
        plots_done(&design::plot::sizing_plots(dir, &s.name, &r)?);
    }
    if json {
        print_json(&report::json(&s, &r));
    }
    Ok(())
}

fn sweep(
    req_path: &Path,
    load: &str,
    target: &Option<String>,
    json: bool,
    plot: &Option<PathBuf>,
    search: SearchArgs,
) -> Result<()> {
    let req = Requirements::load(req_path)?;
    let loads = design::parse_load_range(load)?;
    let target = target_of(&req, target);
    eprintln!("sweep {}: {} loads…", req.name, loads.len());
    let points = design::sweep(&req, &target, &loads, &search.options())?;
    eprint!("{}", report::sweep_text(&points));
    if let Some(dir) = plot {
        plots_done(&[design::plot::sweep_plot(dir, &points)?]);
    }
    if json {
        print_json(&report::sweep_json(&points));
    }
    Ok(())
}

fn compare(
    experiment: &Path,
    actuators: &str,
    deha: &Path,
    eha: &Path,
    sha: &Path,
    json: bool,
    plot: &Option<PathBuf>,
) -> Result<()> {
    let which = design::compare::parse_actuators(actuators)?;
    eprintln!("comparing {} on {}…", which.join(", "), experiment.display());
    let (name, c) = design::compare::compare(experiment, &which, deha, eha, sha)?;
    eprint!("{}", design::compare::text(&name, &c));
    if json {
        print_json(&design::compare::json(&name, &c));
    }
    if let Some(dir) = plot {
        plots_done(&design::plot::compare_plots(dir, &name, &c)?);
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match &cli.cmd {
        Cmd::Size { requirements, target, json, plot, write_rig, template, verify, search } => {
            size(requirements, target, *json, plot, write_rig, template, *verify, *search)
        }
        Cmd::Pumps { rig, speed, target, json, plot, search } => pumps(rig, speed, target, *json, plot, *search),
        Cmd::Compare { experiment, actuators, deha_rig, eha_rig, sha_rig, json, plot } => {
            compare(experiment, actuators, deha_rig, eha_rig, sha_rig, *json, plot)
        }
        Cmd::Sweep { requirements, load, target, json, plot, search } => {
            sweep(requirements, load, target, *json, plot, *search)
        }
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("design: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
