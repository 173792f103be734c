//! The host ↔ device contract of every pipeline kernel, declared once.
//!
//! A [`KernelDecl`] names a kernel and lists its parameters in order: name, type, whether it is
//! a buffer (read-only or written) or a scalar, and the physics feature that enables it. The
//! templates render each kernel's OpenCL signature from its declaration
//! ([`KernelDecl::signature`]), and the runtime builds each launch's argument list from the same
//! declaration (by parameter name, checked against the declared kind), so a parameter added in
//! one place cannot be missing in the other.
//!
//! Longer than 600 lines: a table of declarations, one per kernel, kept whole so that the
//! contract is read in one place.

use crate::Precision;
use crate::spec::Features;

/// A physics feature that enables a parameter or a whole kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Feature {
    /// [`Features::friction`]: tangential history.
    Friction,
    /// [`Features::rotation`]: angular velocities and torques.
    Rotation,
    /// [`Features::walls`]: wall elements and wall contacts.
    Walls,
    /// [`Features::meshes`]: the spatial grids of the mesh walls.
    Meshes,
    /// [`Features::body_force`]: a DSL body force (it needs the time).
    BodyForce,
    /// [`Features::wall_motion`]: a DSL wall motion (it needs the time, and writes velocities).
    WallMotion,
}

impl Feature {
    /// Whether `features` has this feature.
    pub fn holds(self, features: &Features) -> bool {
        match self {
            Feature::Friction => features.friction,
            Feature::Rotation => features.rotation,
            Feature::Walls => features.walls,
            Feature::Meshes => features.meshes,
            Feature::BodyForce => features.body_force.is_some(),
            Feature::WallMotion => features.wall_motion.is_some(),
        }
    }
}

/// When a parameter or a kernel is present.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Needs {
    /// In every program.
    Always,
    /// With the feature.
    Has(Feature),
    /// With both features.
    Both(Feature, Feature),
    /// Without the feature.
    Lacks(Feature),
}

impl Needs {
    /// Whether the parameter or kernel is present with `features`.
    pub fn holds(self, features: &Features) -> bool {
        match self {
            Needs::Always => true,
            Needs::Has(f) => f.holds(features),
            Needs::Both(a, b) => a.holds(features) && b.holds(features),
            Needs::Lacks(f) => !f.holds(features),
        }
    }
}

/// An OpenCL C type of a parameter, or of a buffer's elements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CType {
    /// `real`: `float` or `double` per the spec's precision.
    Real,
    /// `real4`.
    Real4,
    /// `pos`: a position's scalar (a length compared with positions), `real` except in mixed
    /// mode, where it is `double`.
    Pos,
    /// `pos4`: a position (xyz) and a length (w).
    Pos4,
    /// Three packed `pos` per element, taken as `pos*` and read with `vload3`.
    Pos3Packed,
    /// Three packed reals per element (a `real3` without the padding lane), taken as `real*`
    /// and read with `vload3`.
    Real3Packed,
    /// `uint`.
    Uint,
    /// `uint4`.
    Uint4,
    /// `int`.
    Int,
    /// `long`.
    Long,
    /// `ulong`.
    Ulong,
}

impl CType {
    /// The name in OpenCL C (the prelude's typedefs for the reals).
    pub fn c_name(self) -> &'static str {
        match self {
            CType::Real | CType::Real3Packed => "real",
            CType::Real4 => "real4",
            CType::Pos | CType::Pos3Packed => "pos",
            CType::Pos4 => "pos4",
            CType::Uint => "uint",
            CType::Uint4 => "uint4",
            CType::Int => "int",
            CType::Long => "long",
            CType::Ulong => "ulong",
        }
    }

    /// Bytes of one value in `precision`.
    pub fn bytes(self, precision: Precision) -> u64 {
        match self {
            CType::Real => precision.bytes(),
            CType::Real4 => 4 * precision.bytes(),
            CType::Real3Packed => 3 * precision.bytes(),
            CType::Pos => precision.position().bytes(),
            CType::Pos4 => 4 * precision.position().bytes(),
            CType::Pos3Packed => 3 * precision.position().bytes(),
            CType::Uint | CType::Int => 4,
            CType::Uint4 => 16,
            CType::Long | CType::Ulong => 8,
        }
    }
}

/// How a kernel takes a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamKind {
    /// By value: `const T name`.
    Scalar(CType),
    /// A buffer the kernel only reads: `__global const T* name`.
    Reads(CType),
    /// A buffer the kernel writes (and may read): `__global T* name`.
    Writes(CType),
}

impl ParamKind {
    /// The type of the value, or of the buffer's elements.
    pub fn c_type(self) -> CType {
        match self {
            ParamKind::Scalar(t) | ParamKind::Reads(t) | ParamKind::Writes(t) => t,
        }
    }
}

/// One kernel parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Param {
    /// Its name in OpenCL C, and the key the runtime supplies its value by.
    pub name: &'static str,
    /// Scalar or buffer, and its type.
    pub kind: ParamKind,
    /// When it is present.
    pub needs: Needs,
}

/// One kernel: its name, work-group attribute and parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct KernelDecl {
    /// The kernel's name (in OpenCL C, in profiles and in errors).
    pub name: &'static str,
    /// Declared with `reqd_work_group_size(DEM_WG, 1, 1)`: launched in work groups of the spec's
    /// size.
    pub fixed_work_group: bool,
    /// Each work item loops over the items `g, g + G, ..` (G the global size: `DEM_FOR_EACH`
    /// in the prelude; the prefix sum's block kernels loop over blocks by work group,
    /// `DEM_FOR_EACH_GROUP`), so the runtime may launch fewer work items than items: a kernel
    /// of a rebuild, which returns at once between rebuilds, where every work item launched
    /// costs.
    pub grid_stride: bool,
    /// When the kernel is in its program.
    pub needs: Needs,
    /// Every parameter, in order.
    pub params: &'static [Param],
}

