//! While the lockstep plant waits for a step's `valve_command`, it sends the step's
//! `/clock` tick again along with its outputs. A controller that missed the step's force
//! demand (its reader matched the disturbance generator's writer just after the sample)
//! can only answer once the generator, seeing the tick repeated, repeats the demand;
//! resending the outputs alone left such a start-up waiting for ever. Drives
//! `run(config, io)` through its channels.

use brake_plant_sim_node::plant::{run, PlantInput, PlantNodeConfig, PlantOutput};

use crate::common::{next, plant_io};

#[tokio::test]
async fn waiting_for_the_valve_command_repeats_the_tick_and_the_outputs() {
    let mut cfg = PlantNodeConfig::default();
    cfg.node.wait_for_disturbance = true;
    cfg.node.duration = 2.0 * cfg.integration.step;
    let (tx, mut rx, io) = plant_io(64);
    let task = tokio::spawn(run(cfg, io));
    assert_eq!(next(&mut rx).await, PlantOutput::Clock { stamp_ns: 0 });
    tx.send(PlantInput::Friction {
        stamp_ns: 0,
        friction_coefficient: 0.38,
    })
    .await
    .unwrap();
    tx.send(PlantInput::Suspension {
        stamp_ns: 0,
        suspension_travel: 0.0,
        arm_length_change: 0.0,
    })
    .await
    .unwrap();
    let first = next(&mut rx).await;
    assert!(
        matches!(first, PlantOutput::State { stamp_ns: 0, .. }),
        "{first:?}"
    );
    // No command: after the resend interval the tick and then the same outputs come again.
    for round in 0..2 {
        assert_eq!(
            next(&mut rx).await,
            PlantOutput::Clock { stamp_ns: 0 },
            "round {round}"
        );
        assert_eq!(next(&mut rx).await, first, "round {round}");
    }
    tx.send(PlantInput::Valve {
        stamp_ns: 0,
        spool_position: 0.0,
    })
    .await
    .unwrap();
    let step = cfg_step();
    assert_eq!(next(&mut rx).await, PlantOutput::Clock { stamp_ns: step });
    drop(tx);
    let _ = task.await;
}

fn cfg_step() -> i64 {
    (PlantNodeConfig::default().integration.step * 1e9).round() as i64
}
