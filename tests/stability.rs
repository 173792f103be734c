//! Numerical stability: stress runs at growing time steps (the guards stop them with typed errors,
//! never NaN output), a packed bed that neither heats up nor creeps, precision far from the
//! origin, bit-identical reruns, and bad input refused with typed errors.

mod common;
#[path = "common/stress.rs"]
mod stress;

use std::fmt::Write as _;

use dem::runtime::{DemError, Device, Precision, Simulation};
use stress::*;

/// Fractions of the Rayleigh time of the table: the issue's five, then larger ones until every
/// case has failed.
const TABLE_FRACTIONS: [f64; 12] = [0.1, 0.2, 0.4, 0.5, 0.6, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0];

fn describe(o: &Outcome) -> (String, String, String, String) {
    match &o.error {
        None => ("stable".into(), String::new(), String::new(), String::new()),
        Some(DemError::Unstable {
            particle,
            step,
            quantity,
        }) => {
            // The kinds are listed in the order they were first seen.
            let kind = if quantity.starts_with("a non-finite") {
                "non-finite first"
            } else if quantity.starts_with("an overlap") {
                "overlap first"
            } else {
                "speed first"
            };
            (
                format!("Unstable ({kind})"),
                step.to_string(),
                particle.to_string(),
                quantity.replace(',', ";"),
            )
        }
        Some(e) => (
            format!("error: {e}").replace(',', ";"),
            String::new(),
            String::new(),
            String::new(),
        ),
    }
}

/// The whole table of docs/stability.md: `cargo test --test stability -- --ignored
/// stability_table --nocapture` writes docs/data/stability.csv.
#[test]
#[ignore = "the full table (about 15 s); CI runs the cases below"]
fn stability_table() {
    let device = Device::from_env().unwrap();
    let mut csv = String::from(
        "scene,precision,dt_over_rayleigh,steps,steps_per_contact,outcome,step,particle,quantity,max_overlap_over_radius,max_speed_m_s,speed_bound_m_s,finite\n",
    );
    let scenes = [
        ("dense_packing", dense_packing(5), 1000.0 * rayleigh()),
        ("impact_20m_s", impact(20.0), 200.0 * rayleigh()),
    ];
    for (name, scene, duration) in &scenes {
        for precision in [Precision::F32, Precision::F64] {
            for &f in &TABLE_FRACTIONS {
                let start = std::time::Instant::now();
                let o = stress(&device, scene, precision, f, *duration, 200);
                let (outcome, step, particle, quantity) = describe(&o);
                let _ = writeln!(
                    csv,
                    "{name},{},{f},{},{:.2},{outcome},{step},{particle},{quantity},{:.4},{:.3},{:.3},{}",
                    precision.name(),
                    o.steps,
                    o.steps_per_contact,
                    o.max_overlap,
                    o.max_speed,
                    o.speed_bound,
                    o.finite
                );
                println!(
                    "{name} {} {f}: {outcome} {step} {quantity} overlap {:.4} speed {:.3} ({:.1} s)",
                    precision.name(),
                    o.max_overlap,
                    o.max_speed,
                    start.elapsed().as_secs_f64()
                );
            }
        }
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/data/stability.csv");
    dem::runtime::write_atomically(&path, csv.as_bytes()).unwrap();
    println!("wrote {}", path.display());
}

/// Far from the origin: the table of docs/stability.md, measured with the precision limit off.
#[test]
#[ignore = "part of the table of docs/stability.md"]
fn far_from_origin_table() {
    let device = Device::from_env().unwrap();
    let mut csv = String::from(
        "precision,offset_m,offset_over_radius,max_position_error_over_radius,max_velocity_error_m_s\n",
    );
    for precision in [Precision::F32, Precision::F64, Precision::Mixed] {
        for offset in [1.0, 2.0, 3.0, 5.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7] {
            let r = far_from_origin(&device, precision, offset, 800, Some(f64::INFINITY));
            let (dx, dv) = match r {
                Ok(v) => v,
                Err(e) => {
                    println!("{} {offset}: {e}", precision.name());
                    (f64::NAN, f64::NAN)
                }
            };
            println!(
                "{} {offset:e}: dx {dx:.3e} r, dv {dv:.3e} m/s",
                precision.name()
            );
            let _ = writeln!(
                csv,
                "{},{offset},{},{dx:.4e},{dv:.4e}",
                precision.name(),
                offset / RADIUS
            );
        }
    }
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/data/far_from_origin.csv");
    dem::runtime::write_atomically(&path, csv.as_bytes()).unwrap();
}

/// A run whose guards are all off but the non-finite one blows up to NaN/Inf and stops with a
/// typed error naming the step, the particle and the quantity.
#[test]
fn non_finite_states_stop_the_run_with_a_typed_error() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F32, Precision::F64] {
        let mut o = options(precision, 2.0);
        o.max_overlap = f64::MAX;
        o.max_speed = Some(f64::INFINITY);
        let mut sim = Simulation::new(&device, &dense_packing(4), &o).unwrap();
        let mut error = None;
        for _ in 0..400 {
            if let Err(e) = sim.run(5) {
                error = Some(e);
                break;
            }
        }
        match error {
            Some(DemError::Unstable { step, quantity, .. }) => {
                assert!(quantity.contains("non-finite"), "{quantity}");
                assert!(step > 0 && step <= sim.steps(), "step {step}");
            }
            other => panic!("{precision:?}: expected a non-finite guard, got {other:?}"),
        }
    }
}

