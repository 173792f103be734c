//! Shared helpers of the integration tests: deterministic particle sets, the O(N²) reference,
//! and the example programs built for a test.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

use dem::runtime::{ContactLists, Precision};

/// A small deterministic generator (SplitMix64), so every run tests the same particles.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// A particle set: centres and radii.
#[derive(Debug, Clone)]
pub struct Cloud {
    pub centres: Vec<[f64; 3]>,
    pub radii: Vec<f64>,
}

impl Cloud {
    pub fn len(&self) -> usize {
        self.centres.len()
    }

    /// Bounding box of the centres, widened by the largest radius.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let r = self.radii.iter().copied().fold(0.0, f64::max);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for c in &self.centres {
            for a in 0..3 {
                lo[a] = lo[a].min(c[a] - r);
                hi[a] = hi[a].max(c[a] + r);
            }
        }
        (lo, hi)
    }
}

/// `n` spheres of radius `r` at random in the box `origin + [0, edge)^3`.
pub fn random_box(rng: &mut Rng, n: usize, r: f64, origin: [f64; 3], edge: f64) -> Cloud {
    let centres = (0..n)
        .map(|_| std::array::from_fn(|a| origin[a] + rng.range(0.0, edge)))
        .collect();
    Cloud {
        centres,
        radii: vec![r; n],
    }
}

/// Appends `other` to `cloud`.
pub fn join(mut cloud: Cloud, other: Cloud) -> Cloud {
    cloud.centres.extend(other.centres);
    cloud.radii.extend(other.radii);
    cloud
}

/// The contact test of the device (`dem_touching`), evaluated in `precision` in the same order.
pub fn touching(a: [f64; 4], b: [f64; 4], precision: Precision) -> bool {
    within(a, b, 0.0, precision)
}

/// Whether the spheres are closer than the sum of their radii plus `skin`, computed as the
/// device computes it (`dem_within`) in `precision`'s positions.
pub fn within(a: [f64; 4], b: [f64; 4], skin: f64, precision: Precision) -> bool {
    match precision.position() {
        Precision::F32 => {
            let a = a.map(|v| v as f32);
            let b = b.map(|v| v as f32);
            let (dx, dy, dz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
            let reach = a[3] + b[3] + skin as f32;
            dx * dx + dy * dy + dz * dz < reach * reach
        }
        _ => {
            let (dx, dy, dz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
            let reach = a[3] + b[3] + skin;
            dx * dx + dy * dy + dz * dz < reach * reach
        }
    }
}

/// Every pair closer than the sum of the radii plus `skin`: `(i, j)` with `i < j`, sorted.
pub fn brute_force_pairs_within(cloud: &Cloud, skin: f64, precision: Precision) -> Vec<(u32, u32)> {
    let p: Vec<[f64; 4]> = cloud
        .centres
        .iter()
        .zip(&cloud.radii)
        .map(|(c, &r)| [c[0], c[1], c[2], r])
        .collect();
    let mut pairs = Vec::new();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            if within(p[i], p[j], skin, precision) {
                pairs.push((i as u32, j as u32));
            }
        }
    }
    pairs
}

/// All contacts by testing every pair: `(i, j)` with `i < j`, sorted.
pub fn brute_force_pairs(cloud: &Cloud, precision: Precision) -> Vec<(u32, u32)> {
    brute_force_pairs_within(cloud, 0.0, precision)
}

/// Checks that every list is symmetric (j in i's list iff i in j's list) and sorted.
pub fn assert_lists_consistent(lists: &ContactLists) {
    for i in 0..lists.len() {
        let own = lists.of(i);
        assert!(
            own.windows(2).all(|w| w[0] < w[1]),
            "list of {i} not sorted: {own:?}"
        );
        for &j in own {
            assert!(
                lists.of(j as usize).contains(&(i as u32)),
                "{j} in the list of {i} but not the reverse"
            );
        }
    }
}

/// The shared part of every program's prelude, from a reference program: everything after the
/// spec-dependent head (summary, pragma, typedefs, work-group size, contact capacity) up to the
/// end of `dem_finish_contact_list`.
pub fn shared_prelude() -> String {
    use dem::codegen::{Features, HashFunction, SearchMethod, Spec, render_contact_search};
    let spec = Spec {
        method: SearchMethod::Igm {
            hash: HashFunction::Morton,
            table_size: 64,
        },
        precision: Precision::F64,
        features: Features::default(),
        work_group_size: 64,
        contact_capacity: 8,
        wall_contact_capacity: 8,
    };
    let source = render_contact_search(&spec).expect("the reference program renders");
    split_program(&source).1.to_string()
}

/// A generated program as (prelude head, shared prelude, rest). The head ends with the line
/// `#define DEM_CONTACT_CAPACITY ..`; the shared prelude with `dem_sort_list`.
pub fn split_program(source: &str) -> (&str, &str, &str) {
    let head_end = source
        .find("#define DEM_CONTACT_CAPACITY")
        .and_then(|i| source[i..].find('\n').map(|j| i + j + 1))
        .expect("the prelude defines DEM_CONTACT_CAPACITY");
    let last = source
        .find("inline void dem_sort_list(")
        .expect("the prelude ends with dem_sort_list");
    let body_end = last + source[last..].find("\n}\n").expect("its body ends") + 3;
    (
        &source[..head_end],
        &source[head_end..body_end],
        &source[body_end..],
    )
}

