//! The kernel DSL end to end: the OpenCL it emits (insta snapshots, each program built by the
//! driver), its host twins against the device (hashes exactly on a million cells, the body force
//! and the wall motion to rounding on random states), and the example scenario's physics (the
//! terminal velocity in the liquid, the time the body force sees, the gate's travel).

mod common;

#[path = "../examples/custom_kernels.rs"]
#[allow(dead_code)]
mod example;

use common::Rng;
use dem::codegen::dsl::{DeviceFunction, Real, Real3};
use dem::codegen::{
    CARTER_WEGMAN_A, CARTER_WEGMAN_B, HashFunction, Precision, render_contact_search,
    render_dsl_probe, render_solver,
};
use dem::runtime::probe::{DslColumn, evaluate_dsl};
use dem::runtime::{
    Device, Material, Particle, Scene, SearchOptions, Simulation, SimulationOptions, TableSize,
};
use example::{
    DRAG_AND_BUOYANCY_DEVICE, GATE_DEVICE, MIXED_CELL_HASH_DEVICE, drag_and_buoyancy, gate,
};

const PRECISIONS: [Precision; 2] = [Precision::F32, Precision::F64];
/// The precisions the scenario's simulations run in: mixed too (its DSL functions compute in
/// `real`, f32 there, and take the position rounded to it).
const RUN_PRECISIONS: [Precision; 3] = [Precision::F32, Precision::F64, Precision::Mixed];

fn device() -> Device {
    Device::from_env().expect("no OpenCL device")
}

/// Every hash with its spec values, and the example's kernels: the functions snapshotted.
fn functions() -> Vec<(&'static str, &'static DeviceFunction, Vec<i128>)> {
    let mut out: Vec<(&'static str, &'static DeviceFunction, Vec<i128>)> = vec![
        ("drag_and_buoyancy", DRAG_AND_BUOYANCY_DEVICE, Vec::new()),
        ("gate", GATE_DEVICE, Vec::new()),
    ];
    for hash in hashes() {
        let (f, values) = hash.device_function();
        out.push((f.rust_name, f, values));
    }
    out
}

fn hashes() -> [HashFunction; 5] {
    [
        HashFunction::Uniform {
            wrap: [7, 13, 1000],
        },
        HashFunction::Morton,
        HashFunction::UniversalCarterWegman,
        HashFunction::UniversalTeschner,
        HashFunction::Custom(MIXED_CELL_HASH_DEVICE),
    ]
}

#[test]
fn emitted_opencl_snapshots() {
    for (name, f, values) in functions() {
        // Each function's f64 probe is snapshotted whole, its f32 probe as what differs.
        let reference =
            render_dsl_probe(Precision::F64, f, &values).unwrap_or_else(|e| panic!("{name}: {e}"));
        for precision in PRECISIONS {
            let source =
                render_dsl_probe(precision, f, &values).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                source.contains(f.source),
                "{name}: the probe lacks the function"
            );
            let snapshot = match precision {
                Precision::F64 => common::variant_snapshot(&source),
                Precision::F32 | Precision::Mixed => common::variant_diff(
                    &source,
                    &reference,
                    &format!("custom_kernels__dsl_probe@{name}_f64"),
                ),
            };
            let mut settings = insta::Settings::clone_current();
            settings.set_snapshot_suffix(format!("{name}_{}", precision.name()));
            settings.set_omit_expression(true);
            settings.bind(|| insta::assert_snapshot!("dsl_probe", snapshot));
        }
    }
    // Spec parameters are rendered as literals around the function and nowhere else.
    let (f, values) = HashFunction::UniversalCarterWegman.device_function();
    let source = f.render(&values).unwrap();
    assert!(source.contains(&format!(
        "#define DSL_UNIVERSAL_CARTER_WEGMAN_A 0x{CARTER_WEGMAN_A:016X}UL\n"
    )));
    assert!(source.contains(&format!(
        "#define DSL_UNIVERSAL_CARTER_WEGMAN_B 0x{CARTER_WEGMAN_B:016X}UL\n"
    )));
    assert!(source.ends_with("#undef DSL_UNIVERSAL_CARTER_WEGMAN_B\n"));
}

