// DEM solver: Hertz normal contact with restitution-exact viscous damping,{% if friction %} Mindlin
// tangential spring with incremental history and Coulomb cap,{% endif %}{% if rotation %} rotation,{% endif %}{% if rolling %}
// rolling resistance,{% endif %}{% if walls %} walls,{% endif %} gravity, velocity Verlet.
// Absent physics is not generated: this program has {% if !friction %}no tangential history, {% endif %}{% if !rotation %}no angular update, {% endif %}{% if !walls %}no wall code, {% endif %}as the scene needs.

// The solver's arithmetic may contract a*b+c into fma (fewer instructions, as deterministic);
// the contact tests keep the exact arithmetic of the contact search and of the host twins: the
// prelude's dem_within, and the wall geometry below (closest point, overlap, candidates), where
// contraction is off again. The seam tolerance of dem_wall_accept is contracted: it has no
// host twin, and the forces and the diagnostic count share it.
#pragma OPENCL FP_CONTRACT ON

// Pair table: PAIR_STRIDE reals per (material, material) pair, see dem-runtime/src/materials.rs.
#define PAIR_STRIDE 8
#define PAIR_E_STAR 0
#define PAIR_G_STAR 1
#define PAIR_ALPHA_N 2
#define PAIR_GAMMA_T 3
#define PAIR_MU 4
#define PAIR_MU_ROLL 5
// Kind bits of GUARD_UNSTABLE_KIND.
{{ unstable_kinds }}
{% if walls %}#define DEM_WALL_CAPACITY {{ wall_capacity }}u
{% endif %}
typedef struct {
    real3 force;{% if rotation %}
    real3 torque;{% endif %}
} dem_wrench;

// Hertz normal force magnitude (positive = repulsive) with damping alpha * sqrt(m* k) * delta^1/4 * vn,
// k = 4/3 E* sqrt(R*). The total is not clipped at zero: a brief pull at the end of a contact is what
// makes the realised restitution equal the input (see the README).
// sqrt_r_star and sqrt_delta are the square roots of R* and delta (the tangential stiffness
// needs them too).
inline real dem_normal_force(const real delta, const real sqrt_delta, const real vn,
                             const real sqrt_r_star, const real m_star,
                             __global const real* pair) {
    const real k = (real)(4.0 / 3.0) * pair[PAIR_E_STAR] * sqrt_r_star;
    return k * delta * sqrt_delta + pair[PAIR_ALPHA_N] * sqrt(m_star * k) * sqrt(sqrt_delta) * vn;
}

// Force{% if rotation %} and torque{% endif %} on particle 1 from a contact at normal n (unit, from 1 towards the partner) with
// overlap delta. v_half is the velocity of 1's contact point relative to the partner's at the half
// step (it moves the tangential spring: dt v_half is exactly the step's displacement); v_full is
// its estimate at the full step, v_half + dt/2 a of the last forces, which the dampers use, so
// that damping is second order in dt.
// arm is the distance from 1's centre to the contact point.{% if friction %} xi is the tangential
// displacement (the spring) of 1's side, updated by spring_dt v_half (spring_dt = 0 when forces
// are evaluated without a step: at time 0 and after a restart with changed walls). Odd in
// (n, v_half, v_full, xi): the partner's side computes the exact negation.{% endif %}
inline dem_wrench dem_contact(const real3 n, const real delta, const real3 v_half,
                              const real3 v_full, const real arm,
                              const real r_star, const real m_star, __global const real* pair,
                              const real spring_dt{% if friction %}, real3* spring{% endif %}{% if rolling %},
                              const real3 omega_rel{% endif %}) {
    const real vn = dot(v_full, n);
    const real sqrt_delta = sqrt(delta);
    const real sqrt_r_star = sqrt(r_star);
    const real fn = dem_normal_force(delta, sqrt_delta, vn, sqrt_r_star, m_star, pair);
    dem_wrench w;
    w.force = -fn * n;
{% if rotation %}    w.torque = (real3)(0, 0, 0);
{% endif %}{% if friction %}    const real3 vt = v_full - vn * n;
    const real3 vt_half = v_half - dot(v_half, n) * n;
    real3 xi = *spring;
    // Rotate the stored displacement into the current tangent plane, keeping its length.
    const real xi_len2 = dot(xi, xi);
    xi -= dot(xi, n) * n;
    const real xi_proj2 = dot(xi, xi);
    if (xi_proj2 > (real)0) xi *= sqrt(xi_len2 / xi_proj2);
    xi += vt_half * spring_dt;
    const real kt = (real)8 * pair[PAIR_G_STAR] * sqrt_r_star * sqrt_delta;
    const real gamma_t = pair[PAIR_GAMMA_T] * sqrt(kt * m_star);
    real3 ft = -kt * xi - gamma_t * vt;
    const real ft_len2 = dot(ft, ft);
    const real cap = pair[PAIR_MU] * fmax(fn, (real)0);
    if (ft_len2 > cap * cap) {
        // Gross sliding: cap at mu |Fn| and scale the spring back to carry exactly the capped force.
        ft *= cap / sqrt(ft_len2);
        xi = ft * ((real)-1 / kt);
    }
    *spring = xi;
    w.force += ft;
{% if rotation %}    w.torque = cross(arm * n, ft);
{% endif %}{% endif %}{% if rolling %}    const real omega_len = length(omega_rel);
    if (omega_len > (real)0) {
        w.torque -= pair[PAIR_MU_ROLL] * r_star * fmax(fn, (real)0) * (omega_rel / omega_len);
    }
{% endif %}    return w;
}
{% if friction %}
// Tangential springs. Each pair's spring is stored once, for its lower id (the owner), whose
// list entries with higher partner ids (the tail of its sorted list) own consecutive slots from
// spring_start[i]; the entries before them, whose partners own the pairs, find their owner's
// slot in partner_slot, from contact_start[i] - spring_start[i] on (the partner entries of the
// particles before i). The partner's side of a pair is the exact negation of the owner's (dem_contact is
// odd), so the partner reads the owner's spring negated and writes nothing. Two buffers: the
// forces read the current springs (the rebuild word's SPRINGS names the buffer) and the owners
// write the next ones into the other; dem_end_rebuild exchanges them.

