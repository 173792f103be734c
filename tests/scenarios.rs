//! Small versions of the paper's problems, asserting physics that could fail: the fill stays in
//! the hopper and settles, the discharge's mass grows at a positive rate (fill → checkpoint →
//! discharge), the avalanche's front advances and stops at the dam.

use std::path::PathBuf;

use dem::runtime::{
    Checkpoint, Device, HashFunction, SearchOptions, Simulation, SimulationOptions, TableSize,
    rayleigh_time,
};
use dem::scenarios::{RunConfig, Sample, avalanche, hopper, run};

fn out(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dem-scenario-{}-{name}", std::process::id()))
}

fn config(name: &str, end_time: f64, output_every: u64, vtk: bool) -> RunConfig {
    RunConfig {
        end_time,
        output_every,
        out: out(name),
        name: name.into(),
        quiet: true,
        plane_extent: 4.0,
        vtk,
        checkpoint_every: 0,
        handle_signals: false,
        resume: false,
        overwrite: false,
        until: Vec::new(),
    }
}

fn options(scene: &dem::runtime::Scene, fraction: f64, impact_speed: f64) -> SimulationOptions {
    let p = &scene.particles[0];
    let dt = fraction * rayleigh_time(&scene.materials[0], p.radius);
    let mut o = SimulationOptions::new(SearchOptions::igm(HashFunction::Morton, TableSize::S2), dt);
    o.impact_speed = Some(impact_speed);
    o
}

/// Is the point inside the hopper (cubic part or pyramid), with a small tolerance?
fn inside_hopper(p: [f64; 3], r: f64) -> bool {
    let z = p[2];
    let half = if z >= hopper::PYRAMID_HEIGHT {
        hopper::WIDTH / 2.0
    } else {
        let o = hopper::ORIFICE / 2.0;
        o + (hopper::WIDTH / 2.0 - o) * z.max(0.0) / hopper::PYRAMID_HEIGHT
    };
    let slack = 0.2 * r;
    z > r * 0.8 && p[0].abs() < half + slack && p[1].abs() < half + slack
}

#[test]
fn hopper_fill_settles_inside_then_discharges() {
    let device = Device::from_env().unwrap();
    let r = 0.04;
    let scene = hopper::fill_scene(r, hopper::lattice_side(r)).unwrap();
    assert_eq!(scene.particles.len(), 12 * 12 * 12);
    let mut sim = Simulation::new(&device, &scene, &options(&scene, 0.2, 5.0)).unwrap();
    let fill = run(
        &mut sim,
        &scene.walls,
        &config("fill", 0.5, 500, true),
        |_| Sample::default(),
    )
    .unwrap();
    // Settles: the kinetic energy at the end is a small part of its peak.
    let peak = fill.rows.iter().map(|r| r.1).fold(0.0, f64::max);
    let last = fill.rows.last().unwrap();
    assert!(
        peak > 0.0 && last.1 < 0.05 * peak,
        "kinetic energy {} J of a peak {peak} J",
        last.1
    );
    let state = sim.state().unwrap();
    for (i, p) in state.positions.iter().enumerate() {
        assert!(
            inside_hopper(*p, r),
            "particle {i} outside the hopper: {p:?}"
        );
    }
    assert!(fill.pvd.as_ref().unwrap().exists());
    let csv = std::fs::read_to_string(&fill.csv).unwrap();
    assert_eq!(csv.lines().count(), fill.rows.len() + 1);

    // Fill → checkpoint → discharge.
    let path = out("fill").join("fill.ckpt");
    sim.checkpoint().unwrap().write(&path).unwrap();
    let mut checkpoint = Checkpoint::read(&path).unwrap();
    checkpoint.scene.walls = hopper::discharge_walls();
    let o = options(&checkpoint.scene, 0.2, 6.0);
    let mut sim = Simulation::from_checkpoint(&device, &checkpoint, &o).unwrap();
    assert!((sim.time() - 0.5).abs() <= sim.dt());
    let walls = checkpoint.scene.walls.clone();
    let discharge = run(
        &mut sim,
        &walls,
        &config("discharge", 0.8, 300, false),
        |p| Sample {
            discharged_mass: Some(hopper::discharged_mass_of(p)),
            front_position: None,
        },
    )
    .unwrap();
    let masses: Vec<f64> = discharge
        .rows
        .iter()
        .map(|r| r.4.discharged_mass.unwrap())
        .collect();
    assert_eq!(masses[0], 0.0, "nothing below the orifice before it opens");
    assert!(
        masses.windows(2).all(|w| w[1] >= w[0]),
        "discharged mass must not fall: {masses:?}"
    );
    let total: f64 = sim.masses().iter().sum();
    let last = *masses.last().unwrap();
    assert!(last > 0.05 * total, "discharged {last} kg of {total} kg");
    let rate = (last - masses[0]) / (discharge.rows.last().unwrap().0 - discharge.rows[0].0);
    assert!(rate > 0.0);
    let csv = std::fs::read_to_string(&discharge.csv).unwrap();
    assert!(
        csv.lines()
            .nth(2)
            .unwrap()
            .split(',')
            .nth(5)
            .unwrap()
            .parse::<f64>()
            .is_ok(),
        "mass flow rate column"
    );
    for p in sim.state().unwrap().positions {
        assert!(
            p[2] > -hopper::BOX_HEIGHT && p[0].abs() < 4.0 && p[1].abs() < 4.0,
            "{p:?}"
        );
    }
    // A discharge's own checkpoint (walls unchanged) continues it.
    let again = sim.checkpoint().unwrap();
    let mut resumed = Simulation::from_checkpoint(&device, &again, &o).unwrap();
    resumed.search_stats().unwrap();
    resumed.run(50).unwrap();
    std::fs::remove_dir_all(out("fill")).unwrap();
    std::fs::remove_dir_all(out("discharge")).unwrap();
}

