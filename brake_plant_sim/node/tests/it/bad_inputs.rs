//! Bad samples on every topic the plant subscribes (NaN, inf, absurd spool positions, mu
//! outside [0, 1], out-of-order stamps, undecodable payloads) are rejected with a
//! diagnostic and leave the plant's state untouched; it keeps running. Drives
//! `run(config, io)` through its channels, no DDS needed.

use brake_node::diagnostics::{Diagnostic, Level};
use brake_plant_sim::plant::{Plant, PlantInputs};
use brake_plant_sim_node::plant::{run, PlantInput, PlantNodeConfig, PlantOutput};

use crate::common::{next, plant_io};

#[tokio::test]
async fn bad_samples_are_rejected_and_the_state_stays_on_the_good_ones() {
    let mut cfg = PlantNodeConfig::default();
    cfg.node.duration = 2.0 * cfg.integration.step; // two lockstep steps
    cfg.node.report_interval = 0.0; // every rejection reported, to be checked one by one
    let (tx, mut rx, io) = plant_io(64);
    let task = tokio::spawn(run(cfg.clone(), io));
    assert_eq!(next(&mut rx).await, PlantOutput::Clock { stamp_ns: 0 });
    let PlantOutput::State {
        stamp_ns: 0,
        state: s0,
        ..
    } = next(&mut rx).await
    else {
        panic!("no state at t = 0")
    };

    use PlantInput::*;
    let bad = [
        (
            Valve {
                stamp_ns: 0,
                spool_position: f64::NAN,
            },
            "not a finite",
        ),
        (
            Valve {
                stamp_ns: 0,
                spool_position: f64::INFINITY,
            },
            "not a finite",
        ),
        (
            Valve {
                stamp_ns: 0,
                spool_position: 1.0,
            },
            "outside",
        ),
        (
            Friction {
                stamp_ns: 0,
                friction_coefficient: 1.5,
            },
            "outside",
        ),
        (
            Friction {
                stamp_ns: 0,
                friction_coefficient: -0.1,
            },
            "outside",
        ),
        (
            Suspension {
                stamp_ns: 0,
                suspension_travel: f64::NAN,
                arm_length_change: 0.0,
            },
            "not a finite",
        ),
        (
            Suspension {
                stamp_ns: 0,
                suspension_travel: 0.0,
                arm_length_change: 3.0,
            },
            "outside",
        ),
        (
            Malformed {
                topic: "valve_command".into(),
                message: "unexpected end of input".into(),
            },
            "valve_command: cannot decode",
        ),
        (
            Malformed {
                topic: "/clock".into(),
                message: "unexpected end of input".into(),
            },
            "/clock: cannot decode",
        ),
    ];
    for (input, words) in bad {
        tx.send(input.clone()).await.unwrap();
        match next(&mut rx).await {
            PlantOutput::Diagnostic(Diagnostic {
                level: Level::Warn,
                message,
                ..
            }) => assert!(message.contains(words), "{input:?}: `{message}`"),
            other => panic!("{input:?} not rejected: {other:?}"),
        }
    }
    // The good command for step 0 moves the plant on.
    let y = 3e-4;
    tx.send(Valve {
        stamp_ns: 0,
        spool_position: y,
    })
    .await
    .unwrap();
    assert_eq!(next(&mut rx).await, PlantOutput::Clock { stamp_ns: 50_000 });
    let PlantOutput::State {
        stamp_ns: 50_000,
        state: s1,
        inputs,
        ..
    } = next(&mut rx).await
    else {
        panic!("no state at t = 50 us")
    };
    // Exactly one step with the good command and the initial mu / geometry.
    let plant = Plant::new(cfg.plant_params()).unwrap();
    let u = PlantInputs {
        spool_position: y,
        friction_coefficient: cfg.node.initial_friction_coefficient,
        ..PlantInputs::default()
    };
    let want = plant.step(&s0, &u, &plant.pose(0.0, 0.0).unwrap());
    assert_eq!(s1, want, "state moved by a rejected sample");
    assert_eq!(inputs.friction_coefficient, 0.38);
    // An older stamp than the accepted one is out of order.
    tx.send(Valve {
        stamp_ns: -50_000,
        spool_position: y,
    })
    .await
    .unwrap();
    match next(&mut rx).await {
        PlantOutput::Diagnostic(Diagnostic { message, .. }) => {
            assert!(message.contains("before the last accepted"), "{message}")
        }
        other => panic!("out-of-order command not rejected: {other:?}"),
    }
    tx.send(Valve {
        stamp_ns: 50_000,
        spool_position: y,
    })
    .await
    .unwrap();
    let s = task.await.unwrap().unwrap();
    assert_eq!(s.steps, 2);
    assert_eq!(s.rejected, 10);
}
