//! Snapshot and structure tests of the generated OpenCL C of the contact search.
//!
//! Every variant below is rendered by `dem::codegen::render_contact_search` and compared with its
//! insta snapshot (`tests/snapshots/generated_opencl__contact_search@<variant>.snap`), checked
//! for structural facts (precision, table reduction, only its own hash code, no run-time branch
//! on the hash kind) and finally built and run by the real OpenCL driver.

mod common;

use std::collections::BTreeSet;

use common::{Rng, assert_lists_consistent, brute_force_pairs, random_box};
use dem::codegen::{
    CARTER_WEGMAN_A, CARTER_WEGMAN_B, Features, HashFunction, Precision, SearchMethod, Spec,
    TESCHNER_PRIMES, render_contact_search,
};
use dem::runtime::{ContactSearch, DemError, Device, Method, Positions, SearchOptions, TableSize};

/// Work-group size of every snapshotted variant.
const WG: u32 = 64;
/// Contact capacity of every snapshotted variant.
const CONTACT_CAPACITY: u32 = 16;
/// A table size that is not a power of two: the bucket is a `%` modulo.
const ODD_TABLE: u32 = 3000;
/// A power-of-two table size: the bucket is a `&` mask.
const POW2_TABLE: u32 = 4096;
/// Cells per axis of the UGM variants.
const UGM_DIMS: [u32; 3] = [10, 12, 14];
/// Slots per cell of the UGM variants.
const UGM_CAPACITY: u32 = 8;

const HASHES: [HashFunction; 4] = [
    HashFunction::Uniform { wrap: [8, 8, 8] },
    HashFunction::Morton,
    HashFunction::UniversalCarterWegman,
    HashFunction::UniversalTeschner,
];
const PRECISIONS: [Precision; 2] = [Precision::F32, Precision::F64];

fn spec(method: SearchMethod, precision: Precision) -> Spec {
    Spec {
        method,
        precision,
        features: Features::default(),
        work_group_size: WG,
        contact_capacity: CONTACT_CAPACITY,
        wall_contact_capacity: 8,
    }
}

/// Every snapshotted variant with its snapshot suffix, e.g. `igm_morton_t3000_f64`.
fn variants() -> Vec<(String, Spec)> {
    let mut out = Vec::new();
    for hash in HASHES {
        for precision in PRECISIONS {
            let method = SearchMethod::Igm {
                hash,
                table_size: ODD_TABLE,
            };
            let name = format!("igm_{}_t{ODD_TABLE}_{}", hash.name(), precision.name());
            out.push((name, spec(method, precision)));
        }
    }
    let method = SearchMethod::Igm {
        hash: HashFunction::Morton,
        table_size: POW2_TABLE,
    };
    out.push((
        format!("igm_morton_t{POW2_TABLE}_f64"),
        spec(method, Precision::F64),
    ));
    for precision in PRECISIONS {
        let method = SearchMethod::Ugm {
            dims: UGM_DIMS,
            bucket_capacity: UGM_CAPACITY,
        };
        out.push((format!("ugm_{}", precision.name()), spec(method, precision)));
    }
    out
}

fn render(spec: &Spec) -> String {
    render_contact_search(spec).unwrap_or_else(|e| panic!("rendering {spec:?} failed: {e}"))
}

#[test]
fn variant_names_are_unique() {
    let v = variants();
    let names: BTreeSet<&str> = v.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names.len(), v.len(), "duplicate snapshot names");
    let specs: BTreeSet<String> = v.iter().map(|(_, s)| format!("{s:?}")).collect();
    assert_eq!(specs.len(), v.len(), "duplicate specs");
}

/// The reference variant of each family, snapshotted whole; the others are snapshotted as what
/// differs from it (`common::variant_diff`), so a reviewer sees each variant.
const IGM_REFERENCE: &str = "igm_morton_t3000_f64";
const UGM_REFERENCE: &str = "ugm_f64";