impl KernelDecl {
    /// The parameters present with `features`, in order.
    pub fn params_for<'a>(&'a self, features: &'a Features) -> impl Iterator<Item = &'a Param> {
        self.params.iter().filter(|p| p.needs.holds(features))
    }

    /// The kernel's OpenCL signature with `features`, up to the opening brace of its body:
    /// `__kernel [attribute]\nvoid name(param,\n          param, ..)` with one parameter per line.
    pub fn signature(&self, features: &Features) -> String {
        let mut out = String::from("__kernel ");
        if self.fixed_work_group {
            out.push_str("__attribute__((reqd_work_group_size(DEM_WG, 1, 1)))\n");
        }
        let head = format!("void {}(", self.name);
        // Continuation lines line up under the first parameter, on whichever line it starts.
        let line_start = out.rfind('\n').map_or(0, |i| i + 1);
        let indent = " ".repeat(out.len() - line_start + head.len());
        out.push_str(&head);
        for (k, p) in self.params_for(features).enumerate() {
            if k > 0 {
                out.push_str(",\n");
                out.push_str(&indent);
            }
            let ty = p.kind.c_type().c_name();
            match p.kind {
                ParamKind::Scalar(_) => out.push_str(&format!("const {ty} {}", p.name)),
                ParamKind::Reads(_) => out.push_str(&format!("__global const {ty}* {}", p.name)),
                ParamKind::Writes(_) => out.push_str(&format!("__global {ty}* {}", p.name)),
            }
        }
        out.push(')');
        out
    }
}

const fn param(name: &'static str, kind: ParamKind) -> Param {
    Param {
        name,
        kind,
        needs: Needs::Always,
    }
}

const fn param_if(name: &'static str, kind: ParamKind, needs: Needs) -> Param {
    Param { name, kind, needs }
}

const fn kernel(name: &'static str, params: &'static [Param]) -> KernelDecl {
    KernelDecl {
        name,
        fixed_work_group: true,
        grid_stride: false,
        needs: Needs::Always,
        params,
    }
}

/// A kernel of a rebuild whose work items loop over its items ([`KernelDecl::grid_stride`]).
const fn strided(decl: KernelDecl) -> KernelDecl {
    KernelDecl {
        grid_stride: true,
        ..decl
    }
}

use CType::{Int, Long, Pos, Pos3Packed, Pos4, Real, Real3Packed, Real4, Uint, Uint4, Ulong};
use Feature::{BodyForce, Friction, Meshes, Rotation, WallMotion, Walls};
use ParamKind::{Reads, Scalar, Writes};

/// Parameters several kernels share, under the same name and type.
const POS_RADIUS: Param = param("pos_radius", Reads(Pos4));
const N: Param = param("n", Scalar(Uint));
/// A particle set's size and its particles' slots (the kernels between steps of a run over ranks).
const SET_COUNT: Param = param("count", Scalar(Uint));
const SET_SLOTS: Param = param("slots", Reads(Uint));
const CELL_SIZE: Param = param("cell_size", Scalar(Pos));
const SKIN: Param = param("skin", Scalar(Pos));
const GUARDS: Param = param("guards", Writes(Int));
/// Each particle's first entry of the compact (CSR) lists, and the total as entry n.
const CONTACT_START: Param = param("contact_start", Writes(Uint));
const CONTACT_IDS: Param = param("contact_ids", Writes(Uint));
/// Entries the lists' storage holds.
const STORAGE: Param = param("storage", Scalar(Uint));
const POTENTIAL_N: Param = param("potential_n", Writes(Uint));
const ORIGIN_X: Param = param("origin_x", Scalar(Long));
const ORIGIN_Y: Param = param("origin_y", Scalar(Long));
const ORIGIN_Z: Param = param("origin_z", Scalar(Long));
const DT: Param = param("dt", Scalar(Real));
const ROTATION_OMEGA: Param = param_if("omega_inv_inertia", Writes(Real4), Needs::Has(Rotation));
const ROTATION_TORQUE: Param = param_if("torque", Reads(Real3Packed), Needs::Has(Rotation));
/// The rebuild word of the skin lists (word 0: the lists are rebuilt in this step); the
/// kernels of a rebuild return at once while it is 0. A contact search of its own keeps it at 1.
const REBUILD: Param = param("rebuild", Reads(Uint));
/// The rebuild word, raised (or, by `dem_end_rebuild`, cleared and counted).
const REBUILD_RAISED: Param = param("rebuild", Writes(Uint));
/// Per particle, two bits for each of its first 16 owned springs (bit 2o + b: the spring in
/// buffer b may be non-zero; all set at a rebuild): the owner zeroes the spring of a listed pair
/// that does not touch only while the bit of the buffer it writes is set.
const TOUCHED: Param = param_if("touched", Writes(Uint), Needs::Has(Friction));

/// Resets the guard words (prelude; every program).
pub const DEM_RESET_GUARDS: KernelDecl = KernelDecl {
    fixed_work_group: false,
    ..kernel("dem_reset_guards", &[GUARDS])
};

/// IGM: zeroes the table size + 1 bucket counters, four per work item.
pub const IGM_CLEAR_COUNTS: KernelDecl = strided(kernel(
    "igm_clear_counts",
    &[param("bucket_start", Writes(Uint)), REBUILD],
));