// At a rebuild, before the search overwrites the lists: each particle's first spring and the
// partner of each owned spring (in slot order) kept, for the remap. One work item per particle
// (and one for the total).
{{ self.signature(kernels::DEM_SAVE_CONTACTS) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n + 1u) {
        spring_prev_start[i] = spring_start[i];
        if (i == n) continue;
        const uint end = contact_start[i + 1u];
        const uint owned_first = spring_start[i];
        const uint own = end - (spring_start[i + 1u] - owned_first);
        for (uint k = own; k < end; ++k) {
            spring_prev_partner[owned_first + (k - own)] = contact_ids[k];
        }
    }
}

// The first entry of particle i's list (from `first`, before `end`) whose partner is not below
// i: its owned entries start there (a binary search of the sorted list).
inline uint dem_first_above(__global const uint* contact_ids, uint first, uint end, const uint i) {
    while (first < end) {
        const uint mid = first + (end - first) / 2u;
        if (contact_ids[mid] < i) first = mid + 1u;
        else end = mid;
    }
    return first;
}

// At a rebuild, after the search: each particle's owned springs counted, for the prefix sum that
// makes them first springs.
{{ self.signature(kernels::DEM_COUNT_SPRINGS) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) {
        const uint end = contact_start[i + 1u];
        spring_start[i] = end - dem_first_above(contact_ids, contact_start[i], end, i);
        if (i == 0u) spring_start[n] = 0u;
    }
}

// The slot of an entry whose partner does not list it back (lists truncated by a contact
// overflow, which the guards report): no spring, read as zero.
#define DEM_NO_SPRING 0xffffffffu

// At a rebuild, after the springs' prefix sum: the owner's slot of every partner entry, and each
// owned pair's spring carried from the previous owned springs (matching partner ids, both sorted) into the
// buffer the forces read next; new pairs start from zero, ended ones are dropped. When the springs do not
// fit their storage (half the lists', for symmetric lists), or the partner entries do not fit
// theirs (as large), nothing is written and the run freezes as for the lists (CONTACTS_NEEDED:
// the list entries that would hold them, saturated).
{{ self.signature(kernels::DEM_REMAP_SPRINGS) }} {
    if (!dem_rebuilding(rebuild)) return;
    const uint owned_total = spring_start[n];
    const uint larger_half = max(owned_total, contact_start[n] - owned_total);
    if (larger_half > spring_storage) {
        if (get_global_id(0) == 0) {
            rebuild[REBUILD_CONTACTS_NEEDED] =
                larger_half > 0x7fffffffu ? 0xffffffffu : 2u * larger_half;
            rebuild[REBUILD_FROZEN] = 1u;
        }
        return;
    }
    const uint last = rebuild[REBUILD_SPRINGS];
    __global const real* springs_last = last != 0u ? springs_b : springs_a;
    __global real* springs_next = last != 0u ? springs_a : springs_b;
    // The saved lists are in the numbering of the last rebuild: the slots before a renumbering
    // (templates/reorder.cl), when this rebuild follows one.
    const bool renumbered = rebuild[REBUILD_REORDERED] != 0u;
    DEM_FOR_EACH(i, n) {
        const uint first = contact_start[i];
        const uint end = contact_start[i + 1u];
        const uint owned_first = spring_start[i];
        const uint own = end - (spring_start[i + 1u] - owned_first);
        // Entries whose partner j owns the pair: j's slot for i, found in j's owned entries.
        for (uint k = first; k < own; ++k) {
            const uint j = contact_ids[k];
            const uint j_end = contact_start[j + 1u];
            const uint j_own = j_end - (spring_start[j + 1u] - spring_start[j]);
            const uint at = dem_first_above(contact_ids, j_own, j_end, i);
            const bool listed = at < j_end && contact_ids[at] == i;
            partner_slot[k - owned_first] = listed ? spring_start[j] + (at - j_own) : DEM_NO_SPRING;
        }
        const uint i_then = renumbered ? reorder[i] : i;
        for (uint k = own; k < end; ++k) {
            const uint j = contact_ids[k];
            const uint j_then = renumbered ? reorder[j] : j;
            // The pair's owner then (the lower slot then) and its partner; the spring is the
            // owner's orientation, so it changes sign when the renumbering changed the owner.
            const uint owner = min(i_then, j_then);
            const uint partner = max(i_then, j_then);
            const uint p_end = spring_prev_start[owner + 1u];
            const uint p =
                dem_first_above(spring_prev_partner, spring_prev_start[owner], p_end, partner);
            const bool kept = p < p_end && spring_prev_partner[p] == partner;
            const real3 spring = kept ? vload3(p, springs_last) : (real3)(0);
            vstore3(i_then < j_then ? spring : -spring, owned_first + (k - own), springs_next);
        }
    }
}
{% if walls %}
// At a rebuild, before the search overwrites the wall lists: the lists (first entries, elements
// and springs) kept as the previous ones, for the remap. One work item per entry of the storage
// (and per first entry), so that the copy is coalesced.
{{ self.signature(kernels::DEM_SAVE_LIST) }} {
    if (!dem_rebuilding(rebuild)) return;
    const uint entries = cur_start[n];
    DEM_FOR_EACH(g, max(n + 1u, entries)) {
        if (g <= n) prev_start[g] = cur_start[g];
        if (g >= entries) continue;
        prev_ids[g] = cur_ids[g];
        vstore3(vload3(g, cur_hist), g, prev_hist);
    }
}