#[test]
fn contact_search_snapshots() {
    let all = variants();
    let source_of = |wanted: &str| {
        let (_, spec) = all
            .iter()
            .find(|(n, _)| n == wanted)
            .expect("the reference variant");
        render(spec)
    };
    let (igm_reference, ugm_reference) = (source_of(IGM_REFERENCE), source_of(UGM_REFERENCE));
    for (name, spec) in &all {
        let source = render(spec);
        let (reference, reference_name) = match spec.method {
            SearchMethod::Igm { .. } => (&igm_reference, IGM_REFERENCE),
            SearchMethod::Ugm { .. } => (&ugm_reference, UGM_REFERENCE),
        };
        let snapshot = if name == reference_name {
            common::variant_snapshot(&source)
        } else {
            common::variant_diff(
                &source,
                reference,
                &format!("generated_opencl__contact_search@{reference_name}"),
            )
        };
        let mut settings = insta::Settings::clone_current();
        settings.set_snapshot_suffix(name);
        settings.set_description(format!("render_contact_search(&{spec:?})"));
        settings.set_omit_expression(true);
        settings.bind(|| insta::assert_snapshot!("contact_search", snapshot));
    }
}

/// The prelude every program shares, once (each variant's snapshot holds only its head).
#[test]
fn prelude_snapshot() {
    insta::assert_snapshot!("prelude", common::shared_prelude());
}

#[test]
fn rendering_is_deterministic() {
    let all = variants();
    let first: Vec<String> = all.iter().map(|(_, s)| render(s)).collect();
    // Render again in reverse order, from copies of the specs: nothing but the spec counts.
    for ((name, spec), expected) in all.iter().zip(&first).rev() {
        let copy = *spec;
        assert_eq!(&render(&copy), expected, "{name}: second rendering differs");
    }
    // Different specs give different sources.
    let distinct: BTreeSet<&String> = first.iter().collect();
    assert_eq!(
        distinct.len(),
        first.len(),
        "two variants rendered the same source"
    );
}

/// The source without `//` and `/* */` comments.
fn strip_comments(source: &str) -> String {
    let mut out = String::with_capacity(source.len());
    let mut rest = source;
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix("//") {
            let end = after.find('\n').unwrap_or(after.len());
            rest = &after[end..];
        } else if let Some(after) = rest.strip_prefix("/*") {
            let end = after.find("*/").map_or(after.len(), |e| e + 2);
            rest = &after[end..];
        } else {
            let c = rest.chars().next().expect("non-empty");
            out.push(c);
            rest = &rest[c.len_utf8()..];
        }
    }
    out
}

