//! Rendering a [`Spec`] to OpenCL C through the askama templates in `templates/`.

use askama::Template;

use crate::Precision;
use crate::dsl::{DeviceFunction, DslType};
use crate::error::SpecError;
use crate::guards::{
    render_guard_defines, render_minimum_words_test, render_unstable_kind_defines,
};
use crate::hash::HashFunction;
use crate::kernels;
use crate::kernels::KernelDecl;
use crate::spec::{Features, SearchMethod, Spec};

/// Entries each work item sums in the prefix-sum kernels (`scan_block_sums`, `scan_blocks`); a
/// scan block is `work_group_size × SCAN_ITEMS` entries.
pub const SCAN_ITEMS: u32 = 8;

/// Local memory of the prefix sum's largest work group (`scan_blocks`), in bytes: its block of
/// `work_group_size × SCAN_ITEMS` counters, padded by one word in 32 against bank conflicts
/// (`SCAN_PADDED` in `templates/prefix_sum.cl`), and one partial sum per work item.
#[must_use]
pub fn scan_local_memory_bytes(work_group_size: u32) -> u64 {
    let block = u64::from(work_group_size) * u64::from(SCAN_ITEMS);
    let padded = block + block / 32;
    4 * (padded + u64::from(work_group_size))
}

/// What the hash template needs of a [`HashFunction`]: its DSL source (with its callees and its
/// spec parameters as literals) and the device name to call.
struct HashView {
    name: &'static str,
    source: String,
    function: &'static str,
}

impl HashView {
    fn new(hash: HashFunction) -> Result<Self, SpecError> {
        let (function, values) = hash.device_function();
        Ok(HashView {
            name: hash.name(),
            source: function.render(&values)?,
            function: function.name,
        })
    }
}

/// Kernel signatures for the templates: `{{ self.signature(kernels::NAME) }}` renders a
/// kernel's OpenCL signature from its declaration with the program's physics.
trait Signatures {
    fn features(&self) -> Features;

    fn signature(&self, decl: KernelDecl) -> String {
        decl.signature(&self.features())
    }
}

#[derive(Template)]
#[template(path = "contact_search.cl", escape = "none")]
struct ContactSearchSource {
    prelude: PreludeView,
    igm_hash: Option<HashView>,
    table_size: u32,
    table_size_is_power_of_two: bool,
    table_size_minus_one: u32,
    scan_items: u32,
    ugm_dims: [u32; 3],
    ugm_cells: u64,
    bucket_capacity: u32,
}

#[derive(Template)]
#[template(path = "hash_probe.cl", escape = "none")]
struct HashProbeSource {
    prelude: PreludeView,
    igm_hash: Option<HashView>,
    table_size: u32,
    table_size_is_power_of_two: bool,
    table_size_minus_one: u32,
}

impl Signatures for ContactSearchSource {
    fn features(&self) -> Features {
        Features::default()
    }
}

impl Signatures for HashProbeSource {
    fn features(&self) -> Features {
        Features::default()
    }
}

/// What `templates/prelude.cl` needs of a spec (every program starts with it).
struct PreludeView {
    summary: String,
    /// The `GUARD_*` defines, from [`crate::Guard`].
    guard_defines: String,
    /// The reset kernel's test for the guard words that keep a minimum.
    guard_minimum_words: String,
    /// The `REBUILD_*` word indices, from [`crate::rebuild_word`].
    rebuild_defines: String,
    real: &'static str,
    /// The positions' scalar (`pos`): `real`'s, or `double` in mixed mode.
    pos: &'static str,
    /// `pos` is `double`.
    pos_fp64: bool,
    /// Mixed mode: `pos` is `double`, `real` is `float`.
    mixed: bool,
    /// `cl_khr_fp64` enabled: f64, or DSL functions computing in `double`.
    fp64_pragma: bool,
    wg: u32,
    contact_capacity: u32,
}

impl PreludeView {
    fn new(spec: &Spec) -> Self {
        PreludeView {
            summary: format!("{spec:?}"),
            guard_defines: render_guard_defines(),
            guard_minimum_words: render_minimum_words_test(),
            rebuild_defines: crate::rebuild_word::render_rebuild_defines(),
            real: spec.precision.scalar(),
            pos: spec.precision.position().scalar(),
            pos_fp64: spec.precision.uses_double(),
            mixed: spec.precision.position() != spec.precision.real(),
            fp64_pragma: spec.needs_fp64(),
            wg: spec.work_group_size,
            contact_capacity: spec.contact_capacity,
        }
    }
}