#[test]
fn avalanche_front_advances_and_stops() {
    let device = Device::from_env().unwrap();
    let scene = avalanche::scene(1000, 0.2).unwrap();
    // The uniform grid refuses any particle that leaves the domain: the runout is closed.
    let mut o = options(&scene, 0.1, 22.0);
    let (lo, hi) = avalanche::domain();
    o.search = SearchOptions::ugm(lo, hi);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    let every = (0.5 / sim.dt()).round() as u64;
    let rebuilds_before = sim.rebuilds().unwrap();
    let summary = run(
        &mut sim,
        &scene.walls,
        &config("avalanche", 14.0, every, false),
        |p| Sample {
            discharged_mass: None,
            front_position: Some(avalanche::front_position_of(p)),
        },
    )
    .unwrap();
    // The summary counts the run's rebuilds of the skin lists (a flow rebuilds, at most once a
    // step) and says them per 1000 steps.
    assert_eq!(summary.rebuilds, sim.rebuilds().unwrap() - rebuilds_before);
    assert!(
        summary.rebuilds > 0 && summary.rebuilds <= summary.steps,
        "{} rebuilds in {} steps",
        summary.rebuilds,
        summary.steps
    );
    let per_1000 = 1000.0 * summary.rebuilds as f64 / summary.steps as f64;
    // The outputs (29: t = 0, 0.5, ..., 14 s) and the checkpoint (at the end only) are timed
    // as parts of the run's seconds.
    assert!(summary.output_seconds > 0.0 && summary.checkpoint_seconds > 0.0);
    assert!(
        summary.output_seconds + summary.checkpoint_seconds < summary.seconds,
        "{summary:?}"
    );
    assert!(
        summary.throughput(1000).ends_with(&format!(
            ", {per_1000:.0} rebuilds per 1000 steps; outputs {:.1} s, checkpoints {:.1} s",
            summary.output_seconds, summary.checkpoint_seconds
        )),
        "{}",
        summary.throughput(1000)
    );
    let fronts: Vec<(f64, f64)> = summary
        .rows
        .iter()
        .map(|r| (r.0, r.4.front_position.unwrap()))
        .collect();
    let (start, end) = (fronts[0].1, fronts.last().unwrap().1);
    assert!(
        end > avalanche::foot() + 10.0,
        "the front reached the runout: {fronts:?}"
    );
    assert!(end > start + 20.0);
    let two_seconds_before = fronts
        .iter()
        .rev()
        .find(|f| f.0 <= fronts.last().unwrap().0 - 2.0)
        .unwrap()
        .1;
    assert!(
        (end - two_seconds_before).abs() < 0.5,
        "the front stopped: {fronts:?}"
    );
    assert!(
        end < avalanche::foot() + avalanche::DAM_DISTANCE + 1.0,
        "held by the dam: {end}"
    );
    let (lo, hi) = avalanche::domain();
    for p in sim.state().unwrap().positions {
        assert!(
            (0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]),
            "outside the domain: {p:?}"
        );
    }
    std::fs::remove_dir_all(out("avalanche")).unwrap();
}

/// A checkpoint interval that is not a multiple of the output interval still writes one
/// checkpoint per interval, at the first output at or after each multiple of it: outputs every
/// 3 steps, checkpoints every 5, so at steps 6, 12, 15, 21, 27 and the end (30). The file on disk
/// is read at every output, before that output's own checkpoint is written.
#[test]
fn checkpoints_come_at_the_first_output_of_each_interval() {
    let device = Device::from_env().unwrap();
    let r = 0.12;
    let scene = hopper::fill_scene(r, 4).unwrap();
    let options = options(&scene, 0.2, 5.3);
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let config = RunConfig {
        checkpoint_every: 5,
        ..config("cadence", 30.0 * options.dt - 1e-12, 3, false)
    };
    let path = config.out.join("cadence.ckpt");
    let _ = std::fs::remove_dir_all(&config.out);
    let mut seen = Vec::new();
    let summary = run(&mut sim, &scene.walls, &config, |_| {
        if let Ok(c) = Checkpoint::read(&path)
            && seen.last() != Some(&c.steps)
        {
            seen.push(c.steps);
        }
        Sample::default()
    })
    .unwrap();
    assert_eq!(summary.steps, 30);
    assert_eq!(seen, [6, 12, 15, 21, 27]);
    assert_eq!(Checkpoint::read(&path).unwrap().steps, 30);
    std::fs::remove_dir_all(&config.out).unwrap();
}