/// Identifiers and keywords of C code (numbers excluded).
fn identifiers(code: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if b.is_ascii_alphabetic() || b == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push(&code[start..i]);
        } else if b.is_ascii_digit() {
            // Skip a whole number literal with its suffix (0x1FUL, 4095UL, 8L).
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Names of the `__kernel` functions of a source, in order.
fn kernel_names(code: &str) -> Vec<String> {
    code.match_indices("__kernel")
        .map(|(at, _)| {
            let after = &code[at..];
            let open = after.find('(').expect("kernel without parameters");
            // The name is the last identifier before the first '(' that is not the attribute's.
            let head = if after.starts_with("__kernel __attribute__") {
                let close = after.find("))").expect("unterminated attribute") + 2;
                let rest = &after[close..];
                &rest[..rest.find('(').expect("kernel without parameters")]
            } else {
                &after[..open]
            };
            identifiers(head).last().expect("kernel name").to_string()
        })
        .collect()
}

/// Snippets that only the device code of one hash function contains.
fn hash_markers(hash: HashFunction) -> Vec<String> {
    match hash {
        HashFunction::Uniform { wrap } => vec![
            "long wx = x % DSL_UNIFORM_NX;".into(),
            format!("#define DSL_UNIFORM_NX {}L\n", wrap[0]),
            format!("#define DSL_UNIFORM_NZ {}L\n", wrap[2]),
        ],
        HashFunction::Morton => vec!["dsl_morton_spread(".into(), "0x1249249249249249UL".into()],
        HashFunction::UniversalCarterWegman => vec![
            "dsl_mod_mersenne61(".into(),
            "mul_hi(".into(),
            format!("0x{CARTER_WEGMAN_A:016X}UL"),
            format!("0x{CARTER_WEGMAN_B:016X}UL"),
        ],
        HashFunction::UniversalTeschner => {
            TESCHNER_PRIMES.iter().map(|p| format!("{p}UL")).collect()
        }
        HashFunction::Custom(f) => vec![f.source.into()],
    }
}

#[test]
fn generated_sources_have_the_expected_structure() {
    let igm_kernels = [
        "dem_reset_guards",
        "scan_block_sums",
        "scan_single_group",
        "scan_blocks",
        "igm_clear_counts",
        "igm_hash_particles",
        "igm_scatter",
        "igm_narrow_count",
        "igm_narrow_fill",
    ];
    let ugm_kernels = [
        "dem_reset_guards",
        "scan_block_sums",
        "scan_single_group",
        "scan_blocks",
        "ugm_clear_cells",
        "ugm_insert",
        "ugm_narrow_count",
        "ugm_narrow_fill",
    ];
    // Words of the hash kinds: no identifier of the code may contain one (a `hash_kind`
    // argument, a `DEM_HASH_MORTON` switch, ...), except the helpers of the one hash rendered.
    let kind_words = [
        "uniform",
        "morton",
        "universal",
        "teschner",
        "carter",
        "wegman",
        "hash_kind",
        "hash_function",
    ];
    // The DSL functions of the one hash rendered (dsl_morton, DSL_UNIFORM_NX, ...) name it; the
    // markers below check that no other hash's code is present.
    let is_dsl_name = |id: &str| id.starts_with("dsl_") || id.starts_with("DSL_");

    for (name, spec) in variants() {
        let source = render(&spec);
        let code = strip_comments(&source);
        let ids = identifiers(&code);

        // Complete program, no template leftovers.
        for leftover in ["{{ ", " }}", "{%", "%}", "{#", " #}"] {
            assert!(
                !code.contains(leftover),
                "{name}: template leftover {leftover:?}"
            );
        }
        for (open, close) in [('{', '}'), ('(', ')'), ('[', ']')] {
            let depth = code.chars().try_fold(0i64, |d, c| {
                let d = d + i64::from(c == open) - i64::from(c == close);
                (d >= 0).then_some(d)
            });
            assert_eq!(depth, Some(0), "{name}: unbalanced {open}{close}");
        }
        assert!(
            source.starts_with("// Generated by dem-codegen"),
            "{name}: header"
        );
        assert!(
            source.contains(&format!("// {spec:?}\n")),
            "{name}: spec summary"
        );
        assert!(
            code.contains(&format!("#define DEM_WG {WG}\n")),
            "{name}: work-group size"
        );
        assert!(
            code.contains(&format!(
                "#define DEM_CONTACT_CAPACITY {CONTACT_CAPACITY}u\n"
            )),
            "{name}: contact capacity"
        );
        assert!(
            code.contains("#pragma OPENCL FP_CONTRACT OFF"),
            "{name}: FP_CONTRACT"
        );

        // Precision.
        match spec.precision {
            Precision::F32 => {
                assert!(
                    !source.contains("double"),
                    "{name}: f32 source mentions double"
                );
                assert!(
                    !source.contains("cl_khr_fp64"),
                    "{name}: f32 source enables fp64"
                );
                assert!(
                    code.contains("typedef float real;"),
                    "{name}: real is not float"
                );
                assert!(
                    code.contains("typedef float4 real4;"),
                    "{name}: real4 is not float4"
                );
            }
            Precision::F64 => {
                assert!(
                    source.contains("#pragma OPENCL EXTENSION cl_khr_fp64 : enable\n"),
                    "{name}: f64 source does not enable cl_khr_fp64"
                );
                let pragma = source.find("cl_khr_fp64").expect("pragma");
                let first_double = source.find("double").expect("double");
                assert!(
                    pragma < first_double,
                    "{name}: double used before the pragma"
                );
                assert!(
                    code.contains("typedef double real;"),
                    "{name}: real is not double"
                );
                assert!(
                    code.contains("typedef double4 real4;"),
                    "{name}: real4 is not double4"
                );
                assert!(!ids.contains(&"float"), "{name}: f64 code uses float");
            }
            Precision::Mixed => unreachable!("{name}: a mixed search renders f64's (tested below)"),
        }

        // The kernels the runtime creates, each defined once, and nothing of the other method.
        let kernels = kernel_names(&code);
        let expected: &[&str] = match spec.method {
            SearchMethod::Igm { .. } => &igm_kernels,
            SearchMethod::Ugm { .. } => &ugm_kernels,
        };
        let mut got: Vec<&str> = kernels.iter().map(String::as_str).collect();
        got.sort_unstable();
        let mut want = expected.to_vec();
        want.sort_unstable();
        assert_eq!(got, want, "{name}: kernels");

        // Compile-time choices are literals, not run-time branches on the hash kind.
        for id in &ids {
            let lower = id.to_ascii_lowercase();
            if let Some(word) = kind_words.iter().find(|w| lower.contains(*w)) {
                assert!(
                    is_dsl_name(id),
                    "{name}: identifier `{id}` names the hash kind `{word}`"
                );
            }
        }
        assert!(!ids.contains(&"switch"), "{name}: the code has a switch");

        match spec.method {
            SearchMethod::Igm { hash, table_size } => {
                assert!(
                    code.contains(&format!("#define DEM_TABLE_SIZE {table_size}u\n")),
                    "{name}: table size"
                );
                let codes = code.matches("inline ulong dem_hash_code(").count();
                assert_eq!(codes, 1, "{name}: dem_hash_code defined {codes} times");
                assert_eq!(
                    code.matches("inline uint dem_bucket(").count(),
                    1,
                    "{name}: dem_bucket"
                );
                let mask = format!("& {}UL", table_size - 1);
                let modulo = format!("% {table_size}UL");
                if table_size.is_power_of_two() {
                    assert!(code.contains(&mask), "{name}: no mask {mask:?}");
                    assert!(!code.contains(&modulo), "{name}: modulo {modulo:?}");
                    assert!(
                        !source.contains(&format!("% {table_size}")),
                        "{name}: modulo"
                    );
                } else {
                    assert!(code.contains(&modulo), "{name}: no modulo {modulo:?}");
                    assert!(!code.contains(&mask), "{name}: mask {mask:?}");
                }
                for other in HASHES {
                    for marker in hash_markers(other) {
                        let same_kind =
                            std::mem::discriminant(&other) == std::mem::discriminant(&hash);
                        if same_kind {
                            assert!(code.contains(&marker), "{name}: lacks its {marker:?}");
                        } else {
                            assert!(!source.contains(&marker), "{name}: has foreign {marker:?}");
                        }
                    }
                }
                assert!(
                    !ids.iter()
                        .any(|id| id.starts_with("ugm_") || id.starts_with("UGM_"))
                );
            }
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => {
                for (axis, d) in ["X", "Y", "Z"].iter().zip(dims) {
                    let define = format!("#define UGM_N{axis} {d}L\n");
                    assert!(code.contains(&define), "{name}: no {define:?}");
                }
                let cells: u64 = dims.iter().map(|&d| u64::from(d)).product();
                assert!(
                    code.contains(&format!("#define UGM_CELLS {cells}UL\n")),
                    "{name}"
                );
                assert!(
                    code.contains(&format!("#define UGM_CAPACITY {bucket_capacity}u\n")),
                    "{name}: bucket capacity"
                );
                // (The prefix sum is in both: it gives each particle's first list entry.)
                for banned in ["dem_hash_code", "dem_bucket", "DEM_TABLE_SIZE"] {
                    assert!(!ids.contains(&banned), "{name}: UGM code has {banned}");
                }
                for hash in HASHES {
                    for marker in hash_markers(hash) {
                        assert!(!source.contains(&marker), "{name}: UGM has hash {marker:?}");
                    }
                }
            }
        }
    }
}

/// Options whose planned spec, for particles of radius 0.5 (cell edge 1) inside
/// `[0, 9.5] x [0, 11.5] x [0, 13.5]`, is exactly `spec`.
fn options_for(spec: &Spec) -> SearchOptions {
    let method = match spec.method {
        SearchMethod::Igm { hash, table_size } => Method::Igm {
            hash,
            table: TableSize::Explicit(table_size),
        },
        SearchMethod::Ugm {
            dims,
            bucket_capacity,
        } => Method::Ugm {
            // With cell edge c = 1: dims = floor(max / c) - floor(min / c) + 1 per axis.
            domain_min: [0.0; 3],
            domain_max: dims.map(|d| f64::from(d) - 0.5),
            bucket_capacity,
        },
    };
    SearchOptions {
        method,
        precision: spec.precision,
        contact_capacity: spec.contact_capacity,
        wall_contact_capacity: spec.wall_contact_capacity,
        work_group_size: spec.work_group_size,
        cell_size: None,
        skin: None,
    }
}

#[test]
fn every_snapshotted_variant_builds_and_runs_on_the_device() {
    let device = Device::from_env().expect("no OpenCL device");
    eprintln!("device: {}", device.info());
    // 300 spheres of radius 0.5 with centres inside the UGM domain [0, 9.5] x [0, 11.5] x [0, 13.5].
    let mut rng = Rng::new(0x0C1_5EED);
    let mut cloud = random_box(&mut rng, 300, 0.5, [0.0; 3], 1.0);
    for c in &mut cloud.centres {
        for (v, d) in c.iter_mut().zip(UGM_DIMS) {
            *v *= f64::from(d) - 0.5;
        }
    }
    let mut built = 0;
    for (name, spec) in variants() {
        if spec.precision == Precision::F64 && !device.info().fp64 {
            let err = device
                .check_spec(&spec)
                .expect_err("f64 accepted without cl_khr_fp64");
            assert!(
                matches!(err, DemError::Fp64Unsupported { .. }),
                "{name}: {err}"
            );
            eprintln!("{name}: skipped, the device has no cl_khr_fp64");
            continue;
        }
        let options = options_for(&spec);
        let positions = Positions::upload(&device, spec.precision, &cloud.centres, &cloud.radii)
            .unwrap_or_else(|e| panic!("{name}: upload failed: {e}"));
        let mut cs = ContactSearch::new(&device, &options, &positions)
            .unwrap_or_else(|e| panic!("{name}: building {spec:?} failed: {e}"));
        assert_eq!(
            cs.spec(),
            &spec,
            "{name}: the built program is not the snapshotted one"
        );
        assert_eq!(cs.cell_size(), 1.0, "{name}: cell size");
        cs.run(&positions)
            .unwrap_or_else(|e| panic!("{name}: run failed: {e}"));
        cs.check()
            .unwrap_or_else(|e| panic!("{name}: guard raised: {e}"));
        let lists = cs
            .contacts()
            .unwrap_or_else(|e| panic!("{name}: read failed: {e}"));
        assert_lists_consistent(&lists);
        assert_eq!(
            lists.pairs(),
            brute_force_pairs(&cloud, spec.precision),
            "{name}: contacts differ from the brute-force reference"
        );
        built += 1;
    }
    assert_eq!(device.cached_programs(), built, "one program per variant");
    assert!(
        built >= variants().len() / 2,
        "fewer than half the variants ran"
    );
}

/// A mixed-precision spec's contact search is the f64 program (the search reads only positions,
/// which are f64 in mixed mode): the same source, its summary line included (it is rendered
/// from the spec with f64 positions).
#[test]
fn mixed_search_program_is_f64s() {
    for (name, f64_spec) in variants()
        .into_iter()
        .filter(|(_, s)| s.precision == Precision::F64)
    {
        let mixed = Spec {
            precision: Precision::Mixed,
            ..f64_spec
        };
        let a = render_contact_search(&f64_spec).unwrap();
        let b = render_contact_search(&mixed).unwrap();
        assert_eq!(a, b, "{name}");
    }
}