// At a rebuild, after the wall candidates are written: carries each wall contact's spring from
// the previous list to the new one by matching element ids (both lists sorted); new contacts
// start from zero, ended ones are dropped.
{{ self.signature(kernels::DEM_REMAP_HISTORY) }} {
    if (!dem_rebuilding(rebuild)) return;
    // The saved lists are in the numbering of the last rebuild (templates/reorder.cl).
    const bool renumbered = rebuild[REBUILD_REORDERED] != 0u;
    DEM_FOR_EACH(i, n) {
        const uint i_then = renumbered ? reorder[i] : i;
        uint p = prev_start[i_then];
        const uint p_end = prev_start[i_then + 1u];
        const uint end = cur_start[i + 1u];
        for (uint c = cur_start[i]; c < end; ++c) {
            const uint id = cur_ids[c];
            while (p < p_end && prev_ids[p] < id) ++p;
            const bool kept = p < p_end && prev_ids[p] == id;
            vstore3(kept ? vload3(p, prev_hist) : (real3)(0), c, history);
        }
    }
}
{% endif %}{% endif %}
// Skin lists. The contact search lists the pairs closer than r_i + r_j + skin (and the wall
// elements closer than r + skin); the lists stand while no particle has moved more than
// `trigger` (a little under half the skin) and no wall body more than `trigger` since they were
// built, so that every pair that touches is listed. The drift and the wall motion raise
// the word REBUILD_DUE when one has; every kernel of a rebuild runs only then. REBUILD_COUNT counts the
// rebuilds. A skin of 0 rebuilds every step (`always`).

// At a rebuild: the positions the lists were built from{% if friction %}, and every entry's spring marked as
// possibly non-zero (the forces clear the marks of listed pairs that do not touch){% endif %}.
{{ self.signature(kernels::DEM_MARK_BUILT) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) {
        vstore3(pos_radius[i].xyz, i, reference);
{% if friction %}        touched[i] = 0xffffffffu;
{% endif %}    }
}

// One work item, after the forces: the step counted (STEPS, the steps whose lists were
// complete){% if friction %}, the spring buffers exchanged (the owners wrote the next springs into the
// buffer the current ones were not in; after a rebuild the remap had moved the current ones
// there, so the buffers stay){% endif %}, and after a rebuild the rebuild counted{% if walls %} and the wall offsets the lists were
// built from kept{% endif %}; the word cleared for the next step.
{{ self.signature(kernels::DEM_END_REBUILD) }} {
    if (get_global_id(0) != 0 || dem_frozen(rebuild)) return;
    rebuild[REBUILD_STEPS] += stepping;
{% if friction %}    if (rebuild[REBUILD_DUE] == 0u) rebuild[REBUILD_SPRINGS] ^= 1u;
{% endif %}    if (rebuild[REBUILD_DUE] != 0u) {
        rebuild[REBUILD_COUNT] += 1u;
        rebuild[REBUILD_REORDERED] = 0u;
{% if walls %}        for (uint b = 0; b < n_bodies; ++b) body_reference[b] = body_offset[b];
{% endif %}    }
    rebuild[REBUILD_DUE] = always;
}
#pragma OPENCL FP_CONTRACT OFF
{% if walls %}
// Wall elements: 6 real4 each. [0] = unit normal (xyz) and offset d (w) of the element's plane;
// [1..4] = vertices (xyz); [5] unused. wall_info = (kind, vertex count, body, material);
// kind 0 = half-space n.x >= d, 1 = bounded convex polygon (two-sided), 2 = triangle of a mesh.
#define WALL_PLANE 0u
#define WALL_POLYGON 1u
#define WALL_MESH 2u

// Closest point of the element to p (body displacement already removed from p); on_face tells
// whether it lies inside the face rather than on an edge or a vertex.
inline pos3 dem_wall_closest(const pos3 p, __global const pos4* geom, const uint4 info,
                             bool* on_face) {
    const pos3 nrm = geom[0].xyz;
    const pos dist = dot(nrm, p) - geom[0].w;
    const pos3 on_plane = p - dist * nrm;
    *on_face = true;
    if (info.x == WALL_PLANE) return on_plane;
    // Inside every edge: the face itself.
    const uint nv = info.y;
    bool inside = true;
    for (uint e = 0; e < nv; ++e) {
        const pos3 a = geom[1 + e].xyz;
        const pos3 b = geom[1 + (e + 1) % nv].xyz;
        if (dot(cross(b - a, on_plane - a), nrm) < (pos)0) inside = false;
    }
    if (inside) return on_plane;
    // Otherwise the closest point of the boundary: an edge or a vertex.
    *on_face = false;
    pos3 best = geom[1].xyz;
    pos best_d2 = INFINITY;
    for (uint e = 0; e < nv; ++e) {
        const pos3 a = geom[1 + e].xyz;
        const pos3 b = geom[1 + (e + 1) % nv].xyz;
        const pos3 ab = b - a;
        const pos t = clamp(dot(p - a, ab) / dot(ab, ab), (pos)0, (pos)1);
        const pos3 q = a + t * ab;
        const pos3 d = p - q;
        const pos d2 = dot(d, d);
        if (d2 < best_d2) {
            best_d2 = d2;
            best = q;
        }
    }
    return best;
}

// Overlap of a sphere (centre p, radius r) with an element, the unit normal from the sphere's
// centre towards the contact, and the contact point; false when they do not touch.
inline bool dem_wall_overlap(const pos3 p, const pos r, __global const pos4* geom,
                             const uint4 info, pos* delta, pos3* normal, pos3* point,
                             bool* on_face) {
    if (info.x == WALL_PLANE) {
        const pos dist = dot(geom[0].xyz, p) - geom[0].w;
        *delta = r - dist;
        *normal = -geom[0].xyz;
        *point = p - dist * geom[0].xyz;
        *on_face = true;
        return *delta > (pos)0;
    }
    // Farther from the element's plane than the radius: no contact (the cheap test first).
    if (!(fabs(dot(geom[0].xyz, p) - geom[0].w) < r)) return false;
    *point = dem_wall_closest(p, geom, info, on_face);
    const pos3 d = *point - p;
    const pos dist2 = dot(d, d);
    if (!(dist2 < r * r) || !(dist2 > (pos)0)) return false;
    const pos dist = sqrt(dist2);
    *delta = r - dist;
    *normal = d / dist;
    return true;
}