/// IGM kernel 1: the bucket of every particle, counted into it.
pub const IGM_HASH_PARTICLES: KernelDecl = strided(kernel(
    "igm_hash_particles",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        param("particle_bucket", Writes(Uint)),
        param("bucket_slot", Writes(Uint)),
        param("bucket_count", Writes(Uint)),
        REBUILD,
    ],
));

/// Prefix sum, first pass: the sum of each block (work groups loop over the blocks).
pub const SCAN_BLOCK_SUMS: KernelDecl = strided(kernel(
    "scan_block_sums",
    &[
        param("values", Reads(Uint)),
        param("total", Scalar(Uint)),
        param("block_sums", Writes(Uint)),
        REBUILD,
    ],
));

/// Prefix sum, last pass: each block scanned from its offset (work groups loop over the
/// blocks).
pub const SCAN_BLOCKS: KernelDecl = strided(kernel(
    "scan_blocks",
    &[
        param("values", Writes(Uint)),
        param("total", Scalar(Uint)),
        param("block_offsets", Reads(Uint)),
        REBUILD,
    ],
));

/// Prefix sum of the block sums in one work group.
pub const SCAN_SINGLE_GROUP: KernelDecl = kernel(
    "scan_single_group",
    &[
        param("values", Writes(Uint)),
        param("total", Scalar(Uint)),
        REBUILD,
    ],
);

/// IGM kernel 2: the counting sort's scatter.
pub const IGM_SCATTER: KernelDecl = strided(kernel(
    "igm_scatter",
    &[
        param("particle_bucket", Reads(Uint)),
        param("bucket_slot", Reads(Uint)),
        param("n", Scalar(Uint)),
        param("bucket_start", Reads(Uint)),
        param("sorted_id", Writes(Uint)),
        REBUILD,
    ],
));

/// IGM kernel 4, count pass: each particle's partners within reach, counted.
pub const IGM_NARROW_COUNT: KernelDecl = strided(kernel(
    "igm_narrow_count",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        SKIN,
        param("sorted_id", Reads(Uint)),
        param("bucket_start", Reads(Uint)),
        CONTACT_START,
        POTENTIAL_N,
        GUARDS,
        REBUILD,
    ],
));

/// IGM kernel 4, fill pass: the partners at each particle's first entry.
pub const IGM_NARROW_FILL: KernelDecl = strided(kernel(
    "igm_narrow_fill",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        SKIN,
        param("sorted_id", Reads(Uint)),
        param("bucket_start", Reads(Uint)),
        param("contact_start", Reads(Uint)),
        CONTACT_IDS,
        STORAGE,
        REBUILD_RAISED,
    ],
));

/// UGM: empties every cell.
pub const UGM_CLEAR_CELLS: KernelDecl = strided(kernel(
    "ugm_clear_cells",
    &[param("cell_count", Writes(Uint)), REBUILD],
));

/// UGM: registers every particle in its cell.
pub const UGM_INSERT: KernelDecl = strided(kernel(
    "ugm_insert",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        ORIGIN_X,
        ORIGIN_Y,
        ORIGIN_Z,
        param("cell_count", Writes(Uint)),
        param("cell_particles", Writes(Uint)),
        GUARDS,
        REBUILD,
    ],
));

/// UGM: the narrow phase over the 27 neighbour cells, count pass.
pub const UGM_NARROW_COUNT: KernelDecl = strided(kernel(
    "ugm_narrow_count",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        SKIN,
        ORIGIN_X,
        ORIGIN_Y,
        ORIGIN_Z,
        param("cell_count", Reads(Uint)),
        param("cell_particles", Reads(Uint)),
        CONTACT_START,
        POTENTIAL_N,
        GUARDS,
        REBUILD,
    ],
));

/// UGM: the narrow phase's fill pass.
pub const UGM_NARROW_FILL: KernelDecl = strided(kernel(
    "ugm_narrow_fill",
    &[
        POS_RADIUS,
        N,
        CELL_SIZE,
        SKIN,
        ORIGIN_X,
        ORIGIN_Y,
        ORIGIN_Z,
        param("cell_count", Reads(Uint)),
        param("cell_particles", Reads(Uint)),
        param("contact_start", Reads(Uint)),
        CONTACT_IDS,
        STORAGE,
        REBUILD_RAISED,
    ],
));

/// Solver, at a rebuild (walls with friction): carries the wall springs from the previous
/// (saved) wall lists to the new ones.
pub const DEM_REMAP_HISTORY: KernelDecl = strided(KernelDecl {
    needs: Needs::Both(Walls, Friction),
    ..kernel(
        "dem_remap_history",
        &[
            N,
            param("prev_start", Reads(Uint)),
            param("prev_ids", Reads(Uint)),
            param("prev_hist", Reads(Real3Packed)),
            param("cur_start", Reads(Uint)),
            param("cur_ids", Reads(Uint)),
            param("history", Writes(Real3Packed)),
            param("reorder", Reads(Uint)),
            REBUILD,
        ],
    )
});

/// The spring of each pair, stored once for its lower id (the owner) in two buffers: the
/// rebuild word's `REBUILD_SPRINGS` names the one with the current springs.
const SPRINGS_A: Param = param("springs_a", Writes(Real3Packed));
const SPRINGS_B: Param = param("springs_b", Writes(Real3Packed));
/// Each particle's first owned spring (n + 1 entries, the last the total).
const SPRING_START: Param = param("spring_start", Writes(Uint));