/// The CI part of the table: both scenes in both precisions run stable at 10 % and 40 % of the
/// Rayleigh time (finite, overlaps below a quarter of the radius, speeds within the bound), and
/// at 70 % and 100 % stop with [`DemError::Unstable`] (the table has them unstable) before any
/// non-finite state is sampled, by the guards below: the same kinds at the same steps in f32 and
/// f64 (measured on PoCL; docs/stability.md). The packing's speed guard fires first and the
/// overlap guard some steps later (both seen before the guards are read); at the impact the
/// overlap guard (with a particle at 70 %, with the wall at 100 %) and the speed guard fire in
/// the same step.
#[test]
fn growing_time_steps_are_stable_then_stopped_by_the_guards() {
    let device = Device::from_env().unwrap();
    let scenes = [
        ("dense packing", dense_packing(4), 100.0 * rayleigh()),
        ("impact", impact(20.0), 100.0 * rayleigh()),
    ];
    for (name, scene, duration) in &scenes {
        for precision in [Precision::F32, Precision::F64] {
            for f in [0.1, 0.4] {
                let o = stress(&device, scene, precision, f, *duration, 10);
                assert!(o.error.is_none(), "{name} {precision:?} {f}: {:?}", o.error);
                assert!(
                    o.finite && o.max_overlap < 0.25 && o.max_speed < o.speed_bound,
                    "{name} {precision:?} {f}: {o:?}"
                );
            }
            for f in [0.7, 1.0] {
                let o = stress(&device, scene, precision, f, *duration, 10);
                let expected: &[(Guard, u64)] = match (*name, f) {
                    ("dense packing", 0.7) => {
                        &[(Guard::Speed, 20), (Guard::ParticleOrWallOverlap, 26)]
                    }
                    ("dense packing", _) => &[(Guard::Speed, 6), (Guard::ParticleOrWallOverlap, 8)],
                    ("impact", 0.7) => &[(Guard::ParticleOverlap, 8), (Guard::Speed, 8)],
                    _ => &[(Guard::WallOverlap, 5), (Guard::Speed, 5)],
                };
                match &o.error {
                    Some(DemError::Unstable { step, quantity, .. }) => {
                        let mut seen = guard_kinds(quantity);
                        seen.sort_by_key(|&(guard, first)| (first, guard));
                        assert_eq!(seen, expected, "{name} {precision:?} {f}: {quantity}");
                        assert_eq!(*step, expected[0].1, "{o:?}");
                    }
                    other => panic!("{name} {precision:?} {f}: expected Unstable, got {other:?}"),
                }
                assert!(
                    o.finite,
                    "{name} {precision:?} {f}: a non-finite state was sampled"
                );
            }
        }
    }
}

