//! `design compare --json --plot DIR`: one object with the three actuators, SI, books
//! closed, and the five comparison figures (one run for both).

use assert_cmd::Command;

#[test]
fn compare_prints_the_three_actuators_with_closed_books_and_plots_them() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let dir = std::env::temp_dir().join(format!("design-compare-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::cargo_bin("design")
        .unwrap()
        .current_dir(root)
        .args(["compare", "--json", "--plot"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["positions.png", "energy-time.png", "energy-bars.png", "efficiency.png", "losses.png"] {
        let bytes = std::fs::read(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}: not a PNG");
        assert!(bytes.len() > 10_000 && bytes.len() < 5_000_000, "{f}: {} bytes", bytes.len());
    }
    let _ = std::fs::remove_dir_all(&dir);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["experiment"], "position-load");
    let eta = |a: &str| v["actuators"][a]["eta"].as_f64().unwrap();
    assert!(eta("deha") > eta("eha") && eta("eha") > 2.0 * eta("sha"));
    for a in ["deha", "eha", "sha"] {
        let x = &v["actuators"][a];
        let e_in = x["E_in"].as_f64().unwrap();
        assert!(
            (x["E_in"].as_f64().unwrap() - x["E_out"].as_f64().unwrap() - x["E_diss"].as_f64().unwrap()).abs() < 1e-6
        );
        assert!(x["losses"]["residual"].as_f64().unwrap().abs() < 0.01 * e_in, "{a}");
        assert!(x["x_rmse"].as_f64().unwrap() < 0.01);
    }
    let bad = Command::cargo_bin("design")
        .unwrap()
        .current_dir(root)
        .args(["compare", "--actuators", "xyz"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}
