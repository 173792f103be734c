// Spatial order. Every `reorder_interval` steps (SimulationOptions) the host renumbers the
// particles into cell order before the step's search: the Morton codes of their cells relative
// to the lowest cell, a bitonic sort of the (code, slot) pairs (no atomics in the order, so it is
// the same in every run, and no pass whose work grows with the domain), and every per-particle
// array gathered through the order. Partners in the lists are then nearby in memory, so the
// forces' gathers of their state coalesce. The rebuild word's REORDERED tells the remaps to read
// the saved lists (kept in the old numbering) through the order; the host keeps each slot's
// particle id (`particle_id`), gathered as the other arrays, and reads every state back in id
// order.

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
inline int dem_order_coord(const pos x, const pos c) {
    return (int)clamp(dem_cell_coord(x, c), (long)(INT_MIN / 2), (long)(INT_MAX / 2));
}

// The Morton code of p's cell of edge c relative to the particles' lowest cell (bounds[0..2]);
// each axis keeps 21 bits (a box of 2^21 cells a side is exact).
inline ulong dem_order_code(const pos4 p, const pos c, __global const int* bounds) {
    const ulong x = (ulong)min(dem_order_coord(p.x, c) - bounds[0], 0x1fffff);
    const ulong y = (ulong)min(dem_order_coord(p.y, c) - bounds[1], 0x1fffff);
    const ulong z = (ulong)min(dem_order_coord(p.z, c) - bounds[2], 0x1fffff);
    return dem_spread_bits3(x) | dem_spread_bits3(y) << 1 | dem_spread_bits3(z) << 2;
}

// One work item per bound (eight): the renumbering raised, with a rebuild, unless the run is
// frozen (the steps after a frozen one do nothing) or a guard names a particle (its slot must
// name the same particle when the host reads the guards); the bounds emptied.
{{ self.signature(kernels::DEM_REORDER_BEGIN) }} {
    if (dem_frozen(rebuild)) return;
    const bool holds_particle = guards[GUARD_CONTACT_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_BUCKET_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_OUT_OF_GRID_PARTICLE] != INT_MAX
        || guards[GUARD_WALL_OVERFLOW_PARTICLE] != INT_MAX
        || guards[GUARD_UNSTABLE_PARTICLE] != INT_MAX;
    if (holds_particle) return;
    const uint b = get_global_id(0);
    if (b >= 8u) return;
    reorder_bounds[b] = b < 4u ? INT_MAX : INT_MIN;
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
    const pos4 p = pos_radius[i];
    const int c[3] = {dem_order_coord(p.x, order_cell), dem_order_coord(p.y, order_cell),
                      dem_order_coord(p.z, order_cell)};
    for (uint a = 0; a < 3u; ++a) {
        atomic_min(&reorder_bounds[a], c[a]);
        atomic_max(&reorder_bounds[4u + a], c[a]);
    }
}

// Each slot's key and value; the padding up to n_sorted gets the largest key (no cell's code
// reaches it: 63 bits at most), so it sorts after every particle.
{{ self.signature(kernels::DEM_REORDER_KEYS) }} {
    if (!dem_reordering(rebuild)) return;
    const uint k = get_global_id(0);
    if (k >= n_sorted) return;
    reorder_keys[k] = k < n ? dem_order_code(pos_radius[k], order_cell, reorder_bounds) : ULONG_MAX;
    reorder[k] = k;
}

// One pass of the bitonic sort, ascending by (key, slot): work item g compares the pair
// (a, a + stride) of its sequence of `block`, which ascends where a & block is 0 and descends
// elsewhere. After every pass of every block size (host: block = 2, 4, .. n_sorted, stride =
// block / 2 .. 1) the pairs ascend.
{{ self.signature(kernels::DEM_REORDER_BITONIC) }} {
    if (!dem_reordering(rebuild)) return;
    const uint g = get_global_id(0);
    if (g >= n_sorted / 2u) return;
    const uint a = (g / stride) * 2u * stride + g % stride;
    const uint b = a + stride;
    const ulong key_a = reorder_keys[a];
    const ulong key_b = reorder_keys[b];
    const uint slot_a = reorder[a];
    const uint slot_b = reorder[b];
    const bool a_after_b = key_a > key_b || (key_a == key_b && slot_a > slot_b);
    const bool ascending = (a & block) == 0u;
    if (a_after_b == ascending) {
        reorder_keys[a] = key_b;
        reorder_keys[b] = key_a;
        reorder[a] = slot_b;
        reorder[b] = slot_a;
    }
}

{{ self.signature(kernels::DEM_GATHER_REAL3) }} {
    const uint k = get_global_id(0);
    if (k >= n) return;
    vstore3(vload3(dem_reordering(rebuild) ? reorder[k] : k, src), k, dst);
}

// The velocities and angular velocities in two passes through buffers the renumbering rewrites:
// the xyz into `force_next` (three packed reals), the w lanes (inverse mass or inertia) into
// `reference` (an array of at least n `real`: three `pos` are wider), then joined back in place.
{{ self.signature(kernels::DEM_SPLIT_REAL4) }} {
    const uint k = get_global_id(0);
    if (k >= n || !dem_reordering(rebuild)) return;
    const real4 v = src[reorder[k]];
    vstore3(v.xyz, k, xyz_spare);
    ((__global real*)w_spare)[k] = v.w;
}

{{ self.signature(kernels::DEM_JOIN_REAL4) }} {
    const uint k = get_global_id(0);
    if (k >= n || !dem_reordering(rebuild)) return;
    dst[k] = (real4)(vload3(k, xyz_spare), ((__global const real*)w_spare)[k]);
}

// The positions in two passes through buffers the renumbering's rebuild rewrites: the centres
// into `reference`, the radii into `force_next` (an array of at least n `pos`: three reals are
// at least as wide), then joined back in place.
{{ self.signature(kernels::DEM_GATHER_POSITIONS) }} {
    const uint k = get_global_id(0);
    if (k >= n || !dem_reordering(rebuild)) return;
    const pos4 p = pos_radius[reorder[k]];
    vstore3(p.xyz, k, reference);
    ((__global pos*)radius_spare)[k] = p.w;
}

{{ self.signature(kernels::DEM_JOIN_POSITIONS) }} {
    const uint k = get_global_id(0);
    if (k >= n || !dem_reordering(rebuild)) return;
    pos_radius[k] = (pos4)(vload3(k, reference), ((__global const pos*)radius_spare)[k]);
}

{{ self.signature(kernels::DEM_GATHER_UINT) }} {
    const uint k = get_global_id(0);
    if (k >= n) return;
    dst[k] = src[dem_reordering(rebuild) ? reorder[k] : k];
}