// Counts element e as a wall candidate when the sphere reaches it (r: the radius plus the skin);
// the first `limit` go to `list`.
inline void dem_wall_candidate(const uint e, const pos3 p, const pos r,
                               __global const pos4* wall_geom, __global const uint4* wall_info,
                               __global uint* list, const uint limit, uint* found) {
    pos delta;
    pos3 normal, point;
    bool on_face;
    if (dem_wall_overlap(p, r, wall_geom + 6 * e, wall_info[e], &delta, &normal, &point, &on_face)) {
        if (*found < limit) list[*found] = e;
        ++*found;
    }
}

// Wall candidates of a particle at a rebuild (the elements within its radius plus the skin), in
// element order: the loose elements (planes, polygons) are all tested;{% if meshes %} mesh triangles only
// from the particle's cell of the mesh's grid, where every triangle is registered in the cells its
// box, widened by the largest radius plus the skin, overlaps.{% else %} this scene has no meshes.{% endif %} Returns how many; the
// first `limit` go to `list`. The wall lists are compact like the particles': a count pass, the
// prefix sum of the counts (the contact search's kernels), a fill pass.
inline uint dem_wall_visit(const pos4 pr, const pos skin, __global const pos4* wall_geom,
                           __global const uint4* wall_info, const uint n_loose,
                           __global const pos4* body_offset{% if meshes %},
                           __global const pos4* mesh_origin_cell, __global const uint4* mesh_dims,
                           __global const uint* mesh_body, const uint n_meshes,
                           __global const uint* mesh_cell_start,
                           __global const uint* mesh_cell_items{% endif %},
                           __global uint* list, const uint limit) {
    const pos reach = pr.w + skin;
    uint found = 0;
    for (uint e = 0; e < n_loose; ++e) {
        dem_wall_candidate(e, pr.xyz - body_offset[wall_info[e].z].xyz, reach, wall_geom, wall_info,
                           list, limit, &found);
    }
{% if meshes %}    for (uint m = 0; m < n_meshes; ++m) {
        const pos3 p = pr.xyz - body_offset[mesh_body[m]].xyz;
        const pos4 oc = mesh_origin_cell[m];
        const uint4 dims = mesh_dims[m];
        const pos3 c = floor((p - oc.xyz) / oc.w);
        if (c.x < (pos)0 || c.y < (pos)0 || c.z < (pos)0 || c.x >= (pos)dims.x
            || c.y >= (pos)dims.y || c.z >= (pos)dims.z) continue;
        const ulong cell = dims.w + ((ulong)c.z * dims.y + (ulong)c.y) * dims.x + (ulong)c.x;
        const uint end = mesh_cell_start[cell + 1];
        for (uint s = mesh_cell_start[cell]; s < end; ++s) {
            dem_wall_candidate(mesh_cell_items[s], p, reach, wall_geom, wall_info, list, limit,
                               &found);
        }
    }
{% endif %}    return found;
}

// Count pass: each particle's wall candidates (at most DEM_WALL_CAPACITY; more raise the guard).
{{ self.signature(kernels::DEM_COUNT_WALL_CONTACTS) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) {
        const uint found = dem_wall_visit(pos_radius[i], skin, wall_geom, wall_info, n_loose,
                                          body_offset{% if meshes %}, mesh_origin_cell, mesh_dims,
                                          mesh_body, n_meshes, mesh_cell_start,
                                          mesh_cell_items{% endif %}, (__global uint*)0, 0u);
        wall_start[i] = min(found, DEM_WALL_CAPACITY);
        if (i == 0u) wall_start[n] = 0u;
        if (found > DEM_WALL_CAPACITY) {
            atomic_min(&guards[GUARD_WALL_OVERFLOW_PARTICLE], (int)i);
            atomic_max(&guards[GUARD_WALL_OVERFLOW_COUNT], (int)found);
        }
    }
}

// Fill pass (after the prefix sum): each particle's candidates at its first entry; when they do
// not fit their storage, nothing is written and the run freezes (WALLS_NEEDED: the entries needed).
{{ self.signature(kernels::DEM_FILL_WALL_CONTACTS) }} {
    if (!dem_rebuilding(rebuild)) return;
    if (dem_storage_full(wall_start[n], storage, rebuild, REBUILD_WALLS_NEEDED)) return;
    DEM_FOR_EACH(i, n) {
        const uint first = wall_start[i];
        dem_wall_visit(pos_radius[i], skin, wall_geom, wall_info, n_loose,
                       body_offset{% if meshes %}, mesh_origin_cell, mesh_dims, mesh_body, n_meshes,
                       mesh_cell_start, mesh_cell_items{% endif %}, wall_ids + first,
                       wall_start[i + 1u] - first);
    }
}

{% if let Some(motion) = wall_motion %}// Moves every wall body by the velocity of the DSL wall motion {{ motion }} at `time` (the middle
// of the step) and stores that velocity, which the wall contacts of this step then see.
{{ self.signature(kernels::DEM_MOVE_WALLS) }} {
    const uint b = get_global_id(0);
    if (b >= n_bodies || dem_frozen(rebuild)) return;
    const real3 v = {{ motion }}(b, time);
    body_velocity[b] = (real4)(v, (real)0);
    body_offset[b].xyz += (pos)dt * dem_to_pos3(v);
    const pos3 moved = body_offset[b].xyz - body_reference[b].xyz;
    if (dot(moved, moved) > trigger * trigger) atomic_or(&rebuild[REBUILD_DUE], 1u);
}{% else %}// Moves every wall body by its prescribed velocity.
{{ self.signature(kernels::DEM_MOVE_WALLS) }} {
    const uint b = get_global_id(0);
    if (b >= n_bodies || dem_frozen(rebuild)) return;
    body_offset[b].xyz += (pos)dt * dem_to_pos3(body_velocity[b].xyz);
    const pos3 moved = body_offset[b].xyz - body_reference[b].xyz;
    if (dot(moved, moved) > trigger * trigger) atomic_or(&rebuild[REBUILD_DUE], 1u);
}{% endif %}
{% endif %}
#pragma OPENCL FP_CONTRACT ON
{% if walls %}
// Overlap of a sphere (centre x, radius r) with the element of its wall-list entry wbase + k
// (dem_wall_overlap with the element's body displacement removed); the element's info too.
inline bool dem_wall_entry_overlap(const pos3 x, const pos r, const ulong wbase, const uint k,
                                   __global const uint* wall_ids, __global const pos4* wall_geom,
                                   __global const uint4* wall_info,
                                   __global const pos4* body_offset, uint4* info, pos* delta,
                                   pos3* normal, pos3* point, bool* on_face) {
    const uint e = wall_ids[wbase + k];
    *info = wall_info[e];
    return dem_wall_overlap(x - body_offset[info->z].xyz, r, wall_geom + 6 * e, *info, delta,
                            normal, point, on_face);
}