/// Solver, at a rebuild before the search (friction): each owned spring's partner and each
/// particle's first spring kept, for the spring remap.
pub const DEM_SAVE_CONTACTS: KernelDecl = strided(KernelDecl {
    needs: Needs::Has(Friction),
    ..kernel(
        "dem_save_contacts",
        &[
            N,
            param("contact_start", Reads(Uint)),
            param("contact_ids", Reads(Uint)),
            param("spring_start", Reads(Uint)),
            param("spring_prev_start", Writes(Uint)),
            param("spring_prev_partner", Writes(Uint)),
            REBUILD,
        ],
    )
});

/// Solver, at a rebuild after the search (friction): each particle's owned springs counted
/// (its entries with a higher partner id), for the prefix sum.
pub const DEM_COUNT_SPRINGS: KernelDecl = strided(KernelDecl {
    needs: Needs::Has(Friction),
    ..kernel(
        "dem_count_springs",
        &[
            N,
            param("contact_start", Reads(Uint)),
            param("contact_ids", Reads(Uint)),
            SPRING_START,
            REBUILD,
        ],
    )
});

/// Solver, at a rebuild after the springs' prefix sum (friction): each entry's spring slot,
/// and the owners' springs carried from the previous lists into the buffer the forces read.
pub const DEM_REMAP_SPRINGS: KernelDecl = strided(KernelDecl {
    needs: Needs::Has(Friction),
    ..kernel(
        "dem_remap_springs",
        &[
            N,
            param("spring_prev_start", Reads(Uint)),
            param("spring_prev_partner", Reads(Uint)),
            param("contact_start", Reads(Uint)),
            param("contact_ids", Reads(Uint)),
            param("spring_start", Reads(Uint)),
            param("partner_slot", Writes(Uint)),
            SPRINGS_A,
            SPRINGS_B,
            param("spring_storage", Scalar(Uint)),
            param("reorder", Reads(Uint)),
            REBUILD_RAISED,
        ],
    )
});

/// The wall candidate search's parameters (both passes).
const WALL_SEARCH: [Param; 12] = [
    param("pos_radius", Reads(Pos4)),
    param("n", Scalar(Uint)),
    param("wall_geom", Reads(Pos4)),
    param("wall_info", Reads(Uint4)),
    param("n_loose", Scalar(Uint)),
    param("body_offset", Reads(Pos4)),
    param_if("mesh_origin_cell", Reads(Pos4), Needs::Has(Meshes)),
    param_if("mesh_dims", Reads(Uint4), Needs::Has(Meshes)),
    param_if("mesh_body", Reads(Uint), Needs::Has(Meshes)),
    param_if("n_meshes", Scalar(Uint), Needs::Has(Meshes)),
    param_if("mesh_cell_start", Reads(Uint), Needs::Has(Meshes)),
    param_if("mesh_cell_items", Reads(Uint), Needs::Has(Meshes)),
];

/// [`WALL_SEARCH`] followed by `rest` (`T` = 12 + `N`, checked when the constant is evaluated).
const fn with_wall_search<const N: usize, const T: usize>(rest: [Param; N]) -> [Param; T] {
    joined(WALL_SEARCH, rest)
}

/// `first` followed by `then` (`T` = `A` + `B`, checked when the constant is evaluated).
const fn joined<const A: usize, const B: usize, const T: usize>(
    first: [Param; A],
    then: [Param; B],
) -> [Param; T] {
    assert!(T == A + B);
    let mut all = [REBUILD; T];
    let mut k = 0;
    while k < T {
        all[k] = if k < A { first[k] } else { then[k - A] };
        k += 1;
    }
    all
}

/// Solver, at a rebuild: the wall candidates of each particle, counted.
pub const DEM_COUNT_WALL_CONTACTS: KernelDecl = strided(KernelDecl {
    needs: Needs::Has(Walls),
    ..kernel(
        "dem_count_wall_contacts",
        &with_wall_search::<4, 16>([param("wall_start", Writes(Uint)), GUARDS, SKIN, REBUILD]),
    )
});

/// Solver, at a rebuild (after the prefix sum): the wall candidates at each particle's first
/// entry.
pub const DEM_FILL_WALL_CONTACTS: KernelDecl = strided(KernelDecl {
    needs: Needs::Has(Walls),
    ..kernel(
        "dem_fill_wall_contacts",
        &with_wall_search::<5, 17>([
            param("wall_start", Reads(Uint)),
            param("wall_ids", Writes(Uint)),
            STORAGE,
            SKIN,
            REBUILD_RAISED,
        ]),
    )
});

/// Solver: moves the wall bodies (with a DSL wall motion: by its velocity at `time`, stored).
pub const DEM_MOVE_WALLS: KernelDecl = KernelDecl {
    fixed_work_group: false,
    needs: Needs::Has(Walls),
    ..kernel(
        "dem_move_walls",
        &[
            param("body_offset", Writes(Pos4)),
            param_if("body_velocity", Writes(Real4), Needs::Has(WallMotion)),
            param_if("body_velocity", Reads(Real4), Needs::Lacks(WallMotion)),
            param("n_bodies", Scalar(Uint)),
            param("dt", Scalar(Real)),
            param_if("time", Scalar(Real), Needs::Has(WallMotion)),
            param("body_reference", Reads(Pos4)),
            param("trigger", Scalar(Pos)),
            REBUILD_RAISED,
        ],
    )
};