/// Random cells, each axis at a random scale (any i64, small, near ±2^21, ±2^31, ±2^62).
fn random_cells(n: usize) -> [Vec<i64>; 3] {
    let mut rng = Rng::new(0xD51_CE11);
    let mut axes = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..n {
        for axis in &mut axes {
            let pick = rng.next_u64();
            let r = rng.next_u64();
            let sign = if pick & 1 == 0 { 1 } else { -1 };
            axis.push(match (pick >> 1) % 5 {
                0 => r as i64,
                1 => (r % 6001) as i64 - 3000,
                2 => sign * (1 << 21) + (r % 129) as i64 - 64,
                3 => sign * (1 << 31) + (r % 129) as i64 - 64,
                _ => sign * (1 << 62) + (r % 129) as i64 - 64,
            });
        }
    }
    axes
}

#[test]
fn hash_host_twins_equal_the_device_on_a_million_cells() {
    let device = device();
    let cells = random_cells(1 << 20);
    for hash in hashes() {
        let (f, values) = hash.device_function();
        for precision in PRECISIONS {
            let got = evaluate_dsl(
                &device,
                precision,
                f,
                &values,
                &cells.clone().map(DslColumn::I64),
            )
            .unwrap_or_else(|e| panic!("{hash:?}: {e}"));
            let DslColumn::U64(got) = got else {
                panic!("{hash:?}: not u64 codes")
            };
            let mut differ = 0;
            for (k, &code) in got.iter().enumerate() {
                let cell = [cells[0][k], cells[1][k], cells[2][k]];
                if code != hash.code(cell) {
                    differ += 1;
                    assert!(
                        differ > 4,
                        "{hash:?} {precision:?}: cell {cell:?}: device {code:#x}, host {:#x}",
                        hash.code(cell)
                    );
                }
            }
            assert_eq!(differ, 0, "{hash:?}: {differ} cells differ");
        }
    }
}

/// `v` rounded to the device's precision (the host twin then sees what the device sees).
fn rounded(v: f64, p: Precision) -> f64 {
    match p.real() {
        Precision::F32 => f64::from(v as f32),
        _ => v,
    }
}

fn epsilon(p: Precision) -> f64 {
    match p.real() {
        Precision::F32 => f64::from(f32::EPSILON),
        _ => f64::EPSILON,
    }
}