// The wall contacts of a sphere (centre x, radius r) among its listed elements (wall_ids from
// wbase, nw of them): the entries k it overlaps, into `accepted` in list order, with their
// overlaps and unit normals (into `deltas` and `normals`); returns how many.{% if friction %} The springs of the listed elements it does not overlap are zeroed (when `wall_history`
// is not null: the forces, not the diagnostic count).{% endif %} Where walls meet (triangles of a mesh, polygons side by side), a
// sphere touches several elements at one place. An edge or vertex contact whose point lies on an
// element the sphere touches with its face is dropped (a seam of a flat or concave surface), and
// contacts at the same point (an edge or vertex shared by elements) count once; a convex edge
// elsewhere stays a contact. Points are compared in world coordinates within a tolerance of the
// radius and the precision.
inline uint dem_wall_accept(const pos3 x, const pos r, const ulong wbase, const uint nw,
                            __global const uint* wall_ids, __global const pos4* wall_geom,
                            __global const uint4* wall_info, __global const pos4* body_offset{% if friction %},
                            __global real* wall_history{% endif %}, uint* accepted, real* deltas,
                            real3* normals) {
    uint faces[DEM_WALL_CAPACITY];
    uint n_faces = 0;
    for (uint k = 0; k < nw; ++k) {
        uint4 info;
        pos delta;
        pos3 nrm, point;
        bool on_face;
        if (dem_wall_entry_overlap(x, r, wbase, k, wall_ids, wall_geom, wall_info, body_offset,
                                   &info, &delta, &nrm, &point, &on_face) && on_face) {
            faces[n_faces++] = wall_ids[wbase + k];
        }
    }
    const pos scale = fmax(fabs(x.x), fmax(fabs(x.y), fabs(x.z))) + r;
    const pos tol = (pos)1e-6 * r + (pos)16 * POS_EPSILON * scale;
    pos3 points[DEM_WALL_CAPACITY];
    uint n_points = 0;
    for (uint k = 0; k < nw; ++k) {
        uint4 info;
        pos delta;
        pos3 nrm, point;
        bool on_face;
        if (!dem_wall_entry_overlap(x, r, wbase, k, wall_ids, wall_geom, wall_info, body_offset,
                                    &info, &delta, &nrm, &point, &on_face)) {
{% if friction %}            if (wall_history) vstore3((real3)(0), wbase + k, wall_history);
{% endif %}            continue;
        }
        const pos3 world = point + body_offset[info.z].xyz;
        bool skip = false;
        if (!on_face) {
            for (uint b = 0; b < n_faces && !skip; ++b) {
                const uint4 fi = wall_info[faces[b]];
                const pos3 q = world - body_offset[fi.z].xyz;
                bool face_flag;
                const pos3 d = dem_wall_closest(q, wall_geom + 6 * faces[b], fi, &face_flag) - q;
                skip = dot(d, d) < tol * tol;
            }
        }
        for (uint b = 0; b < n_points && !skip; ++b) {
            const pos3 d = points[b] - world;
            skip = dot(d, d) < tol * tol;
        }
        if (skip) continue;
        accepted[n_points] = k;
        deltas[n_points] = (real)delta;
        normals[n_points] = dem_to_real3(nrm);
        points[n_points++] = world;
    }
    return n_points;
}
{% endif %}
// Between steps, for a run over ranks: particle states copied whole between the state arrays
// and the compact rows of a set of particles (its k-th particle at slot slots[k]), and the set's
// largest displacement and speed.
{{ self.signature(kernels::DEM_SELECT_STATES) }} {
    const uint k = get_global_id(0);
    if (k >= count) return;
    const uint i = slots[k];
    set_pos[k] = pos_radius[i];
    set_vel[k] = vel_inv_mass[i];
    set_force[k] = (real4)(vload3(i, force_prev), (real)0);
{% if rotation %}    set_omega[k] = omega_inv_inertia[i];
    set_torque[k] = (real4)(vload3(i, torque_prev), (real)0);
{% endif %}}

{{ self.signature(kernels::DEM_SCATTER_STATES) }} {
    const uint k = get_global_id(0);
    if (k >= count) return;
    const uint i = slots[k];
    pos_radius[i] = (pos4)(set_pos[k].xyz, pos_radius[i].w);
    vel_inv_mass[i] = (real4)(set_vel[k].xyz, vel_inv_mass[i].w);
    vstore3(set_force[k].xyz, i, force_prev);
{% if rotation %}    omega_inv_inertia[i] = (real4)(set_omega[k].xyz, omega_inv_inertia[i].w);
    vstore3(set_torque[k].xyz, i, torque_prev);
{% endif %}}

// A non-negative value as a float no smaller than it: the bits of such floats order as uints.
#define DEM_FLOAT_UP(type, x) (((type)(float)(x) < (x)) ? nextafter((float)(x), INFINITY) : (float)(x))

