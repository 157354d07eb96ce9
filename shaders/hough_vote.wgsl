// Improved Hough transform, voting (Alg. 11-12): every edge point, already corrected by the
// model of its distortion slice, votes for the lines whose angle is within the window around its
// own orientation and which pass within DISTANCE_WINDOW cells of its own distance cell. The
// weight of a vote is read, in fixed point, from a table indexed by the angle offset and the
// distance-cell offset, so the sums are integers and do not depend on the order of the atomic
// additions. CPU twin: `hough::vote_chunk`.
//
// A chunk is one slice's accumulator for a range of angles plus one halo column on each side:
// column c holds angle (first_angle - 1 + c) mod angle_cells.

// Twin: hough::VotePoint (16 bytes).
struct VotePoint {
    x: f32,
    y: f32,
    angle: u32,
    _pad: u32,
}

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

// Twin: gpu::hough::VoteParams (32 bytes).
struct VoteParams {
    angle_cells: u32,
    window: u32,
    distance_cells: u32,
    centre_cell: u32,
    points: u32,
    weight_row: u32,
    inv_resolution: f32,
    _pad: u32,
}

override DISTANCE_WINDOW: i32;

@group(0) @binding(0) var<uniform> params: VoteParams;
@group(0) @binding(1) var<storage, read> points: array<VotePoint>;
@group(0) @binding(2) var<storage, read> chunks: array<ChunkInfo>;
@group(0) @binding(3) var<storage, read> trig: array<vec2<f32>>;
@group(0) @binding(4) var<storage, read> weights: array<u32>;
@group(0) @binding(5) var<storage, read_write> acc: array<atomic<u32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let chunk = chunks[id.y];
    if id.x >= chunk.point_count {
        return;
    }
    let p = points[chunk.point_offset + id.x];
    let a_cells = params.angle_cells;
    let d_cells = i32(params.distance_cells);
    let first_column_angle = (chunk.first_angle + a_cells - 1u) % a_cells;
    for (var k = 0u; k <= 2u * params.window; k++) {
        let la = (p.angle + a_cells - params.window + k) % a_cells;
        let column = (la + a_cells - first_column_angle) % a_cells;
        if column >= chunk.columns {
            continue;
        }
        let cs = trig[la];
        let rho = fma(p.x, cs.x, p.y * cs.y) * params.inv_resolution;
        let rb = round(rho);
        for (var nd = -DISTANCE_WINDOW; nd <= DISTANCE_WINDOW; nd++) {
            let cell = rb + f32(nd);
            let d = i32(cell) + i32(params.centre_cell);
            if d < 0 || d >= d_cells {
                continue;
            }
            let off = select(params.window - k, k - params.window, k >= params.window);
            let w = weights[off * params.weight_row + u32(abs(nd))];
            // With a chunk covering every angle, the first two angles also have a halo copy.
            for (var c = column; c < chunk.columns; c += a_cells) {
                atomicAdd(&acc[chunk.acc_offset + c * params.distance_cells + u32(d)], w);
            }
        }
    }
}