/// The particle state both kinds of forces kernel read (pairs, walls): the dampers' velocity
/// estimates need the last forces, and both write the next ones.
const FORCES_STATE: [Param; 9] = [
    param("pos_radius", Reads(Pos4)),
    param("vel_inv_mass", Reads(Real4)),
    param_if("omega_inv_inertia", Reads(Real4), Needs::Has(Rotation)),
    param_if("torque_prev", Reads(Real3Packed), Needs::Has(Rotation)),
    param_if("torque", Writes(Real3Packed), Needs::Has(Rotation)),
    param("force_prev", Reads(Real3Packed)),
    param("force", Writes(Real3Packed)),
    param("material", Reads(Uint)),
    param("n", Scalar(Uint)),
];

/// The parameters of the forces kernels ([`DEM_FORCES`], [`DEM_FORCES_OF_SET`]).
const FORCES_PARAMS: [Param; 29] = joined::<9, 20, 29>(
    FORCES_STATE,
    [
        param("n_materials", Scalar(Uint)),
        param("pair_table", Reads(Real)),
        param("gx", Scalar(Real)),
        param("gy", Scalar(Real)),
        param("gz", Scalar(Real)),
        param("dt", Scalar(Real)),
        param("spring_dt", Scalar(Real)),
        param("step", Scalar(Uint)),
        param("max_overlap", Scalar(Real)),
        param("max_speed", Scalar(Real)),
        GUARDS,
        param("contact_start", Reads(Uint)),
        param("contact_ids", Reads(Uint)),
        param_if("spring_start", Reads(Uint), Needs::Has(Friction)),
        param_if("partner_slot", Reads(Uint), Needs::Has(Friction)),
        param_if("springs_a", Writes(Real3Packed), Needs::Has(Friction)),
        param_if("springs_b", Writes(Real3Packed), Needs::Has(Friction)),
        TOUCHED,
        param_if("time", Scalar(Real), Needs::Has(BodyForce)),
        REBUILD,
    ],
);

/// Solver: gravity, body force and the contact forces (and torques) of the particles' pairs
/// on every particle, with the stability guards. The wall contacts are added after it
/// ([`DEM_WALL_FORCES`]).
pub const DEM_FORCES: KernelDecl = kernel("dem_forces", &FORCES_PARAMS);

/// Solver (a run over ranks' split step): [`DEM_FORCES`] on particles `slots[k]`, `k < count`,
/// with the same arithmetic, so that a step may evaluate the forces of some particles (a rank's
/// boundary) before the others'.
pub const DEM_FORCES_OF_SET: KernelDecl =
    kernel("dem_forces_of_set", &with_set::<29, 31>(FORCES_PARAMS));

/// The parameters of the wall forces kernels ([`DEM_WALL_FORCES`], [`DEM_WALL_FORCES_OF_SET`]).
const WALL_FORCES_PARAMS: [Param; 24] = joined::<9, 15, 24>(
    FORCES_STATE,
    [
        param("dt", Scalar(Real)),
        param("spring_dt", Scalar(Real)),
        param("step", Scalar(Uint)),
        param("max_overlap", Scalar(Real)),
        GUARDS,
        param("wall_geom", Reads(Pos4)),
        param("wall_info", Reads(Uint4)),
        param("body_offset", Reads(Pos4)),
        param("body_velocity", Reads(Real4)),
        param("n_wall_materials", Scalar(Uint)),
        param("wall_pair_table", Reads(Real)),
        param("wall_start", Reads(Uint)),
        param("wall_ids", Reads(Uint)),
        param_if("wall_history", Writes(Real3Packed), Needs::Has(Friction)),
        REBUILD,
    ],
);

/// Solver, after [`DEM_FORCES`] (walls): each particle's wall contacts added to the forces (and
/// torques) of its pairs, in the order of its wall list, with the wall guards. A kernel of its
/// own, so that the pair forces' kernel carries neither the wall code's registers nor its
/// arrays, and returns at once for a particle without wall candidates.
pub const DEM_WALL_FORCES: KernelDecl = KernelDecl {
    needs: Needs::Has(Walls),
    ..kernel("dem_wall_forces", &WALL_FORCES_PARAMS)
};

/// Solver (a split step, walls): [`DEM_WALL_FORCES`] on particles `slots[k]`, `k < count`,
/// after [`DEM_FORCES_OF_SET`] on the same set.
pub const DEM_WALL_FORCES_OF_SET: KernelDecl = KernelDecl {
    needs: Needs::Has(Walls),
    ..kernel(
        "dem_wall_forces_of_set",
        &with_set::<24, 26>(WALL_FORCES_PARAMS),
    )
};

/// `params` followed by the set's count and slots (`T` = `N` + 2, checked when the constant is
/// evaluated).
const fn with_set<const N: usize, const T: usize>(params: [Param; N]) -> [Param; T] {
    joined(params, [SET_COUNT, SET_SLOTS])
}

/// The parameters of the kernels that end with a drift: the same buffers, because the host
/// passes them the same arguments.
const KICK_DRIFT_PARAMS: [Param; 10] = [
    param("pos_radius", Writes(Pos4)),
    param("vel_inv_mass", Writes(Real4)),
    param("force", Reads(Real3Packed)),
    ROTATION_OMEGA,
    ROTATION_TORQUE,
    N,
    DT,
    param("reference", Reads(Pos3Packed)),
    param("trigger", Scalar(Pos)),
    REBUILD_RAISED,
];

/// Solver: the first half of velocity Verlet (half kick, drift).
pub const DEM_KICK_DRIFT: KernelDecl = kernel("dem_kick_drift", &KICK_DRIFT_PARAMS);

/// Solver: the second half kick of one step and the first half kick and drift of the next, in
/// one pass (the arithmetic of [`DEM_KICK`] then [`DEM_KICK_DRIFT`]).
pub const DEM_KICK_KICK_DRIFT: KernelDecl = kernel("dem_kick_kick_drift", &KICK_DRIFT_PARAMS);

