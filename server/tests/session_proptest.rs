//! Whatever a simulator sends, a session's commands stay inside the platform's limits — engaging,
//! active, and parking on the server's clock — and parking always ends at neutral.

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, PlatformConfig, RejectReason, VehicleSample};
use motion_server::session::{Phase, PhasedCommand, SessionCore, SessionParams};
use proptest::prelude::*;

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![6 => -40.0..40.0f64, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY), 1 => Just(1e12)]
}

fn step() -> impl Strategy<Value = (f64, [f64; 3], [f64; 3], bool)> {
    (
        prop_oneof![8 => 0.002..0.02f64, 1 => -1.0..0.0f64, 1 => 0.1..5.0f64],
        [value(), value(), value()],
        [value(), value(), value()],
        prop::bool::weighted(0.02),
    )
}

fn inside(session: &SessionCore, c: &PhasedCommand) -> Result<(), TestCaseError> {
    let l = session.limits();
    for i in 0..6 {
        let (p, v, a) = (
            c.command.pose[i],
            c.command.velocity[i],
            c.command.acceleration[i],
        );
        prop_assert!(
            p.abs() <= l.position[i] && v.abs() <= l.velocity[i] && a.abs() <= l.acceleration[i],
            "{c:?}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn engage_active_and_parking_stay_inside_and_parking_reaches_neutral(
        steps in proptest::collection::vec(step(), 1..600),
        platform in prop_oneof![Just("stewart-utias"), Just("moog-mb-e-6dof-24")],
        engage in 0.0..1.0f64,
    ) {
        let mut session = SessionCore::new(
            &CueingConfig::from_toml(find(PresetKind::Cueing, "moog-mb-e").expect("preset").toml).expect("valid"),
            &PlatformConfig::from_toml(find(PresetKind::Platform, platform).expect("preset").toml).expect("valid"),
            SessionParams { engage_time_s: engage, ..SessionParams::default() },
        ).expect("session");
        let mut t = 0.0;
        for (dt, force, rate, unreadable) in steps {
            t += dt;
            let sample = if unreadable {
                Err((t, RejectReason::Missing { field: "specific_force" }))
            } else {
                let mut s = VehicleSample::at_rest(t);
                s.specific_force = force.into();
                s.angular_velocity = rate.into();
                Ok(s)
            };
            match session.on_sample(sample) {
                Some(outcome) => inside(&session, &outcome.command)?,
                None => break,
            }
        }
        session.start_parking(motion_server::session::ParkReason::StreamEnded);
        let mut ticks = 0;
        let mut last = None;
        while let Some(c) = session.park_tick() {
            inside(&session, &c)?;
            ticks += 1;
            prop_assert!(ticks < 3000, "parks within 30 s at 100 Hz");
            last = Some(c);
        }
        prop_assert_eq!(session.phase(), Phase::Parked);
        if let Some(c) = last {
            prop_assert_eq!(c.command.pose, [0.0; 6]);
        }
    }
}