#[test]
fn body_force_and_wall_motion_equal_their_host_twins_to_rounding() {
    let device = device();
    let n = 100_000;
    let mut rng = Rng::new(0xF0_8CE5);
    for p in RUN_PRECISIONS {
        // Body force on random states: positions, velocities up to 2 m/s, radii 0.1 .. 10 mm.
        let mut columns: [Vec<[f64; 3]>; 2] = [Vec::new(), Vec::new()];
        let mut scalars: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for _ in 0..n {
            columns[0].push(std::array::from_fn(|_| rounded(rng.range(-1.0, 1.0), p)));
            columns[1].push(std::array::from_fn(|_| rounded(rng.range(-2.0, 2.0), p)));
            let radius = rounded(rng.range(1e-4, 1e-2), p);
            scalars[0].push(rounded(2500.0 * 4.19 * radius.powi(3), p));
            scalars[1].push(radius);
            scalars[2].push(rounded(rng.range(0.0, 10.0), p));
        }
        let args = [
            DslColumn::Real3(columns[0].clone()),
            DslColumn::Real3(columns[1].clone()),
            DslColumn::Real(scalars[0].clone()),
            DslColumn::Real(scalars[1].clone()),
            DslColumn::Real(scalars[2].clone()),
        ];
        let DslColumn::Real3(got) =
            evaluate_dsl(&device, p, DRAG_AND_BUOYANCY_DEVICE, &[], &args).expect("drag")
        else {
            panic!("drag: not Real3");
        };
        for k in 0..n {
            let v = Real3::from(columns[1][k]);
            let r = scalars[1][k];
            let host = drag_and_buoyancy(
                Real3::from(columns[0][k]),
                v,
                scalars[0][k],
                r,
                scalars[2][k],
            );
            // A few roundings of each of the two terms, buoyancy and drag.
            let buoyancy = 1000.0 * 4.19 * r.powi(3) * 9.81;
            let drag = 6.0 * std::f64::consts::PI * 0.2 * r * v.length();
            let tol = 16.0 * epsilon(p) * (buoyancy + drag);
            let dev = Real3::from(got[k]);
            assert!(
                (dev - host).abs().max_element() <= tol,
                "{p:?} drag at {k}: device {dev}, host {host}, tolerance {tol:e}"
            );
        }
        // Wall motion on random bodies and times around the gate's opening and closing.
        let bodies: Vec<u32> = (0..n).map(|_| (rng.next_u64() % 8) as u32).collect();
        let times: Vec<f64> = (0..n).map(|_| rounded(rng.range(0.0, 0.5), p)).collect();
        let DslColumn::Real3(got) = evaluate_dsl(
            &device,
            p,
            GATE_DEVICE,
            &[],
            &[
                DslColumn::U32(bodies.clone()),
                DslColumn::Real(times.clone()),
            ],
        )
        .expect("gate") else {
            panic!("gate: not Real3");
        };
        let mut moving = 0;
        for k in 0..n {
            let host = gate(bodies[k], times[k]);
            // The branch edges 0.15 s and 0.35 s are literals rounded to the precision on the
            // device; away from them the piecewise constant velocity is exact.
            let near_edge = [0.15, 0.35]
                .iter()
                .any(|&e: &f64| (times[k] - e).abs() <= 2.0 * epsilon(p));
            if !near_edge {
                assert_eq!(
                    Real3::from(got[k]),
                    host,
                    "{p:?} gate(body {}, t {})",
                    bodies[k],
                    times[k]
                );
            }
            moving += usize::from(host.x > 0.0);
        }
        // About one in eight bodies is the gate, open 40 % of the time.
        assert!(moving > n / 40, "{p:?}: only {moving} moving samples");
    }
}

/// Drag test: separated grains in the liquid, no walls: they reach the Stokes terminal velocity.
#[test]
fn grains_reach_the_stokes_terminal_velocity() {
    let device = device();
    let soft = Material {
        restitution: 0.5,
        ..Material::elastic(1e5, 0.3, 2500.0)
    };
    let r = example::RADIUS;
    let particles: Vec<Particle> = (0..8)
        .map(|k| Particle::at([0.1 * k as f64, 0.0, 1.0], r, 0))
        .collect();
    let scene = Scene {
        materials: vec![soft],
        particles,
        gravity: [0.0, 0.0, -9.81],
        ..Scene::default()
    };
    let pi = std::f64::consts::PI;
    let volume = 4.0 / 3.0 * pi * r.powi(3);
    let mass = soft.density * volume;
    let c = 6.0 * pi * example::VISCOSITY * r;
    let tau = mass / c;
    let terminal = -(mass - example::LIQUID_DENSITY * volume) * 9.81 / c;
    let dt = 5e-4;
    let steps = (20.0 * tau / dt).ceil() as u64;
    for p in RUN_PRECISIONS {
        let options = SimulationOptions {
            body_force: Some(DRAG_AND_BUOYANCY_DEVICE),
            ..SimulationOptions::new(
                SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(p),
                dt,
            )
        };
        let mut sim = Simulation::new(&device, &scene, &options).expect("simulation");
        sim.run(steps).expect("run");
        // The approach is exponential (e^-20 left); at the end each step's velocity change falls
        // below the rounding of v once c·|v − v_t|·dt/m < ulp(v)/2, so v may stop short by up to
        // ε·|v_t|·τ/dt.
        let tol = (-20.0f64).exp() * terminal.abs() + epsilon(p) * terminal.abs() * tau / dt;
        for (k, v) in sim.state().expect("state").velocities.iter().enumerate() {
            assert!(
                (v[2] - terminal).abs() <= tol,
                "{p:?} grain {k}: v_z = {} m/s, terminal {terminal} m/s (tolerance {tol:e})",
                v[2]
            );
            assert_eq!([v[0], v[1]], [0.0, 0.0], "{p:?} grain {k}: sideways drift");
        }
    }
}

