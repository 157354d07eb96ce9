// Improved Hough transform, line candidates: the cells of a chunk's interior that score above
// the minimum and are local maxima among their 8 neighbours (across the 0/180 degree seam the
// neighbour is the mirrored distance cell). Ties go to the cell that comes first in (angle,
// distance) order. Candidates are appended in any order; the CPU sorts them.
// CPU twin: `hough::peaks_chunk`.

// Twin: hough::ChunkInfo (32 bytes).
struct ChunkInfo {
    first_angle: u32,
    angles: u32,
    columns: u32,
    acc_offset: u32,
    point_offset: u32,
    point_count: u32,
    _pad1: u32,
    _pad2: u32,
}

// Twin: gpu::hough::PeakParams (16 bytes).
struct PeakParams {
    angle_cells: u32,
    distance_cells: u32,
    centre_cell: u32,
    min_score: u32,
}

// Twin: hough::Candidate (16 bytes).
struct Candidate {
    chunk: u32,
    angle: u32,
    distance: u32,
    score: u32,
}

@group(0) @binding(0) var<uniform> params: PeakParams;
@group(0) @binding(1) var<storage, read> chunks: array<ChunkInfo>;
@group(0) @binding(2) var<storage, read> acc: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<Candidate>;
@group(0) @binding(4) var<storage, read_write> counter: atomic<u32>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
    @builtin(num_workgroups) nw: vec3<u32>,
) {
    let chunk_index = wg.z;
    let chunk = chunks[chunk_index];
    let d_cells = params.distance_cells;
    let linear = (wg.y * nw.x + wg.x) * 256u + li;
    if linear >= chunk.angles * d_cells {
        return;
    }
    let column = 1u + linear / d_cells;
    let d = linear % d_cells;
    let base = chunk.acc_offset;
    let v = acc[base + column * d_cells + d];
    if v <= params.min_score {
        return;
    }
    let a_cells = params.angle_cells;
    let la = (chunk.first_angle + column - 1u) % a_cells;
    for (var dc = -1; dc <= 1; dc++) {
        for (var dd = -1; dd <= 1; dd++) {
            if dc == 0 && dd == 0 {
                continue;
            }
            let wrapped = (dc == -1 && la == 0u) || (dc == 1 && la == a_cells - 1u);
            var d2 = i32(d) + dd;
            if wrapped {
                d2 = 2 * i32(params.centre_cell) - d2;
            }
            var n = 0u;
            if d2 >= 0 && d2 < i32(d_cells) {
                n = acc[base + u32(i32(column) + dc) * d_cells + u32(d2)];
            }
            // Neighbour's true angle index, for the tie rule.
            var la2 = la;
            if dc == -1 {
                la2 = select(la - 1u, a_cells - 1u, la == 0u);
            } else if dc == 1 {
                la2 = select(la + 1u, 0u, la == a_cells - 1u);
            }
            let earlier = la2 < la || (la2 == la && u32(d2) < d);
            if earlier {
                if !(v > n) {
                    return;
                }
            } else if !(v >= n) {
                return;
            }
        }
    }
    let slot = atomicAdd(&counter, 1u);
    if slot < arrayLength(&out) {
        out[slot] = Candidate(chunk_index, la, d, v);
    }
}