/// Solver: the second half kick of velocity Verlet.
pub const DEM_KICK: KernelDecl = kernel(
    "dem_kick",
    &[
        param("vel_inv_mass", Writes(Real4)),
        param("force", Reads(Real3Packed)),
        ROTATION_OMEGA,
        ROTATION_TORQUE,
        N,
        DT,
        REBUILD,
    ],
);

/// Solver, at a rebuild (walls with friction): copies the wall lists (first entries, elements,
/// springs) to the previous lists, which the remap reads after the new ones are written.
pub const DEM_SAVE_LIST: KernelDecl = strided(KernelDecl {
    needs: Needs::Both(Walls, Friction),
    ..kernel(
        "dem_save_list",
        &[
            N,
            param("cur_start", Reads(Uint)),
            param("cur_ids", Reads(Uint)),
            param("cur_hist", Reads(Real3Packed)),
            param("prev_start", Writes(Uint)),
            param("prev_ids", Writes(Uint)),
            param("prev_hist", Writes(Real3Packed)),
            REBUILD,
        ],
    )
});

/// Solver, at a rebuild: the positions the lists were built from.
pub const DEM_MARK_BUILT: KernelDecl = strided(kernel(
    "dem_mark_built",
    &[
        POS_RADIUS,
        N,
        param("reference", Writes(Pos3Packed)),
        TOUCHED,
        REBUILD,
    ],
));

/// Solver, one work item after the forces: the step counted, the spring buffers exchanged, and
/// after a rebuild the wall bodies' offsets the lists were built from kept, the rebuild counted;
/// the word cleared (or kept raised: `always`).
pub const DEM_END_REBUILD: KernelDecl = KernelDecl {
    fixed_work_group: false,
    ..kernel(
        "dem_end_rebuild",
        &[
            param_if("body_offset", Reads(Pos4), Needs::Has(Walls)),
            param_if("body_reference", Writes(Pos4), Needs::Has(Walls)),
            param_if("n_bodies", Scalar(Uint), Needs::Has(Walls)),
            param("always", Scalar(Uint)),
            param("stepping", Scalar(Uint)),
            REBUILD_RAISED,
        ],
    )
};

/// The particles' renumbering into cell order (templates/reorder.cl): the sort's keys (each
/// particle's cell code) and values (its slot now), `n_sorted` of each (the particle count
/// rounded up to a power of two); after the sort, slot k of the renumbered arrays takes the
/// particle now in slot `reorder[k]`.
const REORDER: Param = param("reorder", Writes(Uint));
const REORDER_KEYS: Param = param("reorder_keys", Writes(Ulong));
/// The particles' lowest and highest cells of the order (`int` x, y, z, spare; twice).
const REORDER_BOUNDS: Param = param("reorder_bounds", Writes(Int));
const ORDER_CELL: Param = param("order_cell", Scalar(Pos));

/// Solver, at a step the host renumbers the particles (eight work items): raises the
/// renumbering and a rebuild (unless the run is frozen or a guard names a particle, whose slot
/// must keep its meaning) and empties the bounds.
pub const DEM_REORDER_BEGIN: KernelDecl = kernel(
    "dem_reorder_begin",
    &[REORDER_BOUNDS, param("guards", Reads(Int)), REBUILD_RAISED],
);

/// Solver, renumbering: the particles' lowest and highest cells.
pub const DEM_REORDER_BOUNDS: KernelDecl = kernel(
    "dem_reorder_bounds",
    &[POS_RADIUS, N, ORDER_CELL, REORDER_BOUNDS, REBUILD],
);

/// Solver, renumbering: each particle's key (the Morton code of its cell relative to the
/// lowest) and value (its slot), the padding past `n` sorting last.
pub const DEM_REORDER_KEYS: KernelDecl = kernel(
    "dem_reorder_keys",
    &[
        POS_RADIUS,
        N,
        param("n_sorted", Scalar(Uint)),
        ORDER_CELL,
        param("reorder_bounds", Reads(Int)),
        REORDER_KEYS,
        REORDER,
        REBUILD,
    ],
);

/// Solver, renumbering: one compare-exchange pass of the bitonic sort of the (key, slot) pairs
/// (`block` the size of the sequences being merged, `stride` the pairs' distance), one work item
/// per pair.
pub const DEM_REORDER_BITONIC: KernelDecl = kernel(
    "dem_reorder_bitonic",
    &[
        REORDER_KEYS,
        REORDER,
        param("n_sorted", Scalar(Uint)),
        param("block", Scalar(Uint)),
        param("stride", Scalar(Uint)),
        REBUILD,
    ],
);

/// Solver, renumbering: `dst[k] = src[reorder[k]]` for an array of three packed reals (the
/// forces and torques; a copy when the renumbering was not raised, so that the host may
/// exchange the buffers either way).
pub const DEM_GATHER_REAL3: KernelDecl = kernel(
    "dem_gather_real3",
    &[
        N,
        param("reorder", Reads(Uint)),
        param("src", Reads(Real3Packed)),
        param("dst", Writes(Real3Packed)),
        REBUILD,
    ],
);

