//! Tests of the checkpoint's packed lists (version 4 on) against the slot layout of versions 1 to
//! 3: a version 3 file written by the build before version 4 (`testdata/v3_contacts.ckpt`, the
//! scene below renumbered and run 20 steps in f64 on PoCL), and files of versions 1 to 3 written
//! by a test-only writer of the slot layout, which the fixture checks byte for byte.

use std::path::Path;

use dem_codegen::{HashFunction, Precision, TableSize};

use crate::cl::device::Device;
use crate::io::checkpoint::{Checkpoint, framed};
use crate::io::lists::{slots_from_packed, total};
use crate::model::materials::Material;
use crate::model::particles::Particle;
use crate::model::scene::Scene;
use crate::model::walls::Wall;
use crate::search::options::SearchOptions;
use crate::solver::Simulation;
use crate::solver::options::SimulationOptions;

/// A 3 × 3 × 3 block of frictional, rolling spheres pressed together on a floor against a side
/// wall: particle and wall contacts with tangential histories.
fn scene() -> Scene {
    let grain = Material {
        friction: 0.4,
        restitution: 0.5,
        rolling_friction: 0.02,
        ..Material::elastic(1e7, 0.3, 2000.0)
    };
    let r = 0.005;
    let mut particles = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                let at = |a: i32| 1.96 * r * f64::from(a);
                particles.push(Particle::at([at(i), at(j), 0.99 * r + at(k)], r, 0));
            }
        }
    }
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles,
        walls: vec![
            Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0),
            Wall::polygon(
                vec![
                    [-0.99 * r, -0.05, 0.0],
                    [-0.99 * r, 0.05, 0.0],
                    [-0.99 * r, 0.05, 0.05],
                    [-0.99 * r, -0.05, 0.05],
                ],
                0,
            ),
        ],
        gravity: [0.0, 0.0, -9.81],
    }
}

fn options() -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(Precision::F64),
        1e-5,
    );
    o.impact_speed = Some(1.0);
    o
}

/// The old build's version 3 file of [`scene`] (renumbered, 20 steps in f64).
const FIXTURE: &[u8] = include_bytes!("testdata/v3_contacts.ckpt");

fn decode(bytes: &[u8]) -> Checkpoint {
    Checkpoint::decode(bytes, Path::new("<test>")).expect("a checkpoint")
}

/// The checkpoint as a file of `version` (1 to 3): its lists in slots of the capacities, zeros
/// past each count, without the slots' particle ids before version 3 (the slots must be in id
/// order) and without the search record before version 2.
fn slot_file(checkpoint: &Checkpoint, version: u32) -> Vec<u8> {
    let old = slotted(checkpoint);
    assert!(
        version == 3 || old.raw.particle_ids.is_empty(),
        "slots in id order"
    );
    let mut body = old.encode();
    // The time origin (f64, u64), which version 5 added at the end.
    body.truncate(body.len() - 16);
    if version < 3 {
        // The empty list of particle ids: its length.
        body.truncate(body.len() - 8);
    }
    if version < 2 {
        // The search record: tag 1, the hash name's length and bytes, the table size.
        let Some(crate::io::search_record::SearchRecord::Igm { hash, .. }) = &old.search else {
            panic!("an IGM run");
        };
        body.truncate(body.len() - (1 + 8 + hash.len() + 4));
    }
    framed(version, &body)
}

/// The checkpoint with its lists in slots of the capacities (as versions 1 to 3 kept them).
fn slotted(checkpoint: &Checkpoint) -> Checkpoint {
    let mut old = checkpoint.clone();
    let real4 = 4 * old.precision.bytes() as usize;
    let (capacity, wall_capacity) = (
        old.contact_capacity as usize,
        old.wall_contact_capacity as usize,
    );
    let r = &mut old.raw;
    (r.contact_ids, r.history) = slots_from_packed(
        &r.contact_counts,
        &r.contact_ids,
        &r.history,
        capacity,
        real4,
    );
    (r.wall_ids, r.wall_history) = slots_from_packed(
        &r.wall_counts,
        &r.wall_ids,
        &r.wall_history,
        wall_capacity,
        real4,
    );
    old
}

/// Bytes of the lists in the file: their counts, ids and histories.
fn list_bytes(checkpoint: &Checkpoint, slots: bool) -> usize {
    let r = &checkpoint.raw;
    let real4 = 4 * checkpoint.precision.bytes() as usize;
    let lists = [
        (
            &r.contact_counts,
            checkpoint.contact_capacity,
            !r.history.is_empty(),
        ),
        (
            &r.wall_counts,
            checkpoint.wall_contact_capacity,
            !r.wall_history.is_empty(),
        ),
    ];
    lists
        .iter()
        .map(|&(counts, capacity, history)| {
            let entries = match slots {
                true => counts.len() * capacity as usize,
                false => total(counts),
            };
            4 * counts.len() + entries * (4 + if history { real4 } else { 0 })
        })
        .sum()
}