/// A sideways push for 10.25 ms (between two steps of 0.5 ms): only a body force that sees the
/// simulated time stops pushing.
#[dem::body_force]
fn push(_x: Real3, _v: Real3, _m: Real, _r: Real, time: Real) -> Real3 {
    if time < 0.01025 {
        Real3::new(1e-3, 0.0, 0.0)
    } else {
        Real3::ZERO
    }
}

#[test]
fn the_body_force_sees_the_simulated_time() {
    let device = device();
    let material = Material::elastic(1e5, 0.3, 2500.0);
    let scene = Scene {
        materials: vec![material],
        particles: vec![Particle::at([0.0; 3], 0.004, 0)],
        ..Scene::default()
    };
    let mass = scene.particles[0].mass(material.density);
    let dt = 5e-4;
    let steps = 60;
    let options = SimulationOptions {
        body_force: Some(PUSH_DEVICE),
        ..SimulationOptions::new(SearchOptions::igm(HashFunction::Morton, TableSize::S2), dt)
    };
    let mut sim = Simulation::new(&device, &scene, &options).expect("simulation");
    sim.run(steps).expect("run");
    // Velocity Verlet with the force at t_k = k dt: v = Σ dt/2 (F(t_k) + F(t_k+1)) / m.
    let force = |k: u64| push(Real3::ZERO, Real3::ZERO, mass, 0.004, k as f64 * dt).x;
    let expected: f64 = (0..steps)
        .map(|k| 0.5 * dt * (force(k) + force(k + 1)) / mass)
        .sum();
    let v = sim.state().expect("state").velocities[0][0];
    assert!(
        (v - expected).abs() <= 1e-12 * expected,
        "v_x = {v}, expected {expected}"
    );
    // 20.5 steps of push: a clock stuck at 0 would give 60.
    assert!((expected - 20.5 * dt * 1e-3 / mass).abs() <= 1e-12 * expected);
}