/// Solver, renumbering, a `real4` array's first half (the velocities and the angular
/// velocities): `src[reorder[k]]` split into buffers dead at a renumbering, its xyz into
/// `xyz_spare` (`force_next`, three packed reals) and its w into `w_spare` (`reference`, taken as
/// an array of `real`: a `pos3` is wider), so that no `real4` spare is needed. Nothing is written
/// when the renumbering was not raised.
pub const DEM_SPLIT_REAL4: KernelDecl = kernel(
    "dem_split_real4",
    &[
        N,
        param("reorder", Reads(Uint)),
        param("src", Reads(Real4)),
        param("xyz_spare", Writes(Real3Packed)),
        param("w_spare", Writes(Pos3Packed)),
        REBUILD,
    ],
);

/// Solver, renumbering, a `real4` array's second half: `dst[k]` joined from what
/// [`DEM_SPLIT_REAL4`] wrote (nothing when the renumbering was not raised).
pub const DEM_JOIN_REAL4: KernelDecl = kernel(
    "dem_join_real4",
    &[
        N,
        param("xyz_spare", Reads(Real3Packed)),
        param("w_spare", Reads(Pos3Packed)),
        param("dst", Writes(Real4)),
        REBUILD,
    ],
);

/// Solver, renumbering, the positions' first half: `pos_radius[reorder[k]]` split into buffers
/// that are dead at a renumbering (which forces a rebuild): the centre into `reference` (the
/// skin lists' reference positions, rewritten by the rebuild) and the radius into `force_next`
/// (rewritten by the forces), taken there as an array of `pos` (three reals are at least one
/// `pos` wide). So the positions need no spare of
/// their own, whatever their width. Nothing is written when the renumbering was not raised.
pub const DEM_GATHER_POSITIONS: KernelDecl = kernel(
    "dem_gather_positions",
    &[
        N,
        param("reorder", Reads(Uint)),
        POS_RADIUS,
        param("reference", Writes(Pos3Packed)),
        param("radius_spare", Writes(Real3Packed)),
        REBUILD,
    ],
);

/// Solver, renumbering, the positions' second half: `pos_radius[k]` joined from what
/// [`DEM_GATHER_POSITIONS`] wrote (nothing when the renumbering was not raised).
pub const DEM_JOIN_POSITIONS: KernelDecl = kernel(
    "dem_join_positions",
    &[
        N,
        param("reference", Reads(Pos3Packed)),
        param("radius_spare", Reads(Real3Packed)),
        param("pos_radius", Writes(Pos4)),
        REBUILD,
    ],
);

/// Solver, renumbering: as [`DEM_GATHER_REAL3`] for a `uint` array.
pub const DEM_GATHER_UINT: KernelDecl = kernel(
    "dem_gather_uint",
    &[
        N,
        param("reorder", Reads(Uint)),
        param("src", Reads(Uint)),
        param("dst", Writes(Uint)),
        REBUILD,
    ],
);

/// Solver, between steps (a run over ranks' exchange): the states of particles `slots[k]`,
/// `k < count`, copied whole into rows `k` of compact buffers: position and radius, velocity
/// and inverse mass, the last step's force, and with rotation the angular velocity and torque.
pub const DEM_SELECT_STATES: KernelDecl = kernel(
    "dem_select_states",
    &[
        SET_COUNT,
        SET_SLOTS,
        POS_RADIUS,
        param("vel_inv_mass", Reads(Real4)),
        param("force_prev", Reads(Real3Packed)),
        param_if("omega_inv_inertia", Reads(Real4), Needs::Has(Rotation)),
        param_if("torque_prev", Reads(Real3Packed), Needs::Has(Rotation)),
        param("set_pos", Writes(Pos4)),
        param("set_vel", Writes(Real4)),
        param("set_force", Writes(Real4)),
        param_if("set_omega", Writes(Real4), Needs::Has(Rotation)),
        param_if("set_torque", Writes(Real4), Needs::Has(Rotation)),
    ],
);

/// Solver, between steps (a run over ranks' ghosts): rows `k` of compact buffers written into
/// particles `slots[k]`, `k < count`: the xyz of their positions, velocities, forces, and with
/// rotation angular velocities and torques. The w lanes stay (radius, inverse mass and inertia).
pub const DEM_SCATTER_STATES: KernelDecl = kernel(
    "dem_scatter_states",
    &[
        SET_COUNT,
        SET_SLOTS,
        param("set_pos", Reads(Pos4)),
        param("set_vel", Reads(Real4)),
        param("set_force", Reads(Real4)),
        param_if("set_omega", Reads(Real4), Needs::Has(Rotation)),
        param_if("set_torque", Reads(Real4), Needs::Has(Rotation)),
        param("pos_radius", Writes(Pos4)),
        param("vel_inv_mass", Writes(Real4)),
        param("force_prev", Writes(Real3Packed)),
        param_if("omega_inv_inertia", Writes(Real4), Needs::Has(Rotation)),
        param_if("torque_prev", Writes(Real3Packed), Needs::Has(Rotation)),
    ],
);

/// Solver, between steps (a run over ranks' migration check): over particles `slots[k]`,
/// `k < count`, the largest distance from `origins[k]` and the largest speed, as the bits of
/// floats rounded up, by `atomic_max` into `motion[0]` and `motion[1]` (zeroed before): one
/// pair of atomics per work item, each looping over its particles.
pub const DEM_SET_MOTION: KernelDecl = strided(kernel(
    "dem_set_motion",
    &[
        SET_COUNT,
        SET_SLOTS,
        POS_RADIUS,
        param("vel_inv_mass", Reads(Real4)),
        param("origins", Reads(Pos4)),
        param("motion", Writes(Uint)),
    ],
));

