//! Property test: no command, state or time step, however bad (NaN, ∞, huge, wrong length),
//! makes a plant panic; it either steps or returns a `PlantError`, and its state stays finite.

use proptest::prelude::*;
use spine_sim::plants::by_name;
use spine_sim::ActuatorCommand;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        -1e3..1e3f64,
        -10.0..10.0f64,
    ]
}

fn any_cmd() -> impl Strategy<Value = ActuatorCommand> {
    let v = || proptest::collection::vec(any_f64(), 0..5);
    prop_oneof![
        Just(ActuatorCommand::Disabled),
        v().prop_map(ActuatorCommand::Torque),
        v().prop_map(ActuatorCommand::Acceleration),
        v().prop_map(ActuatorCommand::Velocity),
        (v(), v(), v()).prop_map(|(u0_nm, k4, qdd_ref)| ActuatorCommand::AccelLoop {
            u0_nm,
            k4,
            qdd_ref
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn plants_never_panic(
        name in prop_oneof![Just("arm3"), Just("arm2"), Just("balancer")],
        q0 in proptest::collection::vec(any_f64(), 0..5),
        cmds in proptest::collection::vec((any_cmd(), any_f64()), 1..6),
    ) {
        let mut p = by_name(name).expect("known");
        let _ = p.reset(&q0, &q0);
        for (cmd, dt) in &cmds {
            let dt = if dt.is_finite() { dt.abs() * 1e-4 } else { *dt };
            let _ = p.step(cmd, dt);
            let s = p.sample();
            prop_assert!(s.position.iter().chain(&s.velocity).all(|v| v.is_finite()));
        }
    }
}
