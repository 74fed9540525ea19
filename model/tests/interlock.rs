//! Property test: whatever the reference and measurements, the delay controller never
//! commands V_Pj and V_Rj of one chamber open in the same tick, and the selection
//! never changes faster than dT_min.

use model::controller::Controller;
use model::rig::reference::ufsc;
use model::rig::{Chamber, UnitDelays, Valve};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn no_short_circuit_and_dwell_time(
        refs in prop::collection::vec((0.0f64..0.2, 1usize..400), 1..20),
        noise in prop::collection::vec(-0.05f64..0.05, 64),
        lcu_open in prop::option::of(0.0f64..0.05),
        lcu_close in prop::option::of(0.0f64..0.05),
        dt_min in prop::option::of(0.0f64..0.2),
    ) {
        let rig = ufsc();
        let mut p = rig.controller.clone();
        p.lcu_delay = UnitDelays { opening: lcu_open, closing: lcu_close };
        p.dt_min = dt_min;
        let mut c = Controller::new(&rig, &p);
        let dt_min = c.selector.dt_min;
        let mut t = 0.0;
        let mut x = 0.1;
        let mut last_index = c.selector.current();
        let mut last_change = f64::NEG_INFINITY;
        let mut k = 0usize;
        for (x_ref, ticks) in refs {
            for _ in 0..ticks {
                // A crude plant: move at the selected velocity, plus measurement noise.
                let meas = x + noise[k % noise.len()] * 0.1;
                let out = c.step(t, x_ref, meas);
                for ch in Chamber::ALL {
                    prop_assert!(!(out.commands[Valve::supply(ch).index()] && out.commands[Valve::ret(ch).index()]),
                        "chamber {} short-circuited at t = {t}", ch.name());
                }
                if out.index != last_index {
                    prop_assert!(t - last_change >= dt_min - 1e-9, "selection changed after {} s < dT_min {dt_min}", t - last_change);
                    last_change = t;
                    last_index = out.index;
                }
                x = (x + out.v_sel * 1e-3).clamp(0.0, 0.2);
                t += 1e-3;
                k += 1;
            }
        }
    }
}