/// Solver, on request (a diagnostic, not part of a step): the contacts the forces see, per
/// particle: the listed partners it touches and the listed wall elements it overlaps.
pub const DEM_COUNT_CONTACTS: KernelDecl = kernel(
    "dem_count_contacts",
    &[
        POS_RADIUS,
        N,
        param("contact_start", Reads(Uint)),
        param("contact_ids", Reads(Uint)),
        param_if("wall_geom", Reads(Pos4), Needs::Has(Walls)),
        param_if("wall_info", Reads(Uint4), Needs::Has(Walls)),
        param_if("body_offset", Reads(Pos4), Needs::Has(Walls)),
        param_if("wall_start", Reads(Uint), Needs::Has(Walls)),
        param_if("wall_ids", Reads(Uint), Needs::Has(Walls)),
        param("particle_contacts", Writes(Uint)),
        param_if("wall_contacts", Writes(Uint), Needs::Has(Walls)),
    ],
);

/// Test program: the IGM hash of `n` cells.
pub const DEM_HASH_PROBE: KernelDecl = KernelDecl {
    fixed_work_group: false,
    ..kernel(
        "dem_hash_probe",
        &[
            param("cells", Reads(Long)),
            param("n", Scalar(Uint)),
            param("buckets", Writes(Uint)),
        ],
    )
};

/// The kernel of the DSL probe test program (`dem_dsl_probe(n, a0, a1, .., out)`): its
/// parameters follow the DSL function it evaluates, so it has no fixed declaration.
pub const DSL_PROBE_KERNEL: &str = "dem_dsl_probe";

/// The kernels of the IGM contact-search program.
pub const IGM_KERNELS: &[&KernelDecl] = &[
    &DEM_RESET_GUARDS,
    &IGM_CLEAR_COUNTS,
    &IGM_HASH_PARTICLES,
    &SCAN_BLOCK_SUMS,
    &SCAN_BLOCKS,
    &SCAN_SINGLE_GROUP,
    &IGM_SCATTER,
    &IGM_NARROW_COUNT,
    &IGM_NARROW_FILL,
];

/// The kernels of the UGM contact-search program.
pub const UGM_KERNELS: &[&KernelDecl] = &[
    &DEM_RESET_GUARDS,
    &UGM_CLEAR_CELLS,
    &UGM_INSERT,
    &UGM_NARROW_COUNT,
    &UGM_NARROW_FILL,
    &SCAN_BLOCK_SUMS,
    &SCAN_BLOCKS,
    &SCAN_SINGLE_GROUP,
];

/// The kernels of the solver program (each present when its [`KernelDecl::needs`] holds).
pub const SOLVER_KERNELS: &[&KernelDecl] = &[
    &DEM_RESET_GUARDS,
    &DEM_SAVE_LIST,
    &DEM_SAVE_CONTACTS,
    &DEM_COUNT_SPRINGS,
    &DEM_REMAP_SPRINGS,
    &DEM_MARK_BUILT,
    &DEM_END_REBUILD,
    &DEM_COUNT_CONTACTS,
    &DEM_SELECT_STATES,
    &DEM_SCATTER_STATES,
    &DEM_SET_MOTION,
    &DEM_REMAP_HISTORY,
    &DEM_COUNT_WALL_CONTACTS,
    &DEM_FILL_WALL_CONTACTS,
    &DEM_MOVE_WALLS,
    &DEM_FORCES,
    &DEM_FORCES_OF_SET,
    &DEM_WALL_FORCES,
    &DEM_WALL_FORCES_OF_SET,
    &DEM_KICK_DRIFT,
    &DEM_KICK_KICK_DRIFT,
    &DEM_KICK,
    &DEM_REORDER_BEGIN,
    &DEM_REORDER_BOUNDS,
    &DEM_REORDER_KEYS,
    &DEM_REORDER_BITONIC,
    &DEM_GATHER_REAL3,
    &DEM_SPLIT_REAL4,
    &DEM_JOIN_REAL4,
    &DEM_GATHER_POSITIONS,
    &DEM_JOIN_POSITIONS,
    &DEM_GATHER_UINT,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signatures_follow_the_features() {
        let none = Features::default();
        let sig = DEM_KICK.signature(&none);
        assert_eq!(
            sig,
            "__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))\n\
             void dem_kick(__global real4* vel_inv_mass,\n              \
             __global const real* force,\n              const uint n,\n              \
             const real dt,\n              __global const uint* rebuild)"
        );
        let rotating = Features {
            rotation: true,
            ..Features::default()
        };
        assert_eq!(DEM_KICK.params_for(&rotating).count(), 7);
        // The wall motion's variant writes the velocities and takes the time.
        let moving = DEM_MOVE_WALLS.signature(&none);
        assert!(
            moving.starts_with("__kernel void dem_move_walls("),
            "{moving}"
        );
        assert!(moving.contains("__global const real4* body_velocity"));
        assert!(!moving.contains("time"));
        assert!(DEM_REMAP_SPRINGS.needs.holds(&Features {
            friction: true,
            ..none
        }));
        assert!(!DEM_REMAP_SPRINGS.needs.holds(&none));
    }

    #[test]
    fn every_feature_set_names_each_parameter_once() {
        for bits in 0..16u32 {
            let f = Features {
                friction: bits & 1 != 0,
                rotation: bits & 2 != 0,
                walls: bits & 4 != 0,
                meshes: bits & 12 == 12,
                ..Features::default()
            };
            for k in SOLVER_KERNELS.iter().chain(IGM_KERNELS).chain(UGM_KERNELS) {
                let mut names: Vec<&str> = k.params_for(&f).map(|p| p.name).collect();
                let all = names.len();
                names.sort_unstable();
                names.dedup();
                assert_eq!(names.len(), all, "{} with {f:?}", k.name);
            }
        }
    }
}