/// Renders a template, naming it in the error.
fn render_template(source: &impl Template, template: &'static str) -> Result<String, SpecError> {
    source.render().map_err(|e| SpecError::Render {
        template,
        message: e.to_string(),
    })
}

#[derive(Template)]
#[template(path = "solver_program.cl", escape = "none")]
struct SolverSource {
    prelude: PreludeView,
    features: Features,
    /// The `UNSTABLE_*` kind-bit defines, from [`crate::UnstableKind`].
    unstable_kinds: String,
    friction: bool,
    rotation: bool,
    rolling: bool,
    walls: bool,
    meshes: bool,
    wall_capacity: u32,
    /// DSL source of the body force and the wall motion (and their callees), once each.
    dsl_source: String,
    /// Device name of the body force.
    body_force: Option<&'static str>,
    /// Device name of the wall motion.
    wall_motion: Option<&'static str>,
}

impl Signatures for SolverSource {
    fn features(&self) -> Features {
        self.features
    }
}

impl SolverSource {
    /// The forces kernels, each with whether it runs over a set's particles: one template
    /// body renders both.
    fn forces_kernels(&self) -> [(KernelDecl, bool); 2] {
        [
            (kernels::DEM_FORCES, false),
            (kernels::DEM_FORCES_OF_SET, true),
        ]
    }

    /// The wall forces kernels, for all particles and for a set (the second `true`).
    fn wall_forces_kernels(&self) -> [(KernelDecl, bool); 2] {
        [
            (kernels::DEM_WALL_FORCES, false),
            (kernels::DEM_WALL_FORCES_OF_SET, true),
        ]
    }
}

