// Uniform grid method (baseline): a dense {{ ugm_dims[0] }} x {{ ugm_dims[1] }} x {{ ugm_dims[2] }} grid with
// {{ bucket_capacity }} slots per cell, filled with atomic insertion. As the IGM's, every kernel
// returns at once while rebuild[0] is 0 (the skin lists stand).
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
    if (rebuild[0] == 0u) return;
    const ulong c = get_global_id(0);
    if (c >= UGM_CELLS) return;
    cell_count[c] = 0;
}

// Registers every particle in its cell; a full cell or a particle outside the grid raises a guard.
{{ self.signature(kernels::UGM_INSERT) }} {
    if (rebuild[0] == 0u) return;
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real4 p = pos_radius[i];
    const long c = ugm_cell_index(dem_cell_coord(p.x, cell_size) - origin_x,
                                  dem_cell_coord(p.y, cell_size) - origin_y,
                                  dem_cell_coord(p.z, cell_size) - origin_z);
    if (c < 0) {
        atomic_min(&guards[GUARD_OUT_OF_GRID_PARTICLE], (int)i);
        return;
    }
    const uint slot = atomic_inc(&cell_count[c]);
    if (slot < UGM_CAPACITY) {
        cell_particles[(ulong)c * UGM_CAPACITY + slot] = i;
    } else {
        atomic_min(&guards[GUARD_BUCKET_OVERFLOW_PARTICLE], (int)i);
        atomic_max(&guards[GUARD_BUCKET_OVERFLOW_COUNT], (int)(slot + 1u));
    }
}

// Narrow phase over the 27 neighbour cells inside the grid.
{{ self.signature(kernels::UGM_NARROW_PHASE) }} {
    if (rebuild[0] == 0u) return;
    const uint i = get_global_id(0);
    if (i >= n) return;
    const real4 p = pos_radius[i];
    const long cx = dem_cell_coord(p.x, cell_size) - origin_x;
    const long cy = dem_cell_coord(p.y, cell_size) - origin_y;
    const long cz = dem_cell_coord(p.z, cell_size) - origin_z;
    __global uint* list = contact_ids + (ulong)i * DEM_CONTACT_CAPACITY;
    uint found = 0;
    uint tested = 0;
    for (int dz = -1; dz <= 1; ++dz) {
        for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
                const long c = ugm_cell_index(cx + dx, cy + dy, cz + dz);
                if (c < 0) continue;
                const uint occupied = min(cell_count[c], UGM_CAPACITY);
                for (uint s = 0; s < occupied; ++s) {
                    const uint j = cell_particles[(ulong)c * UGM_CAPACITY + s];
                    if (j == i) continue;
                    ++tested;
                    if (dem_within(p, pos_radius[j], skin)) {
                        if (found < DEM_CONTACT_CAPACITY) list[found] = j;
                        ++found;
                    }
                }
            }
        }
    }
    dem_finish_contact_list(i, found, tested, list, contact_n, potential_n, guards);
}