/// The scenario run loop on a run that blows up: it stops with the typed error, every CSV row
/// and ParaView frame written is finite, the `.pvd` index is whole, and the checkpoint on disk is
/// the last good state, which restarts.
#[test]
fn the_run_loop_writes_no_nan_and_keeps_the_last_good_checkpoint() {
    use dem::runtime::Checkpoint;
    use dem::scenarios::{RunConfig, Sample, run};
    let device = Device::from_env().unwrap();
    let scene = impact(20.0);
    let o = options(Precision::F64, 1.0);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    let out = std::env::temp_dir().join(format!("dem-stability-{}-blowup", std::process::id()));
    let config = RunConfig {
        end_time: 100.0 * o.dt,
        output_every: 2,
        out: out.clone(),
        name: "blowup".into(),
        quiet: true,
        plane_extent: 0.1,
        vtk: true,
        checkpoint_every: 2,
        handle_signals: false,
        resume: false,
        overwrite: false,
        until: Vec::new(),
    };
    let err = run(&mut sim, &scene.walls, &config, |_| Sample::default()).unwrap_err();
    let DemError::Unstable { step, .. } = err else {
        panic!("expected Unstable, got {err:?}")
    };
    let csv = std::fs::read_to_string(out.join("blowup.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(!rows.is_empty());
    for row in &rows {
        for field in row.split(',').filter(|f| !f.is_empty()) {
            let v: f64 = field.parse().unwrap();
            assert!(v.is_finite(), "{row}");
        }
    }
    let checkpoint = Checkpoint::read(&out.join("blowup.ckpt")).unwrap();
    assert!(
        checkpoint.steps < step,
        "checkpoint at {} after the failure at {step}",
        checkpoint.steps
    );
    assert_eq!(checkpoint.steps % 2, 0);
    assert!(
        checkpoint.scene.particles.iter().all(|p| p
            .position
            .iter()
            .chain(&p.velocity)
            .all(|v| v.is_finite()))
    );
    let pvd = std::fs::read_to_string(out.join("blowup.pvd")).unwrap();
    assert!(pvd.trim_end().ends_with("</VTKFile>"));
    assert_eq!(pvd.matches("<DataSet").count(), 2 * rows.len());
    // The last good state restarts; with a time step the table has stable it runs on.
    let mut restarted =
        Simulation::from_checkpoint(&device, &checkpoint, &options(Precision::F64, 0.2)).unwrap();
    assert_eq!(restarted.steps(), checkpoint.steps);
    restarted.run(100).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}

/// A restart measures the overlaps of the restored state for its speed bound, as a new
/// simulation measures its scene's, so the bound does not depend on `max_initial_overlap` (which
/// only checks new scenes) and stays finite with that check off (`f64::INFINITY`). Restarted at
/// step 0, the dense packing at 100 % of the Rayleigh time gets the new run's bound and is
/// stopped by the speed guard at the same step, with the same error.
#[test]
fn a_restart_bounds_speeds_by_its_measured_overlaps() {
    let device = Device::from_env().unwrap();
    let o = options(Precision::F64, 1.0);
    let scene = dense_packing(4);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    let checkpoint = sim.checkpoint().unwrap();
    let mut unchecked = o;
    unchecked.max_initial_overlap = f64::INFINITY;
    for options in [o, unchecked] {
        let restarted = Simulation::from_checkpoint(&device, &checkpoint, &options).unwrap();
        assert!(
            restarted.speed_bound() == sim.speed_bound(),
            "max_initial_overlap {}: bound {} m/s after the restart, {} m/s new",
            options.max_initial_overlap,
            restarted.speed_bound(),
            sim.speed_bound()
        );
    }
    let mut restarted = Simulation::from_checkpoint(&device, &checkpoint, &unchecked).unwrap();
    let expected = sim.run(100).unwrap_err();
    let got = restarted.run(100).unwrap_err();
    let kinds = |e: &DemError| match e {
        DemError::Unstable { quantity, .. } => guard_kinds(quantity),
        other => panic!("expected Unstable, got {other:?}"),
    };
    assert_eq!(kinds(&expected)[0].0, Guard::Speed, "{expected:?}");
    assert_eq!(got.to_string(), expected.to_string());
}

/// Same input, same device, two fresh simulations: bit-identical states after 300 steps (every
/// buffer of the checkpoint), in f32 and f64.
#[test]
fn reruns_are_bit_identical() {
    let device = Device::from_env().unwrap();
    let scene = dense_packing(4);
    for precision in [Precision::F32, Precision::F64] {
        let o = options(precision, 0.2);
        let run = || {
            let mut sim = Simulation::new(&device, &scene, &o).unwrap();
            sim.run(300).unwrap();
            sim.checkpoint().unwrap()
        };
        let (a, b) = (run(), run());
        assert!(a.scene.particles[0].position != scene.particles[0].position);
        assert!(a == b, "{precision:?}: two runs of the same input differ");
    }
}

/// Asserts the packed bed's bounds: the kinetic energy stays below 10⁻⁶ M g r throughout the
/// measured phase (M g r: lifting the whole bed by one radius), the centre of mass moves less
/// than 0.01 radii and no particle more than 0.05 radii.
fn assert_bed_at_rest(r: &BedReport, what: &str) {
    assert!(
        r.kinetic_max < 1e-6 * r.energy_scale,
        "{what}: kinetic energy {:.3e} J, bound {:.3e} J ({r:?})",
        r.kinetic_max,
        1e-6 * r.energy_scale
    );
    assert!(r.centre_drift < 0.01, "{what}: the bed creeps ({r:?})");
    assert!(
        r.max_displacement < 0.05,
        "{what}: a particle creeps ({r:?})"
    );
}

/// A packed bed of 180 spheres settles (40 000 steps), then 10 000 more steps (0.25 s) at 20 %
/// of the Rayleigh time: it stays at rest and does not creep, in f32 and f64. The settling's last
/// rearrangement comes near step 30 000, at a step that rounding decides: with the solver's fma
/// contraction the f64 bed still moved at 30 000 (1.1·10⁻⁶ J, at rest 1000 steps later), so the
/// measured phase starts 10 000 steps later than it did before.
#[test]
fn packed_bed_stays_at_rest_without_creep() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F32, Precision::F64] {
        let r = packed_bed(&device, &bed(6, 5), precision, 40_000, 10_000, 10);
        assert_bed_at_rest(&r, &format!("{precision:?}"));
    }
}