{{ self.signature(kernels::DEM_SET_MOTION) }} {
    float farthest = 0.0f;
    float fastest = 0.0f;
    DEM_FOR_EACH(k, count) {
        const uint i = slots[k];
        const pos d = length(pos_radius[i].xyz - origins[k].xyz);
        const real s = length(vel_inv_mass[i].xyz);
        farthest = fmax(farthest, DEM_FLOAT_UP(pos, d));
        fastest = fmax(fastest, DEM_FLOAT_UP(real, s));
    }
    // Only values above what is there already: few atomics on the two words.
    if (as_uint(farthest) > motion[0]) atomic_max((volatile __global uint*)&motion[0], as_uint(farthest));
    if (as_uint(fastest) > motion[1]) atomic_max((volatile __global uint*)&motion[1], as_uint(fastest));
}

// A diagnostic read back on request, not part of a step: per particle, the listed partners it
// touches (the search's exact test, as the forces select them){% if walls %} and its wall contacts (as the
// forces count them: seams and shared points once){% endif %}.
{{ self.signature(kernels::DEM_COUNT_CONTACTS) }} {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const pos4 pr = pos_radius[i];
    uint touching = 0;
    const uint end = contact_start[i + 1u];
    for (uint k = contact_start[i]; k < end; ++k) {
        if (dem_within(pr, pos_radius[contact_ids[k]], (pos)0)) ++touching;
    }
    particle_contacts[i] = touching;
{% if walls %}    uint accepted[DEM_WALL_CAPACITY];
    real deltas[DEM_WALL_CAPACITY];
    real3 normals[DEM_WALL_CAPACITY];
    wall_contacts[i] = dem_wall_accept(pr.xyz, pr.w, wall_start[i], wall_start[i + 1u] - wall_start[i],
                                       wall_ids, wall_geom, wall_info, body_offset{% if friction %},
                                       (__global real*)0{% endif %}, accepted, deltas, normals);
{% endif %}}

// Raises the stability guards of particle i at `step` for the kinds in `kind` (UNSTABLE_*, none:
// nothing): the particle, the step, the kinds and each kind's first step, and, where the forces
// are finite, the overlap (a fraction of the radius) and the speed (from its square) that raised
// them. Shared by the pair and the wall forces kernels.
inline void dem_raise_unstable(__global int* guards, const uint i, const uint step, const int kind,
                               const bool finite, const real overlap, const real speed2) {
    if (kind == 0) return;
    const int at = (int)min(step, (uint)INT_MAX);
    const int overlaps = UNSTABLE_PARTICLE_OVERLAP | UNSTABLE_WALL_OVERLAP;
    atomic_min(&guards[GUARD_UNSTABLE_PARTICLE], (int)i);
    atomic_min(&guards[GUARD_UNSTABLE_STEP], at);
    atomic_or(&guards[GUARD_UNSTABLE_KIND], kind);
    if (kind & UNSTABLE_NON_FINITE) atomic_min(&guards[GUARD_UNSTABLE_NON_FINITE_STEP], at);
    if (kind & overlaps) atomic_min(&guards[GUARD_UNSTABLE_OVERLAP_STEP], at);
    if (kind & UNSTABLE_SPEED) atomic_min(&guards[GUARD_UNSTABLE_SPEED_STEP], at);
    if (finite && (kind & overlaps)) {
        atomic_max(&guards[GUARD_UNSTABLE_OVERLAP_PERMILLE],
                   convert_int_sat(overlap * (real)1000)); // saturating: (real)INT_MAX rounds up in f32
    }
    if (finite && (kind & UNSTABLE_SPEED)) {
        atomic_max(&guards[GUARD_UNSTABLE_SPEED_BITS], as_int((float)sqrt(speed2)));
    }
}