#[test]
fn the_gate_moves_as_prescribed_and_the_grains_fall_through() {
    let device = device();
    let scene = example::scene(5);
    let n = scene.particles.len();
    let dt = example::DT;
    for p in RUN_PRECISIONS {
        let mut options = example::options(dt);
        options.search = options.search.with_precision(p);
        let mut sim = Simulation::new(&device, &scene, &options).expect("simulation");
        // The programs of this simulation: snapshot them; they are built and running.
        // The f64 programs are snapshotted whole, the f32 ones as what differs from them.
        let f64_spec = dem::codegen::Spec {
            precision: Precision::F64,
            ..*sim.spec()
        };
        for (what, source, reference) in [
            (
                "solver",
                render_solver(sim.spec()).expect("solver source"),
                render_solver(&f64_spec).expect("solver source"),
            ),
            (
                "contact_search",
                render_contact_search(sim.spec()).expect("search source"),
                render_contact_search(&f64_spec).expect("search source"),
            ),
        ] {
            let snapshot = match p {
                Precision::F64 => common::variant_snapshot(&source),
                Precision::F32 | Precision::Mixed => common::variant_diff(
                    &source,
                    &reference,
                    &format!("custom_kernels__{what}@custom_f64"),
                ),
            };
            let mut settings = insta::Settings::clone_current();
            settings.set_snapshot_suffix(format!("custom_{}", p.name()));
            settings.set_omit_expression(true);
            settings.bind(|| insta::assert_snapshot!(what, snapshot));
        }
        let gate_index = example::GATE as usize;
        let host_offset = |steps: u64| -> f64 {
            (0..steps)
                .map(|k| dt * gate(example::GATE, (k as f64 + 0.5) * dt).x)
                .sum()
        };
        let below = |sim: &Simulation| {
            let s = sim.state().expect("state");
            s.positions.iter().filter(|p| p[2] < 0.0).count()
        };
        // Settled on the closed floor.
        let closed = (0.14 / dt).round() as u64;
        sim.run(closed).expect("settling");
        let offsets = sim.wall_offsets().expect("offsets");
        assert!(
            offsets.iter().flatten().all(|&o| o == 0.0),
            "{p:?}: {offsets:?}"
        );
        assert_eq!(below(&sim), 0, "{p:?}: grains below the closed floor");
        // The gate opens: 0.05 m by 0.35 s, then stays.
        let open = (0.4 / dt).round() as u64;
        sim.run(open - closed).expect("opening");
        let offsets = sim.wall_offsets().expect("offsets");
        let expected = host_offset(open);
        // The device sums dt·v once per moving step, rounding each sum.
        let moving_steps = example::GATE_TRAVEL / example::GATE_SPEED / dt;
        let tol = 2.0 * moving_steps * epsilon(p) * example::GATE_TRAVEL;
        assert!(
            (offsets[gate_index][0] - expected).abs() <= tol,
            "{p:?}: gate at {}, prescribed {expected}",
            offsets[gate_index][0]
        );
        assert!((expected - example::GATE_TRAVEL).abs() <= 0.5 * example::GATE_SPEED * dt);
        for (k, o) in offsets.iter().enumerate() {
            if k != gate_index {
                assert_eq!(*o, [0.0; 3], "{p:?}: wall {k} moved");
            }
        }
        let fallen = below(&sim);
        assert!(
            fallen >= n / 4,
            "{p:?}: only {fallen} of {n} grains fell through the open gate"
        );
        // With a wall motion, velocities are not set by hand.
        assert!(sim.set_wall_velocity(0, [0.0, 0.0, 1.0]).is_err());
    }
}

/// A restart from a checkpoint taken while the gate moves continues bit for bit: the wall
/// velocities and the time the DSL functions see are restored with the state (the functions
/// themselves come from the options).
#[test]
fn a_restart_with_dsl_functions_continues_bit_for_bit() {
    let device = device();
    let scene = example::scene(4);
    let options = example::options(example::DT);
    let mut sim = Simulation::new(&device, &scene, &options).expect("simulation");
    sim.run((0.2 / example::DT).round() as u64)
        .expect("to the moving gate");
    let checkpoint = sim.checkpoint().expect("checkpoint");
    let more = 300;
    sim.run(more).expect("uninterrupted");
    let mut restarted =
        Simulation::from_checkpoint(&device, &checkpoint, &options).expect("restart");
    assert_eq!(
        restarted.spec(),
        sim.spec(),
        "the restart lost a DSL function"
    );
    restarted.run(more).expect("restarted");
    assert_eq!(restarted.time(), sim.time());
    assert_eq!(restarted.state().unwrap(), sim.state().unwrap());
    assert_eq!(
        restarted.wall_offsets().unwrap(),
        sim.wall_offsets().unwrap()
    );
    assert!(sim.wall_offsets().unwrap()[example::GATE as usize][0] > 0.0);
}

