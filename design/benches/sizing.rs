//! A full sizing of the case study (multi-start + polish, 7 variables of which 4 are
//! free) against the single local start from the source's starting point, in the
//! same process. Run: `cargo bench -p design --bench sizing` (release). Prints both
//! times, their ratio and both e_t; the last line is JSON.

use design::{search, Problem, Requirements, SearchOptions, TargetSpec};
use std::path::Path;
use std::time::Instant;

fn main() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/case-study.toml");
    let req = Requirements::load(&path).expect("case study");
    let v = req.v_max();
    let desired = TargetSpec::Linear.desired(-v, v).expect("target");
    let problem = Problem::sizing(&req, desired);
    let opts = SearchOptions::default();
    let reps = 5;
    let (mut t_global, mut t_local) = (f64::MAX, f64::MAX);
    let (mut e_global, mut e_local, mut evals) = (0.0, 0.0, 0);
    for _ in 0..reps {
        let t0 = Instant::now();
        let g = search::global(&problem, &opts).expect("global");
        t_global = t_global.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        let b = search::baseline(&problem, opts.iterations).expect("baseline");
        t_local = t_local.min(t0.elapsed().as_secs_f64());
        (e_global, e_local, evals) = (g.cost, b.cost, g.evaluations);
    }
    // The objective alone, to show what one evaluation costs.
    let act = problem.actuator(&[0.5; 4]);
    let mut buf = Vec::new();
    let n = 200_000;
    let t0 = Instant::now();
    let mut sink = 0.0;
    for _ in 0..n {
        sink += problem.total_error(std::hint::black_box(&act), &mut buf);
    }
    let per_eval = t0.elapsed().as_secs_f64() / n as f64;
    std::hint::black_box(sink);
    println!(
        "full sizing (multi-start, {} starts, {evals} evaluations): {:.3} s (best of {reps})",
        opts.starts, t_global
    );
    println!("single local start from the source's starting point:      {:.4} s (best of {reps})", t_local);
    println!("ratio multi-start / single start: {:.0}", t_global / t_local);
    println!("e_t: multi-start {:.3} mm/s, single start {:.3} mm/s", e_global * 1e3, e_local * 1e3);
    println!(
        "one objective evaluation: {:.2} µs; budget 10 s: {}",
        per_eval * 1e6,
        if t_global < 10.0 { "met" } else { "NOT met" }
    );
    println!(
        "{}",
        serde_json::json!({"global_s": t_global, "local_s": t_local, "ratio": t_global / t_local,
            "e_t_global": e_global, "e_t_local": e_local, "evaluations": evals, "eval_us": per_eval * 1e6})
    );
}