{# The pieces the forces kernels share, so that the pair and the wall kernels compute alike: the
    particle of a work item (every particle, or a set's slots), and its state with the dampers'
    full-step velocity estimates. -#}
{% macro work_item(of_set) %}{% if of_set %}    const uint row = get_global_id(0);
    if (row >= count) return;
    const uint i = slots[row];
{% else %}    const uint i = get_global_id(0);
    if (i >= n) return;
{% endif %}{% endmacro -%}
{% macro particle_state() %}    const pos4 pr = pos_radius[i];
    const real4 vm = vel_inv_mass[i];
    const pos3 x = pr.xyz;
    const real r = (real)pr.w;
    const real3 v = vm.xyz;
    const real m = (real)1 / vm.w;
    const real half_dt = (real)0.5 * dt;
    const real3 v_full = v + (half_dt * vm.w) * vload3(i, force_prev);
{% if rotation %}    const real4 wi = omega_inv_inertia[i];
    const real3 w = wi.xyz;
    const real3 w_full = w + (half_dt * wi.w) * vload3(i, torque_prev);
{% endif %}    const uint mat = material[i];
{% endmacro -%}
{% for (decl, of_set) in self.forces_kernels() %}{% if of_set %}
// The same on the particles of a set (a run over ranks evaluates its boundary first): one body
// of source for both kernels, so that they compute alike.
{% else %}// Force{% if rotation %} and torque{% endif %} on every particle: gravity plus its contacts with other particles (each particle
// sums its own list: no atomics, deterministic){% if walls %}; dem_wall_forces adds the wall contacts after it{% endif %}.
{% endif %}{{ self.signature(*decl) }} {
{% call work_item(of_set) %}{% endcall %}    if (dem_frozen(rebuild)) {
        // The host exchanges the force buffers after every evaluation: while the run is frozen
        // both keep the last forces.
        vstore3(vload3(i, force_prev), i, force);
{% if rotation %}        vstore3(vload3(i, torque_prev), i, torque);
{% endif %}        return;
    }
{% call particle_state() %}{% endcall %}    real3 f = m * (real3)(gx, gy, gz);
{% if let Some(force) = body_force %}    // The DSL body force at the full-step velocity estimate and the time of these positions.
    f += {{ force }}(dem_to_real3(x), v_full, m, r, time);
{% endif %}    // Largest overlap of this particle as a fraction of the smaller radius of each contact.
    real worst_overlap = (real)0;
{% if rotation %}    real3 t = (real3)(0, 0, 0);
{% endif %}    const uint first = contact_start[i];
    const uint end = contact_start[i + 1u];
{% if friction %}    // The current springs, and the buffer the owners write the next ones to: after a rebuild
    // the remap has put the current ones in the other buffer.
    const uint springs_in = rebuild[REBUILD_SPRINGS] ^ (rebuild[REBUILD_DUE] != 0u ? 1u : 0u);
    __global const real* springs_last = springs_in != 0u ? springs_b : springs_a;
    __global real* springs_next = springs_in != 0u ? springs_a : springs_b;
    // Bit 2o + b: owned spring o's in buffer b may be non-zero (springs past the 16th have no
    // bits and are zeroed whenever they do not touch).
    uint marks = touched[i];
    // Owned entries from `own` on take consecutive slots from owned_first; the entries before
    // find theirs in partner_slot, from k - owned_first.
    const uint owned_first = spring_start[i];
    const uint own = end - (spring_start[i + 1u] - owned_first);
{% endif %}    for (uint k = first; k < end; ++k) {
        const uint j = contact_ids[k];
        const pos4 prj = pos_radius[j];
        // A listed pair that does not touch (the search's exact test) carries no force, and its
        // spring starts from zero when it touches again.
        const bool touching = dem_within(pr, prj, (pos)0);
        const real3 d = dem_rel(prj.xyz, x);
        const real rj = (real)prj.w;
        const real dist = touching ? length(d) : (real)0;
        const real delta = dem_overlap(pr, prj, dist);
{% if friction %}        // The rank of an owned entry among the owned ones: its slot's offset and its marks.
        const bool owner = k >= own;
        const uint rank = k - own;
        const uint bit = owner && rank < 16u ? 1u << (2u * rank + (springs_in ^ 1u)) : 0u;
{% endif %}        if (!touching || !(delta > (real)0) || !(dist > (real)0)) {
{% if friction %}            // Written only while it may be non-zero: a pair apart stays zero without a store.
            if (owner && (bit == 0u || (marks & bit) != 0u)) {
                vstore3((real3)(0), owned_first + rank, springs_next);
            }
            marks &= ~bit;
{% endif %}            continue;
        }
{% if friction %}        marks |= bit;
        const uint slot = owner ? owned_first + rank : partner_slot[k - owned_first];
        // The partner's side of the owner's spring: its exact negation.
        real3 spring = slot != DEM_NO_SPRING ? vload3(slot, springs_last) : (real3)(0);
        if (!owner) spring = -spring;
{% endif %}        // The partner's state is gathered only for a contact.
        const real4 vmj = vel_inv_mass[j];
        const real3 nrm = d * ((real)1 / dist);
        worst_overlap = fmax(worst_overlap, delta / fmin(r, rj));
        const real3 vj_full = vmj.xyz + (half_dt * vmj.w) * vload3(j, force_prev);
{% if rotation %}        const real4 wmj = omega_inv_inertia[j];
        const real3 wj = wmj.xyz;
        const real3 wj_full = wj + (half_dt * wmj.w) * vload3(j, torque_prev);
        // Contact-point velocities: i's at +r n, j's at -r_j n. Written so that j's thread computes
        // exactly the negated value: the pair's forces cancel to the last bit.
        const real3 v_half = (v + cross(w, r * nrm)) - (vmj.xyz - cross(wj, rj * nrm));
        const real3 v_rel_full =
            (v_full + cross(w_full, r * nrm)) - (vj_full - cross(wj_full, rj * nrm));
{% else %}        const real3 v_half = v - vmj.xyz;
        const real3 v_rel_full = v_full - vj_full;
{% endif %}
        const real m_star = (real)1 / (vm.w + vmj.w);
        const real r_star = r * rj / (r + rj);
        const dem_wrench c = dem_contact(nrm, delta, v_half, v_rel_full, r, r_star, m_star,
                                         pair_table + PAIR_STRIDE * (mat * n_materials + material[j]), spring_dt{% if friction %},
                                         &spring{% endif %}{% if rolling %}, w_full - wj_full{% endif %});
{% if friction %}        if (owner) vstore3(spring, slot, springs_next);
{% endif %}        f += c.force;
{% if rotation %}        t += c.torque;
{% endif %}    }
    // Stability guards: a non-finite state, an overlap beyond max_overlap or a speed beyond
    // max_speed (kinetic energy the scene cannot supply) stops the run at the next check, naming
    // the particle, the step and the quantity (kind bits UNSTABLE_*).
    const bool finite = isfinite(x.x) && isfinite(x.y) && isfinite(x.z) && isfinite(v.x)
        && isfinite(v.y) && isfinite(v.z) && isfinite(f.x) && isfinite(f.y) && isfinite(f.z){% if rotation %}
        && isfinite(w.x) && isfinite(w.y) && isfinite(w.z) && isfinite(t.x) && isfinite(t.y)
        && isfinite(t.z){% endif %};
    const real speed2 = dot(v, v);
    const int kind = (finite ? 0 : UNSTABLE_NON_FINITE)
        | (worst_overlap > max_overlap ? UNSTABLE_PARTICLE_OVERLAP : 0)
        | (speed2 > max_speed * max_speed ? UNSTABLE_SPEED : 0);
    dem_raise_unstable(guards, i, step, kind, finite, worst_overlap, speed2);
    vstore3(f, i, force);
{% if rotation %}    vstore3(t, i, torque);
{% endif %}{% if friction %}    touched[i] = marks;
{% endif %}}
{% endfor %}
{% if walls %}{% for (decl, of_set) in self.wall_forces_kernels() %}{% if of_set %}
// The same on the particles of a set, after dem_forces_of_set on it.
{% else %}// Wall forces{% if rotation %} and torques{% endif %}, after dem_forces: each particle's wall contacts added to the forces of its
// pairs in the order of its wall list, so that the sums are those of one loop (gravity, the pairs
// in list order, the walls), with the wall guards. Returns at once for a particle without wall
// candidates, and while the run is frozen (dem_forces kept the last forces).
{% endif %}{{ self.signature(*decl) }} {
{% call work_item(of_set) %}{% endcall %}    if (dem_frozen(rebuild)) return;
    const ulong wbase = wall_start[i];
    const uint nw = wall_start[i + 1u] - wall_start[i];
    if (nw == 0u) return;
{% call particle_state() %}{% endcall %}    real3 f = vload3(i, force);
{% if rotation %}    real3 t = vload3(i, torque);
{% endif %}    real worst_wall_overlap = (real)0;
    uint accepted[DEM_WALL_CAPACITY];
    real deltas[DEM_WALL_CAPACITY];
    real3 normals[DEM_WALL_CAPACITY];
    const uint n_accepted = dem_wall_accept(x, pr.w, wbase, nw, wall_ids, wall_geom, wall_info,
                                            body_offset{% if friction %}, wall_history{% endif %}, accepted,
                                            deltas, normals);
    if (n_accepted == 0u) return;
    for (uint a = 0; a < n_accepted; ++a) {
        const uint k = accepted[a];
        const uint4 info = wall_info[wall_ids[wbase + k]];
        const real delta = deltas[a];
        const real3 nrm = normals[a];
        worst_wall_overlap = fmax(worst_wall_overlap, delta / r);
{% if friction %}        real3 spring = vload3(wbase + k, wall_history);
{% endif %}
        const real3 v_wall = body_velocity[info.z].xyz;
{% if rotation %}        const real3 v_half = (v + cross(w, r * nrm)) - v_wall;
        const real3 v_rel_full = (v_full + cross(w_full, r * nrm)) - v_wall;
{% else %}        const real3 v_half = v - v_wall;
        const real3 v_rel_full = v_full - v_wall;
{% endif %}        const dem_wrench c = dem_contact(nrm, delta, v_half, v_rel_full, r, r, m,
                                         wall_pair_table + PAIR_STRIDE * (mat * n_wall_materials + info.w), spring_dt{% if friction %},
                                         &spring{% endif %}{% if rolling %}, w_full{% endif %});
{% if friction %}        vstore3(spring, wbase + k, wall_history);
{% endif %}        f += c.force;
{% if rotation %}        t += c.torque;
{% endif %}    }
    // The wall guards (dem_forces has checked the particle's state, its pairs and its speed).
    const bool finite = isfinite(f.x) && isfinite(f.y) && isfinite(f.z){% if rotation %}
        && isfinite(t.x) && isfinite(t.y) && isfinite(t.z){% endif %};
    const int kind = (finite ? 0 : UNSTABLE_NON_FINITE)
        | (worst_wall_overlap > max_overlap ? UNSTABLE_WALL_OVERLAP : 0);
    dem_raise_unstable(guards, i, step, kind, finite, worst_wall_overlap, (real)0);
    vstore3(f, i, force);
{% if rotation %}    vstore3(t, i, torque);
{% endif %}}
{% endfor %}{% endif %}// Velocity Verlet's half kick of particle i: v += dt/2 a{% if rotation %}, w += dt/2 T/I{% endif %}, with the forces at its positions.
inline void dem_half_kick(const uint i, const real dt, __global real4* vel_inv_mass,
                          __global const real* force{% if rotation %},
                          __global real4* omega_inv_inertia, __global const real* torque{% endif %}) {
    real4 vm = vel_inv_mass[i];
    vm.xyz += ((real)0.5 * dt * vm.w) * vload3(i, force);
    vel_inv_mass[i] = vm;
{% if rotation %}    real4 wi = omega_inv_inertia[i];
    wi.xyz += ((real)0.5 * dt * wi.w) * vload3(i, torque);
    omega_inv_inertia[i] = wi;
{% endif %}}

// Velocity Verlet's drift of particle i: x += dt v; the skin lists' rebuild raised when the
// particle has moved more than `trigger` since they were built.
inline void dem_drift(const uint i, const real dt, __global pos4* pos_radius,
                      __global const real4* vel_inv_mass, __global const pos* reference,
                      const pos trigger, __global uint* rebuild) {
    pos4 pr = pos_radius[i];
    pr.xyz += (pos)dt * dem_to_pos3(vel_inv_mass[i].xyz);
    pos_radius[i] = pr;
    const pos3 moved = pr.xyz - vload3(i, reference);
    if (dot(moved, moved) > trigger * trigger) atomic_or(&rebuild[REBUILD_DUE], 1u);
}

// Velocity Verlet, first half: the half kick and the drift.
{{ self.signature(kernels::DEM_KICK_DRIFT) }} {
    const uint i = get_global_id(0);
    if (i >= n || dem_frozen(rebuild)) return;
    dem_half_kick(i, dt, vel_inv_mass, force{% if rotation %}, omega_inv_inertia, torque{% endif %});
    dem_drift(i, dt, pos_radius, vel_inv_mass, reference, trigger, rebuild);
}

// Between two steps that `run` enqueues: the last half kick of the first and the half kick and
// drift of the second in one pass, with the same arithmetic as dem_kick then dem_kick_drift.
{{ self.signature(kernels::DEM_KICK_KICK_DRIFT) }} {
    const uint i = get_global_id(0);
    if (i >= n || dem_frozen(rebuild)) return;
    dem_half_kick(i, dt, vel_inv_mass, force{% if rotation %}, omega_inv_inertia, torque{% endif %});
    dem_half_kick(i, dt, vel_inv_mass, force{% if rotation %}, omega_inv_inertia, torque{% endif %});
    dem_drift(i, dt, pos_radius, vel_inv_mass, reference, trigger, rebuild);
}

// Velocity Verlet, second half: v += dt/2 a with the forces at the new positions.
{{ self.signature(kernels::DEM_KICK) }} {
    const uint i = get_global_id(0);
    if (i >= n || dem_frozen(rebuild)) return;
    dem_half_kick(i, dt, vel_inv_mass, force{% if rotation %}, omega_inv_inertia, torque{% endif %});
}