/// Most of the DSL in one function of reals: loops with `continue`/`break`, an `if` chain as a
/// value, compound assignment, saturating casts, math and vector methods.
#[dem::kernel]
fn real_constructs(a: Real, b: Real, n: u32) -> Real {
    let mut acc: Real = 0.0;
    for i in 0..n {
        if i % 3 == 0 {
            continue;
        }
        if i > 40 {
            break;
        }
        acc += (i as Real).sqrt() * a.sin() - b.abs().min(2.0);
    }
    let saturated = (a * 1e30) as i32;
    let t = if acc > 0.0 {
        acc.ln()
    } else if acc < -1.0 {
        let c = -acc;
        c.cbrt()
    } else {
        acc.mul_add(b, 0.5)
    };
    let v = Real3::new(a, b, t);
    let w = v.cross(Real3::new(1.0, 2.0, 3.0)).normalize();
    let mut s = v * 2.0 - w / 4.0;
    s.y -= a.powi(3);
    t + w.dot(v)
        + saturated as Real * 1e-9
        + s.length_squared().sqrt()
        + b.clamp(-1.0, 1.0)
        + a.atan2(b)
        + (a.floor() % 3.0)
        + s.x.max(s.z).exp().recip()
}

/// Integer constructs: wrapping arithmetic, shifts, bit operations, signed division and
/// remainder, comparisons, an inclusive range, min/max/abs and bit counts.
#[dem::kernel]
fn integer_constructs(x: i64, y: i64, n: u32) -> u64 {
    let mut h: u64 = 0;
    for i in 0..=n % 17 {
        h = h.wrapping_mul(31).wrapping_add(i as u64);
    }
    let m = x.wrapping_mul(y).wrapping_add(-7);
    let shifted = (x >> 3) ^ (y << 2) ^ !m;
    let q = if y != 0 && x > -1000000000000 {
        x / y + x % y
    } else {
        0
    };
    let small = x.min(y).max(-5).unsigned_abs() as u32;
    let bits = (m as u64).count_ones() + (h | 1).leading_zeros();
    let mut u = n;
    u <<= 3;
    u ^= 0xFFu32;
    u %= 1000;
    let small = small as u64;
    h ^ (shifted as u64) ^ (q as u64) ^ small ^ (((bits + u) as u64) << 7)
}

#[test]
fn translated_constructs_behave_as_their_host_twins() {
    let device = device();
    let n = 50_000;
    let mut rng = Rng::new(0x5E_4A17);
    let a: Vec<f64> = (0..n).map(|_| rng.range(-3.0, 3.0)).collect();
    let b: Vec<f64> = (0..n).map(|_| rng.range(-3.0, 3.0)).collect();
    let counts: Vec<u32> = (0..n).map(|_| (rng.next_u64() % 60) as u32).collect();
    let args = [
        DslColumn::Real(a.clone()),
        DslColumn::Real(b.clone()),
        DslColumn::U32(counts.clone()),
    ];
    let DslColumn::Real(got) =
        evaluate_dsl(&device, Precision::F64, REAL_CONSTRUCTS_DEVICE, &[], &args).expect("reals")
    else {
        panic!("not Real");
    };
    for k in 0..n {
        let host = real_constructs(a[k], b[k], counts[k]);
        // OpenCL's double math functions are within a few ulp, not correctly rounded.
        assert!(
            (got[k] - host).abs() <= 1e-12 * (1.0 + host.abs()),
            "real_constructs({}, {}, {}): device {}, host {host}",
            a[k],
            b[k],
            counts[k],
            got[k]
        );
    }
    let x: Vec<i64> = (0..n).map(|_| rng.next_u64() as i64).collect();
    let y: Vec<i64> = (0..n)
        .map(|k| match k % 3 {
            0 => rng.next_u64() as i64,
            1 => (rng.next_u64() % 2001) as i64 - 1000,
            _ => 0,
        })
        .collect();
    let args = [
        DslColumn::I64(x.clone()),
        DslColumn::I64(y.clone()),
        DslColumn::U32(counts.clone()),
    ];
    for p in PRECISIONS {
        let DslColumn::U64(got) =
            evaluate_dsl(&device, p, INTEGER_CONSTRUCTS_DEVICE, &[], &args).expect("integers")
        else {
            panic!("not u64");
        };
        for k in 0..n {
            assert_eq!(
                got[k],
                integer_constructs(x[k], y[k], counts[k]),
                "integer_constructs({}, {}, {})",
                x[k],
                y[k],
                counts[k]
            );
        }
    }
}