/// The same bed for 10⁶ steps (25 s of simulated time); prints the numbers of
/// docs/stability.md: `cargo test --test stability -- --ignored packed_bed_million --nocapture`.
/// Writes the trace to docs/data/packed_bed_1e6_<precision>.csv. Its bounds: the kinetic energy
/// stays below 10⁻³ M g r and ends below 10⁻⁶ M g r, the centre of mass moves less than 0.01
/// radii (a local rearrangement is allowed: its largest displacement is reported).
fn packed_bed_million_steps(precision: Precision) {
    let device = Device::from_env().unwrap();
    let r = packed_bed(&device, &bed(6, 5), precision, 30_000, 1_000_000, 100);
    let mut csv =
        String::from("steps,kinetic_energy_j,centre_drift_radii,max_displacement_radii\n");
    for (step, ke, drift, moved) in &r.trace {
        let _ = writeln!(csv, "{step},{ke:.4e},{drift:.4e},{moved:.4e}");
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("docs/data/packed_bed_1e6_{}.csv", precision.name()));
    dem::runtime::write_atomically(&path, csv.as_bytes()).unwrap();
    println!(
        "{precision:?}: kinetic energy start {:.3e} J, max {:.3e} J, end {:.3e} J (M g r = {:.4} J); \
         centre drift {:.2e} r, max displacement {:.3} r; {} steps in {:.0} s",
        r.kinetic_start,
        r.kinetic_max,
        r.kinetic_end,
        r.energy_scale,
        r.centre_drift,
        r.max_displacement,
        r.steps,
        r.seconds
    );
    assert!(
        r.kinetic_max < 1e-3 * r.energy_scale,
        "{precision:?}: {:.3e} J",
        r.kinetic_max
    );
    assert!(
        r.kinetic_end < 1e-6 * r.energy_scale,
        "{precision:?}: {:.3e} J",
        r.kinetic_end
    );
    assert!(
        r.centre_drift < 0.01,
        "{precision:?}: the bed creeps by {} r",
        r.centre_drift
    );
}

/// [`packed_bed_million_steps`] in f32.
#[test]
#[ignore = "10^6 steps: about 3.5 minutes on 2 CPU cores"]
fn packed_bed_million_steps_f32() {
    packed_bed_million_steps(Precision::F32);
}

/// [`packed_bed_million_steps`] in f64.
#[test]
#[ignore = "10^6 steps: about 3.5 minutes on 2 CPU cores"]
fn packed_bed_million_steps_f64() {
    packed_bed_million_steps(Precision::F64);
}

/// Far from the origin (docs/stability.md): within the precision's limit a shifted scene gives
/// the unshifted results within 1 % of the radius; past it the scene is refused with a typed
/// error naming the coordinate and the limit. Mixed precision keeps f64's limit, and 10⁶ radii
/// out its positions stay within 10⁻⁶ radii of the unshifted run's (4.2·10⁻⁸ measured on
/// PoCL: the relative motion rounded in f32 once per step), where f32 is 73 % of a radius off.
#[test]
fn far_from_origin_within_tolerance_or_refused() {
    let device = Device::from_env().unwrap();
    for (precision, accepted, refused) in [
        (Precision::F32, 4.9, 10.0),
        (Precision::F64, 1e6, 1e8),
        (Precision::Mixed, 1e6, 1e8),
    ] {
        let (dx, _) = far_from_origin(&device, precision, accepted, 800, None).unwrap();
        assert!(dx < 1e-2, "{precision:?} at {accepted} m: {dx} radii");
        if precision == Precision::Mixed {
            let (dx, _) = far_from_origin(&device, precision, 1e6 * RADIUS, 800, None).unwrap();
            assert!(dx < 1e-6, "mixed at 10⁶ radii: {dx} radii");
        }
        match far_from_origin(&device, precision, refused, 800, None) {
            Err(DemError::InvalidInput { field, limit, .. }) => {
                assert!(
                    field.starts_with("particles[") && field.contains("position"),
                    "{field}"
                );
                assert!(limit.contains("radii"), "{limit}");
            }
            other => panic!("{precision:?} at {refused} m: expected a refusal, got {other:?}"),
        }
    }
}