/// The source of `roots` (functions without spec parameters) and all their callees, each once,
/// callees first.
fn render_functions(roots: &[&'static DeviceFunction]) -> Result<String, SpecError> {
    let mut order: Vec<&'static DeviceFunction> = Vec::new();
    for root in roots {
        for f in root.with_dependencies()? {
            if let Some(seen) = order.iter().find(|g| g.name == f.name) {
                if seen != &f {
                    return Err(SpecError::Dsl {
                        function: f.rust_name,
                        problem: format!(
                            "two different functions are both named {} on the device",
                            f.name
                        ),
                    });
                }
            } else {
                order.push(f);
            }
        }
    }
    let mut out = String::new();
    for f in order {
        out.push_str(f.source);
        out.push('\n');
    }
    Ok(out)
}

/// Renders the solver program of `spec`: contact forces, wall contacts and integration, with only
/// the physics in `spec.features` (no tangential history without friction, no angular update
/// without rotation, no wall kernels without walls). The contact-search method does not change it.
///
/// # Errors
/// The spec's validation error, or [`SpecError::Render`] on a template failure.
pub fn render_solver(spec: &Spec) -> Result<String, SpecError> {
    spec.validate()?;
    let f = spec.features;
    let roots: Vec<&'static DeviceFunction> = [f.body_force, f.wall_motion]
        .into_iter()
        .flatten()
        .collect();
    let source = SolverSource {
        dsl_source: render_functions(&roots)?,
        body_force: f.body_force.map(|b| b.name),
        wall_motion: f.wall_motion.map(|w| w.name),
        // The solver does not read the search method: its summary leaves it out.
        prelude: PreludeView {
            summary: format!("{:?}", spec.solver()),
            fp64_pragma: spec.solver().needs_fp64(),
            ..PreludeView::new(spec)
        },
        features: f,
        unstable_kinds: render_unstable_kind_defines(),
        friction: f.friction,
        rotation: f.rotation,
        rolling: f.rolling_resistance,
        walls: f.walls,
        meshes: f.meshes,
        wall_capacity: spec.wall_contact_capacity,
    };
    render_template(&source, "solver_program.cl")
}

/// Renders the complete contact-search program of `spec`: prelude, hash function, prefix sum
/// and the IGM kernels, or the UGM kernels. The output depends on nothing but the spec; a mixed
/// spec gets f64's program (the search reads only positions).
///
/// # Errors
/// The spec's validation error, or [`SpecError::Render`] on a template failure.
pub fn render_contact_search(spec: &Spec) -> Result<String, SpecError> {
    spec.validate()?;
    // The search computes on positions only: in mixed mode it is f64's program.
    let spec = &Spec {
        precision: spec.precision.position(),
        ..*spec
    };
    let (igm_hash, table_size, ugm_dims, bucket_capacity) = match spec.method {
        SearchMethod::Igm { hash, table_size } => {
            (Some(HashView::new(hash)?), table_size, [0; 3], 0)
        }
        SearchMethod::Ugm {
            dims,
            bucket_capacity,
        } => (None, 0, dims, bucket_capacity),
    };
    let source = ContactSearchSource {
        prelude: PreludeView::new(spec),
        igm_hash,
        table_size,
        table_size_is_power_of_two: table_size.is_power_of_two(),
        table_size_minus_one: table_size.saturating_sub(1),
        scan_items: SCAN_ITEMS,
        ugm_dims,
        ugm_cells: ugm_dims.iter().map(|&d| u64::from(d)).product(),
        bucket_capacity,
    };
    render_template(&source, "contact_search.cl")
}

/// Renders a test program with one kernel, `dem_hash_probe(cells, n, buckets)`, that applies the
/// IGM hash of `spec` to `n` cells given as `3n` longs. `spec` must be an IGM spec.
///
/// # Errors
/// The spec's validation error, [`SpecError::OutOfRange`] for a UGM spec, or a render failure.
pub fn render_hash_probe(spec: &Spec) -> Result<String, SpecError> {
    spec.validate()?;
    let SearchMethod::Igm { hash, table_size } = spec.method else {
        return Err(SpecError::NotIgm);
    };
    let source = HashProbeSource {
        prelude: PreludeView::new(spec),
        igm_hash: Some(HashView::new(hash)?),
        table_size,
        table_size_is_power_of_two: table_size.is_power_of_two(),
        table_size_minus_one: table_size.saturating_sub(1),
    };
    render_template(&source, "hash_probe.cl")
}

#[derive(Template)]
#[template(path = "dsl_probe.cl", escape = "none")]
struct DslProbeSource {
    prelude: PreludeView,
    /// The kernel's name ([`kernels::DSL_PROBE_KERNEL`]).
    kernel: &'static str,
    function: &'static str,
    source: String,
    /// `(buffer type, load expression)` per parameter, loads of `a{k}[i]`.
    params: Vec<(&'static str, String)>,
    out_type: &'static str,
    store: String,
}

impl Signatures for DslProbeSource {
    fn features(&self) -> Features {
        Features::default()
    }
}

/// The buffer element type of a DSL value in the probe, and how one element is read into it.
fn probe_buffer(ty: DslType, k: usize) -> Result<(&'static str, String), SpecError> {
    Ok(match ty {
        DslType::Real3 => ("real4", format!("a{k}[i].xyz")),
        DslType::Vec3 => ("float4", format!("a{k}[i].xyz")),
        DslType::DVec3 => ("double4", format!("a{k}[i].xyz")),
        DslType::Unit | DslType::Bool => {
            return Err(SpecError::Dsl {
                function: kernels::DSL_PROBE_KERNEL,
                problem: format!("the probe has no buffers of {}", ty.rust_name()),
            });
        }
        scalar => (scalar.c_name(), format!("a{k}[i]")),
    })
}

/// Renders a test program with one kernel, `dem_dsl_probe(n, a0, a1, .., out)`, that evaluates
/// the DSL function `f` (with `spec_values` for its spec parameters) on `n` elements of one
/// buffer per parameter (vectors as 4-wide elements) and writes the results to `out`: the device
/// side of the host-twin difference tests.
///
/// # Errors
/// [`SpecError::Dsl`] for a function the probe cannot call (a `bool` or no result, wrong spec
/// values), or a render failure.
pub fn render_dsl_probe(
    precision: Precision,
    f: &'static DeviceFunction,
    spec_values: &[i128],
) -> Result<String, SpecError> {
    let spec = Spec {
        method: SearchMethod::Igm {
            hash: HashFunction::Morton,
            table_size: 1,
        },
        precision,
        features: crate::Features::default(),
        work_group_size: 64,
        contact_capacity: 1,
        wall_contact_capacity: 1,
    };
    let params = f
        .params
        .iter()
        .enumerate()
        .map(|(k, p)| probe_buffer(p.ty, k))
        .collect::<Result<Vec<_>, _>>()?;
    let (out_type, _) = probe_buffer(f.ret, 0)?;
    let call = format!(
        "{}({})",
        f.name,
        params
            .iter()
            .map(|(_, load)| load.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let store = match f.ret {
        DslType::Real3 => format!("(real4)({call}, (real)0)"),
        DslType::Vec3 => format!("(float4)({call}, 0.0f)"),
        DslType::DVec3 => format!("(double4)({call}, 0.0)"),
        _ => call,
    };
    let mut prelude = PreludeView::new(&spec);
    prelude.fp64_pragma |= f.uses_double();
    let source = DslProbeSource {
        kernel: kernels::DSL_PROBE_KERNEL,
        prelude,
        function: f.name,
        source: f.render(spec_values)?,
        params,
        out_type,
        store,
    };
    render_template(&source, "dsl_probe.cl")
}

#[cfg(test)]
mod tests {
    use super::*;
    // `ramped_lift` and `ramped_wall` both call the helper `ramp`.
    use crate::test_functions::{RAMPED_LIFT_DEVICE, RAMPED_WALL_DEVICE};
    use crate::{Features, Precision};

    fn spec(features: Features) -> Spec {
        Spec {
            method: SearchMethod::Igm {
                hash: HashFunction::Morton,
                table_size: 64,
            },
            precision: Precision::F32,
            features,
            work_group_size: 64,
            contact_capacity: 8,
            wall_contact_capacity: 8,
        }
    }

    #[test]
    fn solver_dsl_functions_share_their_callees() {
        let with = spec(Features {
            walls: true,
            body_force: Some(RAMPED_LIFT_DEVICE),
            wall_motion: Some(RAMPED_WALL_DEVICE),
            ..Features::default()
        });
        let source = render_solver(&with).unwrap();
        assert_eq!(
            source.matches("inline real dsl_ramp(").count(),
            1,
            "{source}"
        );
        let helper = source.find("inline real dsl_ramp(").unwrap();
        assert!(helper < source.find("inline real3 dsl_ramped_lift(").unwrap());
        assert!(helper < source.find("inline real3 dsl_ramped_wall(").unwrap());
        assert!(source.contains("f += dsl_ramped_lift(dem_to_real3(x), v_full, m, r, time);"));
        assert!(source.contains("const real3 v = dsl_ramped_wall(b, time);"));
        // Without DSL functions: no trace of them, and no time argument.
        let without = render_solver(&spec(Features {
            walls: true,
            ..Features::default()
        }))
        .unwrap();
        assert!(!without.contains("dsl_"));
        assert!(!without.contains("const real time"));
    }

    /// The runtime launches a grid-stride kernel with fewer work items than items, so its body
    /// must loop over them: every kernel declared `grid_stride`, in every program it is in,
    /// strides by the global size, and no other kernel does.
    #[test]
    fn grid_stride_kernels_loop_over_their_items() {
        use crate::kernels::{IGM_KERNELS, SOLVER_KERNELS, UGM_KERNELS};
        let all = Features {
            friction: true,
            rotation: true,
            walls: true,
            meshes: true,
            ..Features::default()
        };
        let ugm = Spec {
            method: SearchMethod::Ugm {
                dims: [4, 4, 4],
                bucket_capacity: 4,
            },
            ..spec(all)
        };
        let programs = [
            (render_solver(&spec(all)).unwrap(), SOLVER_KERNELS),
            (render_contact_search(&spec(all)).unwrap(), IGM_KERNELS),
            (render_contact_search(&ugm).unwrap(), UGM_KERNELS),
        ];
        let mut strided = 0;
        for (source, kernels) in programs {
            for k in kernels.iter().filter(|k| k.needs.holds(&all)) {
                let head = format!("void {}(", k.name);
                let start = source
                    .find(&head)
                    .unwrap_or_else(|| panic!("{} missing", k.name));
                let body = &source[start..];
                let body = &body[..body.find("\n}\n").map_or(body.len(), |e| e + 3)];
                let loops = body.contains("DEM_FOR_EACH(")
                    || body.contains("DEM_FOR_EACH_GROUP(")
                    || body.contains("get_global_size(0)");
                assert_eq!(
                    loops, k.grid_stride,
                    "{}: grid_stride {}",
                    k.name, k.grid_stride
                );
                strided += usize::from(k.grid_stride);
            }
        }
        assert!(strided >= 21, "{strided} grid-stride kernels");
    }
}