#[test]
fn version_3_files_decode_to_the_state_of_their_version_4_encoding() {
    let v3 = decode(FIXTURE);
    // A real test: renumbered slots, contacts and wall contacts with springs.
    let r = &v3.raw;
    assert!(!r.particle_ids.is_empty(), "renumbered");
    assert!(total(&r.contact_counts) > 2 * r.contact_counts.len());
    assert!(total(&r.wall_counts) > 0 && !r.wall_history.is_empty());
    assert!(r.history.iter().any(|&b| b != 0), "springs");
    // Packed in memory: an entry per count.
    assert_eq!(r.contact_ids.len(), total(&r.contact_counts));
    assert_eq!(r.history.len(), 32 * total(&r.contact_counts));
    assert_eq!(r.wall_history.len(), 32 * total(&r.wall_counts));
    // The test's slot writer is the old build's, byte for byte.
    assert!(slot_file(&v3, 3) == FIXTURE, "the slot writer differs");
    let v5_file = v3.to_bytes();
    assert_eq!(v5_file[8..12], 5u32.to_le_bytes());
    // Encoded in place, the file is the body framed: length and checksum patched in after it.
    assert!(
        v5_file == framed(5, &v3.encode()),
        "the in-place file differs"
    );
    let v5 = decode(&v5_file);
    assert!(v5 == v3, "the version 5 file holds another state");
    let v4 = v5;
    // Only the lists changed, and the time origin came: the file is smaller by the slots past
    // the counts, larger by the origin's 16 bytes.
    let (packed, slots) = (list_bytes(&v4, false), list_bytes(&v4, true));
    assert_eq!(FIXTURE.len() + 16 - v5_file.len(), slots - packed);
    assert!(
        4 * packed < slots,
        "{packed} bytes of packed lists, {slots} in slots"
    );
}

#[test]
fn damaged_lists_are_typed_errors() {
    let expect = |file: &[u8], needle: &str| match Checkpoint::decode(file, Path::new("<test>")) {
        Err(crate::error::DemError::Checkpoint { problem, .. }) => {
            assert!(
                problem.contains(needle),
                "{problem:?} should mention {needle:?}"
            )
        }
        other => panic!("{other:?}"),
    };
    // Packed lists an id short of their counts, or with a spring too few.
    let mut bad = decode(FIXTURE);
    bad.raw.contact_ids.pop();
    expect(&bad.to_bytes(), "contact lists");
    let mut bad = decode(FIXTURE);
    bad.raw.wall_history.truncate(32);
    expect(&bad.to_bytes(), "wall contact lists");
    // Slots with a count over the capacity.
    let mut bad = slotted(&decode(FIXTURE));
    bad.raw.wall_counts[0] = 9;
    expect(&framed(3, &bad.encode()), "more than 8");
}

#[test]
fn slot_files_restore_and_continue_bit_for_bit() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let continued = |checkpoint: &Checkpoint| {
        let mut sim =
            Simulation::from_checkpoint(&device, checkpoint, &options()).expect("restored");
        sim.run(15).expect("steps");
        sim.checkpoint().expect("the checkpoint")
    };
    // The old build's file and its version 4 encoding (renumbered slots).
    let fixture = decode(FIXTURE);
    let from_v4 = continued(&decode(&fixture.to_bytes()));
    assert!(continued(&fixture) == from_v4, "the fixture's runs differ");
    assert_eq!(from_v4.steps, 35);
    // A run in id order as files of every version.
    let mut sim = Simulation::new(&device, &scene(), &options()).expect("the simulation");
    sim.run(20).expect("steps");
    let now = sim.checkpoint().expect("the checkpoint");
    assert!(now.raw.particle_ids.is_empty(), "slots in id order");
    let v4_file = now.to_bytes();
    let v4 = decode(&v4_file);
    assert!(v4 == now);
    let (v3, v2) = (decode(&slot_file(&now, 3)), decode(&slot_file(&now, 2)));
    assert!(v3 == v4 && v2 == v4, "versions 2 and 3 hold the same state");
    let mut v1 = decode(&slot_file(&now, 1));
    assert_eq!(v1.search, None, "version 1 did not record the search");
    let expected = continued(&v4);
    assert!(
        continued(&v1) == expected,
        "version 1 continues as version 4"
    );
    v1.search.clone_from(&v4.search);
    assert!(v1 == v4, "the rest is the same");
    // A settled, contacting bed: its version 4 lists are a fraction of the slots.
    let (packed, slots) = (list_bytes(&expected, false), list_bytes(&expected, true));
    assert!(total(&expected.raw.contact_counts) > 2 * 27);
    assert_eq!(
        slot_file(&expected, 3).len() + 16 - expected.to_bytes().len(),
        slots - packed
    );
    assert!(
        4 * packed < slots,
        "{packed} bytes of packed lists, {slots} in slots"
    );
}

/// A version 4 file (the packed lists, no time origin) counts its time from (0, 0), the rest as
/// written; a version 5 file keeps the origin of a run continued with another time step; an
/// origin that is not a time before the step count is a typed error.
#[test]
fn version_4_files_count_from_zero_and_version_5_keeps_its_time_origin() {
    let mut v3 = decode(FIXTURE);
    assert_eq!(v3.time_origin, (0.0, 0));
    assert_eq!(v3.time(), v3.steps as f64 * v3.dt);
    let mut body = v3.encode();
    body.truncate(body.len() - 16);
    let v4 = decode(&framed(4, &body));
    assert!(v4 == v3, "the version 4 file holds another state");
    let origin = (0.125 * v3.dt, v3.steps / 2);
    v3.time_origin = origin;
    let v5 = decode(&v3.to_bytes());
    assert_eq!(v5.time_origin, origin);
    assert_eq!(v5.time(), origin.0 + (v3.steps - origin.1) as f64 * v3.dt);
    for bad in [
        (f64::NAN, 0),
        (-1.0, 0),
        (f64::INFINITY, 0),
        (0.0, v3.steps + 1),
    ] {
        v3.time_origin = bad;
        match Checkpoint::decode(&v3.to_bytes(), std::path::Path::new("t.ckpt")) {
            Err(crate::error::DemError::Checkpoint { problem, .. }) => {
                assert!(problem.contains("is not a time"), "{problem}")
            }
            other => panic!("time origin {bad:?}: {other:?}"),
        }
    }
}
