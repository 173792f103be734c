//! Driver failures injected in the launch layer (`dem::runtime::fault`, the `fault-injection`
//! feature of dem-runtime, which the facade's dev-dependency turns on): out of device memory at
//! any allocation, and a kernel launch failing in the middle of a step. The run stops with a
//! typed error and the checkpoint on disk stays the last good state, which resumes.
//!
//! The faults belong to the thread that arms them, so these tests run beside the others.

mod common;

use std::path::PathBuf;

use dem::runtime::fault::{self, CL_MEM_OBJECT_ALLOCATION_FAILURE};
use dem::runtime::{Checkpoint, DemError, Device, Simulation};
use dem::scenarios::{RunConfig, Sample, hopper, run};

/// The hopper fill of the tests: 216 spheres, 20 % of the Rayleigh time.
fn fill() -> (dem::runtime::Scene, dem::runtime::SimulationOptions) {
    common::small_fill()
}

fn config(out: PathBuf, name: &str, end_time: f64) -> RunConfig {
    RunConfig {
        end_time,
        output_every: 5,
        out,
        name: name.into(),
        quiet: true,
        plane_extent: 1.0,
        vtk: false,
        checkpoint_every: 5,
        handle_signals: false,
        resume: false,
        overwrite: false,
        until: Vec::new(),
    }
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dem-faults-{}-{name}", std::process::id()))
}

/// The hopper fill runs and checkpoints; its discharge (the fill's checkpoint with the gate
/// removed and the box added, as `hopper discharge --from` builds it) runs out of device memory
/// at each of its allocations in turn. Each time: `DemError::OutOfDeviceMemory` naming the buffer
/// and the driver's status, no buffer left registered, the fill's checkpoint unchanged. With the
/// memory back, the discharge runs from that checkpoint.
#[test]
fn out_of_device_memory_stops_the_run_with_a_typed_error_and_keeps_its_checkpoint() {
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    let out = temp("oom");
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let summary = run(
        &mut sim,
        &scene.walls,
        &config(out.clone(), "fill", 20.0 * options.dt),
        |_| Sample::default(),
    )
    .unwrap();
    drop(sim);
    let saved = std::fs::read(&summary.checkpoint).unwrap();
    let mut discharge = Checkpoint::read(&summary.checkpoint).unwrap();
    assert_eq!(discharge.steps, 20);
    discharge.scene.walls = hopper::discharge_walls();
    let live = device.memory().live_bytes();

    let before = fault::allocations();
    drop(Simulation::from_checkpoint(&device, &discharge, &options).unwrap());
    let allocations = fault::allocations() - before;
    assert!(allocations > 20, "{allocations} allocations");
    for k in 1..=allocations {
        fault::fail_allocation(k);
        let result = Simulation::from_checkpoint(&device, &discharge, &options);
        fault::clear();
        match result {
            Err(DemError::OutOfDeviceMemory {
                name,
                bytes,
                live_bytes,
                code_name,
                ..
            }) => {
                assert_eq!(
                    code_name, "CL_MEM_OBJECT_ALLOCATION_FAILURE",
                    "allocation {k}"
                );
                assert!(
                    !name.is_empty() && bytes > 0,
                    "allocation {k}: {name} {bytes}"
                );
                assert!(live_bytes >= live, "allocation {k}: {live_bytes} < {live}");
            }
            other => panic!("allocation {k}: expected OutOfDeviceMemory, got {other:?}"),
        }
        assert_eq!(
            device.memory().live_bytes(),
            live,
            "allocation {k}: the failed restart left buffers registered"
        );
    }
    // A new simulation, too, fails with the typed error at its first and its last allocation.
    let before = fault::allocations();
    drop(Simulation::new(&device, &scene, &options).unwrap());
    let allocations = fault::allocations() - before;
    for k in [1, allocations] {
        fault::fail_allocation(k);
        let result = Simulation::new(&device, &scene, &options);
        fault::clear();
        assert!(
            matches!(result, Err(DemError::OutOfDeviceMemory { .. })),
            "allocation {k} of {allocations}: {result:?}"
        );
    }
    assert_eq!(std::fs::read(&summary.checkpoint).unwrap(), saved);

    let mut sim = Simulation::from_checkpoint(&device, &discharge, &options).unwrap();
    let summary = run(
        &mut sim,
        &discharge.scene.walls,
        &config(out.clone(), "discharge", 29.5 * options.dt),
        |_| Sample::default(),
    )
    .unwrap();
    assert_eq!((summary.steps, sim.steps()), (10, 30));
    std::fs::remove_dir_all(&out).unwrap();
}

/// A kernel launch fails in the middle of step 11 (after the first half kick and drift moved
/// the particles), as a driver that allocates buffers at their first use reports it: the run
/// loop stops with the driver's error, the checkpoint on disk is the good one of step 10 (the
/// uninterrupted run's, bit for bit), and the simulation refuses to step on or to checkpoint the
/// half-done step.
#[test]
fn a_step_that_fails_part_way_is_neither_saved_nor_continued() {
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    let out = temp("launch");
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let mut outputs = 0;
    let err = run(
        &mut sim,
        &scene.walls,
        &config(out.clone(), "fill", 20.0 * options.dt),
        |_| {
            outputs += 1;
            if outputs == 3 {
                // The output at step 10 (its checkpoint is written after this call): the second
                // launch of step 11 fails.
                fault::fail_launch(2, CL_MEM_OBJECT_ALLOCATION_FAILURE);
            }
            Sample::default()
        },
    )
    .unwrap_err();
    fault::clear();
    assert!(
        matches!(
            err,
            DemError::OpenCl {
                call: "clEnqueueNDRangeKernel",
                code: CL_MEM_OBJECT_ALLOCATION_FAILURE,
                ..
            }
        ),
        "{err:?}"
    );
    let on_disk = Checkpoint::read(&out.join("fill.ckpt")).unwrap();
    let mut straight = Simulation::new(&device, &scene, &options).unwrap();
    straight.run(10).unwrap();
    assert!(
        on_disk == straight.checkpoint().unwrap(),
        "the checkpoint on disk (step {}) is not the good state of step 10",
        on_disk.steps
    );
    assert_eq!(sim.steps(), 10);
    assert!(
        matches!(sim.checkpoint(), Err(DemError::IncompleteStep { step: 11 })),
        "the half-done step 11 can be checkpointed"
    );
    assert!(matches!(
        sim.step(),
        Err(DemError::IncompleteStep { step: 11 })
    ));
    // It resumes.
    let mut resumed = Simulation::from_checkpoint(&device, &on_disk, &options).unwrap();
    resumed.run(10).unwrap();
    straight.run(10).unwrap();
    assert!(resumed.checkpoint().unwrap() == straight.checkpoint().unwrap());
    std::fs::remove_dir_all(&out).unwrap();
}
