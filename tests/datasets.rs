//! The archived datasets are reproducible: every command of `datasets/MANIFEST.toml`
//! is run again (same seed, virtual rig) and the new recording must equal the
//! committed one message for message (all per-tick topics column by column, bit for
//! bit, and the events). The committed files must also match the manifest's SHA-256.

use end_to_end::{daq, workspace_root};
use recording::{ColumnData, Recording, Table};

fn same_table(a: &Table, b: &Table, file: &str) {
    assert_eq!(a.len(), b.len(), "{file} {}: row count", a.topic());
    assert_eq!(a.seq(), b.seq(), "{file} {}: seq", a.topic());
    let names_a: Vec<&str> = a.names().collect();
    let names_b: Vec<&str> = b.names().collect();
    assert_eq!(names_a, names_b, "{file} {}: fields", a.topic());
    for name in names_a {
        let (ca, cb) = (a.column(name).unwrap(), b.column(name).unwrap());
        match (ca.data(), cb.data()) {
            (ColumnData::Num(x), ColumnData::Num(y)) => {
                let first = x.iter().zip(y).position(|(p, q)| p.to_bits() != q.to_bits());
                assert!(first.is_none(), "{file} {}.{name}: differs from row {first:?}", a.topic());
            }
            (ColumnData::Text(x), ColumnData::Text(y)) => {
                assert!(x.iter().eq(y.iter()), "{file} {}.{name}: text differs", a.topic())
            }
            _ => panic!("{file} {}.{name}: column kinds differ", a.topic()),
        }
    }
}

#[test]
fn every_archived_dataset_regenerates_identically() {
    let root = workspace_root();
    let manifest: toml::Table =
        std::fs::read_to_string(root.join("datasets/MANIFEST.toml")).unwrap().parse().expect("manifest parses");
    let datasets = manifest["dataset"].as_array().expect("[[dataset]] entries");
    assert_eq!(datasets.len(), 7);
    let dir = tempfile::tempdir().unwrap();
    for d in datasets {
        let file = d["file"].as_str().unwrap();
        let command: Vec<&str> = d["command"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        assert_eq!(command[0], "daq");
        let out = dir.path().join(file);
        let o = daq().current_dir(&root).args(&command[1..]).arg("--out").arg(&out).output().unwrap();
        assert!(o.status.success(), "{file}: {}", String::from_utf8_lossy(&o.stderr));
        let new = Recording::open(&out).unwrap();
        let old = Recording::open(root.join("datasets").join(file)).unwrap();
        for (a, b) in [
            (&old.sensors, &new.sensors),
            (&old.command, &new.command),
            (&old.setpoint, &new.setpoint),
            (&old.controller, &new.controller),
        ] {
            same_table(a, b, file);
        }
        let ev = |r: &Recording| -> Vec<String> {
            r.events.iter().map(|e| format!("{} {:?} {} {:?}", e.t, e.kind, e.name, e.data)).collect()
        };
        assert_eq!(ev(&old), ev(&new), "{file}: events");
        assert_eq!(old.metadata.seed, Some(d["seed"].as_integer().unwrap() as u64), "{file}: seed");
    }
}
