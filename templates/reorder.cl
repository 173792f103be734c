// Spatial order. Every `reorder_interval` steps (SimulationOptions) the host renumbers the
// particles into cell order before the step's search: the Morton codes of their cells relative
// to the lowest cell, a counting sort into `n_buckets` buckets of consecutive codes, each bucket
// then sorted by code and slot (so the order is the Morton curve's, whatever the atomics did),
// and every per-particle array gathered through the order. Partners in the lists are then nearby in memory, so the forces' gathers of their state
// coalesce. The rebuild word's REORDERED tells the remaps to read the saved lists (kept in the
// old numbering) through the order; the host keeps each slot's particle id (`particle_id`),
// gathered as the other arrays, and reads every state back in id order.

// Whether this step renumbers (raised by dem_reorder_begin; a frozen run renumbers nothing).
inline bool dem_reordering(__global const uint* rebuild) {
    return rebuild[REBUILD_REORDERED] != 0u && rebuild[REBUILD_FROZEN] == 0u;
}

// 21 bits of v spread to every third bit of a 64-bit word.
inline ulong dem_spread_bits3(ulong v) {
    v &= 0x1fffffUL;
    v = (v | v << 32) & 0x1f00000000ffffUL;
    v = (v | v << 16) & 0x1f0000ff0000ffUL;
    v = (v | v << 8) & 0x100f00f00f00f00fUL;
    v = (v | v << 4) & 0x10c30c30c30c30c3UL;
    v = (v | v << 2) & 0x1249249249249249UL;
    return v;
}

// A cell coordinate of edge c, clamped to the range the bounds' 32-bit atomics hold.
inline int dem_order_coord(const real x, const real c) {
    return (int)clamp(dem_cell_coord(x, c), (long)(INT_MIN / 2), (long)(INT_MAX / 2));
}

// The Morton code of p's cell of edge c relative to the particles' lowest cell (bounds[0..2]);
// each axis keeps 21 bits (a box of 2^21 cells a side is exact).
inline ulong dem_order_code(const real4 p, const real c, __global const int* bounds) {
    const ulong x = (ulong)min(dem_order_coord(p.x, c) - bounds[0], 0x1fffff);
    const ulong y = (ulong)min(dem_order_coord(p.y, c) - bounds[1], 0x1fffff);
    const ulong z = (ulong)min(dem_order_coord(p.z, c) - bounds[2], 0x1fffff);
    return dem_spread_bits3(x) | dem_spread_bits3(y) << 1 | dem_spread_bits3(z) << 2;
}

// The shift that takes the codes of the particles' bounding box below n_buckets: the buckets are
// then consecutive ranges of the Morton curve.
inline uint dem_order_shift(__global const int* bounds, const uint n_buckets) {
    const ulong x = (ulong)min(bounds[4] - bounds[0], 0x1fffff);
    const ulong y = (ulong)min(bounds[5] - bounds[1], 0x1fffff);
    const ulong z = (ulong)min(bounds[6] - bounds[2], 0x1fffff);
    const ulong largest = dem_spread_bits3(x) | dem_spread_bits3(y) << 1 | dem_spread_bits3(z) << 2;
    uint shift = 0u;
    while ((largest >> shift) >= (ulong)n_buckets) ++shift;
    return shift;
}

// One work item per bucket counter (n_buckets + 1): the renumbering raised, with a rebuild, unless
// the run is frozen (the steps after a frozen one do nothing) or a guard names a particle (its
// slot must name the same particle when the host reads the guards); the counters zeroed, the
// bounds emptied.
{{ self.signature(kernels::DEM_REORDER_BEGIN) }} {
    if (dem_frozen(rebuild)) return;
    const bool holds_particle = guards[GUARD_CONTACT_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_BUCKET_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_OUT_OF_GRID_PARTICLE] != INT_MAX
        || guards[GUARD_WALL_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_UNSTABLE_PARTICLE] != INT_MAX;
    if (holds_particle) return;
    const uint b = get_global_id(0);
    if (b < 8u) reorder_bounds[b] = b < 4u ? INT_MAX : INT_MIN;
    if (b > n_buckets) return;
    reorder_start[b] = 0u;
    if (b == 0u) {
        rebuild[REBUILD_REORDERED] = 1u;
        rebuild[REBUILD_DUE] = 1u;
    }
}

// The particles' lowest and highest cells (bounds[0..2] and [4..6]).
{{ self.signature(kernels::DEM_REORDER_BOUNDS) }} {
    if (!dem_reordering(rebuild)) return;
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real4 p = pos_radius[i];
    const int c[3] = {dem_order_coord(p.x, order_cell), dem_order_coord(p.y, order_cell),
                      dem_order_coord(p.z, order_cell)};
    for (uint a = 0; a < 3u; ++a) {
        atomic_min(&reorder_bounds[a], c[a]);
        atomic_max(&reorder_bounds[4u + a], c[a]);
    }
}

// Each particle's bucket: its code's range of the curve, counted.
{{ self.signature(kernels::DEM_REORDER_COUNT) }} {
    if (!dem_reordering(rebuild)) return;
    const uint i = get_global_id(0);
    if (i >= n) return;
    const uint shift = dem_order_shift(reorder_bounds, n_buckets);
    const uint b = (uint)(dem_order_code(pos_radius[i], order_cell, reorder_bounds) >> shift);
    reorder_bucket[i] = b;
    reorder_slot[i] = atomic_inc(&reorder_start[b]);
}

{{ self.signature(kernels::DEM_REORDER_SCATTER) }} {
    if (!dem_reordering(rebuild)) return;
    const uint i = get_global_id(0);
    if (i >= n) return;
    reorder[reorder_start[reorder_bucket[i]] + reorder_slot[i]] = i;
}

// One work item per bucket (a few particles on average): insertion sort by code, then by slot,
// so the order is the Morton curve's whatever order the atomics counted in.
{{ self.signature(kernels::DEM_REORDER_SORT) }} {
    if (!dem_reordering(rebuild)) return;
    const uint b = get_global_id(0);
    if (b >= n_buckets) return;
    __global uint* list = reorder + reorder_start[b];
    const uint count = reorder_start[b + 1u] - reorder_start[b];
    for (uint a = 1; a < count; ++a) {
        const uint v = list[a];
        const ulong key = dem_order_code(pos_radius[v], order_cell, reorder_bounds);
        uint k = a;
        while (k > 0) {
            const uint u = list[k - 1u];
            const ulong other = dem_order_code(pos_radius[u], order_cell, reorder_bounds);
            if (other < key || (other == key && u < v)) break;
            list[k] = u;
            --k;
        }
        list[k] = v;
    }
}

{{ self.signature(kernels::DEM_GATHER_REAL4) }} {
    const uint k = get_global_id(0);
    if (k >= n) return;
    dst[k] = src[dem_reordering(rebuild) ? reorder[k] : k];
}

{{ self.signature(kernels::DEM_GATHER_UINT) }} {
    const uint k = get_global_id(0);
    if (k >= n) return;
    dst[k] = src[dem_reordering(rebuild) ? reorder[k] : k];
}