/// What a variant's snapshot holds when it is compared with a reference variant of its family:
/// its prelude head, then what follows its prelude as a unified diff against the reference's
/// (`reference_name` names the reference's snapshot, which holds it whole). The shared prelude is
/// checked equal to the reference's and left out, as in [`variant_snapshot`].
pub fn variant_diff(source: &str, reference: &str, reference_name: &str) -> String {
    let (head, shared, rest) = split_program(source);
    assert_eq!(
        shared,
        shared_prelude(),
        "the shared prelude differs between programs"
    );
    let (_, _, reference_rest) = split_program(reference);
    let diff = similar::TextDiff::from_lines(reference_rest, rest)
        .unified_diff()
        .context_radius(2)
        .header(reference_name, "this variant")
        .to_string();
    format!(
        "{head}// [the shared prelude: snapshot generated_opencl__prelude]\n\
         // [after the prelude: a diff against {reference_name}, which holds it whole]\n{diff}"
    )
}

/// What a variant's snapshot holds: its prelude head and everything after the prelude, with
/// the shared prelude (snapshotted once, as `generated_opencl__prelude`) checked equal to the
/// reference's and left out.
pub fn variant_snapshot(source: &str) -> String {
    let (head, shared, rest) = split_program(source);
    assert_eq!(
        shared,
        shared_prelude(),
        "the shared prelude differs between programs"
    );
    format!("{head}// [the shared prelude: snapshot generated_opencl__prelude]\n{rest}")
}

/// The small hopper fill of the run-loop tests: 216 spheres of 8 cm, IGM Morton S2, 20 % of the
/// Rayleigh time.
pub fn small_fill() -> (dem::runtime::Scene, dem::runtime::SimulationOptions) {
    use dem::runtime::{HashFunction, SearchOptions, SimulationOptions, TableSize, rayleigh_time};
    use dem::scenarios::hopper;
    let r = 0.08;
    let scene = hopper::fill_scene(r, hopper::lattice_side(r)).expect("the fill scene");
    let dt = 0.2 * rayleigh_time(&scene.materials[0], r);
    let mut options =
        SimulationOptions::new(SearchOptions::igm(HashFunction::Morton, TableSize::S2), dt);
    options.impact_speed = Some(5.0);
    (scene, options)
}

/// `side`³ frictional spheres of radius 4.5 to 5.5 mm on a 12 mm lattice jittered by ±0.2 mm,
/// moving at up to 1.5 m/s per axis in random directions, inside a box of six plane walls from 0
/// to `edge` on each axis, without gravity: contacts form and end all the time.
pub fn colliding_cloud(rng: &mut Rng, side: usize, edge: f64) -> dem::runtime::Scene {
    use dem::runtime::{Material, Particle, Scene, Wall};
    let mut particles = Vec::new();
    for k in 0..side * side * side {
        let c = [k % side, (k / side) % side, k / (side * side)];
        let jitter = |rng: &mut Rng| (rng.unit() - 0.5) * 0.4e-3;
        let position = c.map(|i| 0.007 + 0.012 * i as f64 + jitter(rng));
        let radius = 0.0045 + 0.001 * rng.unit();
        let velocity = [0; 3].map(|_| (rng.unit() - 0.5) * 3.0);
        particles.push(Particle::at(position, radius, 0).with_velocity(velocity));
    }
    let grain = Material {
        friction: 0.4,
        restitution: 0.9,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let walls = (0..3)
        .flat_map(|a| {
            let mut n = [0.0; 3];
            n[a] = 1.0;
            let mut far = [0.0; 3];
            far[a] = edge;
            [
                Wall::plane([0.0; 3], n, 0),
                Wall::plane(far, n.map(|x: f64| -x), 0),
            ]
        })
        .collect();
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles,
        walls,
        gravity: [0.0; 3],
    }
}

/// `scene` moved by `offset` (particles and walls).
pub fn shifted(scene: &dem::runtime::Scene, offset: [f64; 3]) -> dem::runtime::Scene {
    let add = |p: [f64; 3]| [p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]];
    let mut s = scene.clone();
    for p in &mut s.particles {
        p.position = add(p.position);
    }
    for w in &mut s.walls {
        match &mut w.shape {
            dem::runtime::WallShape::Plane { point, .. } => *point = add(*point),
            dem::runtime::WallShape::Polygon { vertices } => {
                for v in vertices {
                    *v = add(*v);
                }
            }
            dem::runtime::WallShape::Mesh { triangles } => {
                for t in triangles {
                    for v in t {
                        *v = add(*v);
                    }
                }
            }
        }
    }
    s
}

/// The path of example `name`, built first with this test's profile (`cargo build --example`,
/// a no-op when `cargo test` has just built it), so the binary run is never stale.
pub fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile dir>/deps/<this test>
    let profile_dir = exe.parent().unwrap().parent().unwrap();
    // `cargo test` builds into target/debug with the test profile, `cargo test --release` into
    // target/release with the release profile.
    let profile = if profile_dir.ends_with("release") {
        "release"
    } else {
        "test"
    };
    let status = Command::new(env!("CARGO"))
        .args(["build", "--quiet", "--profile", profile, "--example", name])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .unwrap();
    assert!(status.success(), "building example {name}: {status}");
    let path = profile_dir.join("examples").join(name);
    assert!(path.exists(), "{} missing", path.display());
    path
}
