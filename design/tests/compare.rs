//! `design compare --json`: one object with the three actuators, SI, books closed.

use assert_cmd::Command;

#[test]
fn compare_prints_the_three_actuators_with_closed_books() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::cargo_bin("design").unwrap().current_dir(root).args(["compare", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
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
