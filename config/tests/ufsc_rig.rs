//! `rigs/ufsc-deha.toml` must hold exactly the values of MODEL.md §6 and the
//! assumptions of MODEL.md. The expected numbers are written here from MODEL.md, in SI,
//! never taken from the parser, so a typo in the rig file or a unit slip fails here.

use config::rigfile::{self, Signal};
use model::rig::{PumpLeakage, PumpSuction, SeatValveParams, UnitDelays};
use model::Valve;
use std::path::PathBuf;

fn rig_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml")
}

fn load() -> rigfile::RigFile {
    rigfile::load(&rig_path()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn fluid_cylinder_rod() {
    let r = load().rig;
    assert_eq!(r.name, "ufsc-deha");
    assert_eq!(r.fluid.bulk_modulus, 1.3e9);
    assert_eq!(r.fluid.density, 870.0);
    assert_eq!(r.fluid.vapour_pressure, -1e5); // assumption: -1 bar
    assert_eq!(r.fluid.laminar_transition, 2000.0); // assumption: 0.02 bar
    assert_eq!(r.cylinder.areas, [15.44e-4, 11.02e-4, 7.07e-4, 13.44e-4]);
    assert_eq!(r.cylinder.stroke, 0.2);
    assert_eq!(r.cylinder.dead_volumes, [6.8e-5, 6.9e-5, 6.8e-5, 7.0e-5]);
    assert_eq!(r.cylinder.leakage, [1e-16, 1e-16, 1e-16]);
    assert_eq!(r.mass, 27.0);
    // MODEL.md §1: A_A + A_C = 22.51 cm², A_B + A_D = 24.46 cm².
    assert!((r.area_forward() - 22.51e-4).abs() < 1e-12);
    assert!((r.area_backward() - 24.46e-4).abs() < 1e-12);
}

#[test]
fn friction() {
    let f = load().rig.friction;
    let p = f.positive;
    let n = f.negative;
    assert_eq!((p.sigma0, n.sigma0), (5e6, 5e6));
    assert_eq!((p.sigma1, n.sigma1), (0.1, 0.1));
    assert_eq!((p.sigma2, n.sigma2), (1743.89, 3195.67));
    assert_eq!((p.f_s, n.f_s), (798.96, 763.26));
    assert_eq!((p.f_c, n.f_c), (270.72, 124.67));
    assert_eq!((p.v_s, n.v_s), (0.05, 0.06));
    assert_eq!((p.alpha, n.alpha), (2.0, 2.0));
}

#[test]
fn digital_pump() {
    let r = load().rig;
    assert_eq!(r.pump.speed, 10.0); // 600 rpm in rev/s
    assert_eq!(r.pump.suction, PumpSuction::Tank);
    let d: Vec<f64> = r.pump.pumps.iter().map(|p| p.displacement).collect();
    assert_eq!(d, vec![2.5e-6, 4.0e-6, 6.0e-6]);
    for p in &r.pump.pumps {
        // Assumption: leakage curves not available, coefficient 0.
        assert_eq!(p.leakage, PumpLeakage::Laminar(0.0));
    }
}

#[test]
fn seat_valves_follow_the_table() {
    let r = load().rig;
    let lcu = SeatValveParams {
        normally_open: false,
        t_sod: 0.010,
        t_scd: 0.009,
        t_sor: 0.004,
        t_scr: 0.004,
        c_d12: 0.64,
        c_d21: 0.69,
        d: 0.0063,
        x_vmax: 0.00045,
        f: 1.0,
        omega_on: 2000.0,
        omega_off: 2000.0,
        zeta: 1.0,
    };
    let pump = SeatValveParams {
        normally_open: true,
        t_sod: 0.067,
        t_scd: 0.030,
        t_sor: 0.029,
        t_scr: 0.010,
        c_d12: 0.67,
        c_d21: 0.67,
        d: 0.0046,
        x_vmax: 0.001,
        f: 1.0,
        omega_on: 206.9,
        omega_off: 600.0,
        zeta: 1.0,
    };
    for v in Valve::LCU {
        assert_eq!(*r.valve(v), lcu, "{}", v.name());
    }
    for v in Valve::PUMP {
        assert_eq!(*r.valve(v), pump, "{}", v.name());
    }
    // MODEL.md §6: k_v of an LCU valve ≈ 2.5–3e-7 m³/(s·Pa^0.5) from the geometry.
    let kv = r.valve(Valve::PA).k_v(true, r.fluid.density);
    assert!((2.5e-7..3.0e-7).contains(&kv), "{kv}");
}

#[test]
fn check_relief_volumes_tank() {
    let r = load().rig;
    assert_eq!(r.pump_check.k, 7.5e-7);
    assert_eq!(r.pump_check.p_crack, 2e5);
    assert_eq!(r.pump_check.p_span, 1e5);
    assert_eq!(r.pump_check.dynamic, None); // documented rig: static valve
    assert_eq!(r.anticavitation_check.k, 7.5e-7);
    assert_eq!(r.anticavitation_check.p_crack, 0.2e5);
    assert_eq!(r.anticavitation_check.p_span, 1e5);
    assert_eq!(r.anticavitation_check.dynamic, None);
    assert_eq!(r.relief.p_set, 125e5);
    assert_eq!(r.relief.k, 1e-9);
    assert_eq!(r.volumes.pump_outlet, 2.0e-5);
    assert_eq!(r.volumes.pump_line, 1.5e-4);
    assert_eq!(r.tank_pressure, 0.0);
}

#[test]
fn controller_defaults() {
    let c = load().rig.controller;
    assert_eq!(c.period, 0.001);
    assert_eq!((c.k_p, c.k_i, c.k_d, c.k_v), (1.0, 0.0, 0.0, 2.75));
    assert_eq!(c.dt_min, None);
    assert_eq!(c.dt_v, None);
    assert_eq!(c.lcu_delay, UnitDelays { opening: None, closing: None });
    assert_eq!(c.pump_delay, UnitDelays { opening: None, closing: None });
}

#[test]
fn sensors_and_boosters() {
    let rf = load();
    let names: Vec<&str> = rf.sensors.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        ["p_A", "p_B", "p_C", "p_D", "p_1", "p_2", "p_3", "p_S", "p_T", "x", "F_L", "p_v1", "p_v2", "q_m"]
    );
    for n in ["p_A", "p_B", "p_C", "p_D"] {
        let s = rf.sensor(n).unwrap();
        assert_eq!(s.transmitter, "IFM PU5401");
        assert_eq!((s.min, s.max), (0.0, 250e5));
        assert_eq!(s.signal, Some(Signal::Current4To20mA));
        assert_eq!(s.response_time, Some(0.001));
    }
    for n in ["p_1", "p_2", "p_3", "p_S", "p_T"] {
        let s = rf.sensor(n).unwrap();
        assert_eq!(s.transmitter, "Hydac HDA 844K");
        assert_eq!((s.min, s.max), (0.0, 250e5));
        assert_eq!(s.signal, Some(Signal::Current4To20mA));
        assert_eq!(s.response_time, Some(0.0015));
    }
    let x = rf.sensor("x").unwrap();
    assert!(x.transmitter.starts_with("Balluff BTL5"));
    assert_eq!((x.min, x.max), (0.0, 0.2));
    assert_eq!(x.signal, Some(Signal::Voltage0To10V));
    let f = rf.sensor("F_L").unwrap();
    assert_eq!(f.transmitter, "HBM U2A");
    assert_eq!((f.min, f.max), (-50e3, 50e3));

    let b = rf.boosters.expect("documented rig has boosters");
    assert_eq!((b.v_peak, b.t_peak, b.v_hold, b.t_rev), (24.0, 0.009, 5.0, 0.009));
    let twin = rf.virtual_twin.as_ref().expect("the documented rig names its virtual twin");
    assert!(twin.ends_with("rigs/virtual/ufsc-deha.toml") && twin.exists());
    assert!(rf.text.contains("[cylinder]"));
}

#[test]
fn velocity_set_of_the_documented_rig() {
    let set = model::velocity_set::VelocitySet::from_rig(&load().rig);
    assert_eq!(set.len(), 43);
    let max = set.entries.last().unwrap();
    assert_eq!(max.chamber_mode.name(), "FD");
    assert!((max.area - 9.07e-4).abs() < 1e-12);
    assert!((max.velocity - 0.1378).abs() < 1e-4, "{}", max.velocity);
}

/// The code-built documented rig that the model's tests and benchmark use
/// (`model::rig::reference::ufsc`) is the same rig as the file, field for field.
#[test]
fn file_equals_the_code_built_reference_rig() {
    let file = load().rig;
    let code = model::rig::reference::ufsc();
    // Field by field first, so a failure names the field that differs.
    macro_rules! same_fields {
        ($($field:ident),*) => {$(
            assert_eq!(file.$field, code.$field, stringify!($field));
        )*};
    }
    same_fields!(name, fluid, cylinder, mass, friction, pump);
    for v in Valve::ALL {
        assert_eq!(file.valve(v), code.valve(v), "valve {}", v.name());
    }
    same_fields!(pump_check, anticavitation_check, relief, volumes, tank_pressure, controller);
    // And as a whole (catches a field added to `Rig` but not listed above).
    assert_eq!(file, code);
}
