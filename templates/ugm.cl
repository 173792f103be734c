// Uniform grid method (baseline): a dense {{ ugm_dims[0] }} x {{ ugm_dims[1] }} x {{ ugm_dims[2] }} grid with
// {{ bucket_capacity }} slots per cell, filled with atomic insertion. As the IGM's, every kernel
// returns at once while rebuild[REBUILD_DUE] is 0 (the skin lists stand).
#define UGM_NX {{ ugm_dims[0] }}L
#define UGM_NY {{ ugm_dims[1] }}L
#define UGM_NZ {{ ugm_dims[2] }}L
#define UGM_CELLS {{ ugm_cells }}UL
#define UGM_CAPACITY {{ bucket_capacity }}u

// Cell index in the dense grid, or -1 outside it.
inline long ugm_cell_index(const long x, const long y, const long z) {
    if (x < 0 || y < 0 || z < 0 || x >= UGM_NX || y >= UGM_NY || z >= UGM_NZ) return -1;
    return (z * UGM_NY + y) * UGM_NX + x;
}

{{ self.signature(kernels::UGM_CLEAR_CELLS) }} {
    if (!dem_rebuilding(rebuild)) return;
    // The cells may pass 2^32: a 64-bit stride loop (DEM_FOR_EACH's, with ulong).
    for (ulong c = get_global_id(0); c < UGM_CELLS; c += get_global_size(0)) cell_count[c] = 0;
}

// Registers every particle in its cell; a full cell or a particle outside the grid raises a guard.
{{ self.signature(kernels::UGM_INSERT) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) {
        const pos4 p = pos_radius[i];
        const long c = ugm_cell_index(dem_cell_coord(p.x, cell_size) - origin_x,
                                      dem_cell_coord(p.y, cell_size) - origin_y,
                                      dem_cell_coord(p.z, cell_size) - origin_z);
        if (c < 0) {
            atomic_min(&guards[GUARD_OUT_OF_GRID_PARTICLE], (int)i);
            continue;
        }
        const uint slot = atomic_inc(&cell_count[c]);
        if (slot < UGM_CAPACITY) {
            cell_particles[(ulong)c * UGM_CAPACITY + slot] = i;
        } else {
            atomic_min(&guards[GUARD_BUCKET_OVERFLOW_PARTICLE], (int)i);
            atomic_max(&guards[GUARD_BUCKET_OVERFLOW_COUNT], (int)(slot + 1u));
        }
    }
}

// Narrow phase over the 27 neighbour cells inside the grid, in two passes as the IGM's (count,
// prefix sum, fill): the partners found; the first `limit` go to `list`.
inline uint ugm_visit(const uint i, __global const pos4* pos_radius, const pos cell_size,
                      const pos skin, const long origin_x, const long origin_y,
                      const long origin_z, __global const uint* cell_count,
                      __global const uint* cell_particles, __global uint* list, const uint limit,
                      uint* tested) {
    const pos4 p = pos_radius[i];
    const long cx = dem_cell_coord(p.x, cell_size) - origin_x;
    const long cy = dem_cell_coord(p.y, cell_size) - origin_y;
    const long cz = dem_cell_coord(p.z, cell_size) - origin_z;
    uint found = 0;
    for (int dz = -1; dz <= 1; ++dz) {
        for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
                const long c = ugm_cell_index(cx + dx, cy + dy, cz + dz);
                if (c < 0) continue;
                const uint occupied = min(cell_count[c], UGM_CAPACITY);
                for (uint s = 0; s < occupied; ++s) {
                    const uint j = cell_particles[(ulong)c * UGM_CAPACITY + s];
                    if (j == i) continue;
                    ++*tested;
                    if (dem_within(p, pos_radius[j], skin)) {
                        if (found < limit) list[found] = j;
                        ++found;
                    }
                }
            }
        }
    }
    return found;
}

{{ self.signature(kernels::UGM_NARROW_COUNT) }} {
    __local int group_most;
    if (!dem_rebuilding(rebuild)) return;
    uint most = 0;
    DEM_FOR_EACH(i, n) {
        uint tested = 0;
        const uint found = ugm_visit(i, pos_radius, cell_size, skin, origin_x, origin_y,
                                     origin_z, cell_count, cell_particles, (__global uint*)0, 0u,
                                     &tested);
        dem_finish_count(i, n, found, tested, contact_start, potential_n, guards);
        most = max(most, found);
    }
    dem_note_most_listed(most, &group_most, guards);
}

{{ self.signature(kernels::UGM_NARROW_FILL) }} {
    if (!dem_rebuilding(rebuild)) return;
    if (dem_storage_full(contact_start[n], storage, rebuild, REBUILD_CONTACTS_NEEDED)) return;
    DEM_FOR_EACH(i, n) {
        const uint first = contact_start[i];
        const uint count = contact_start[i + 1u] - first;
        uint tested = 0;
        ugm_visit(i, pos_radius, cell_size, skin, origin_x, origin_y, origin_z, cell_count,
                  cell_particles, contact_ids + first, count, &tested);
        dem_sort_list(contact_ids + first, count);
    }
}
