// Recursive Gaussian filter (Alvarez & Mazorra, ref. [6] of the paper; §2.1 step 1).
// Each pass is a causal then an anti-causal first-order recursion with pole `lambda`; the
// boundary value assumes the signal continues as a constant. The gain of all passes is applied
// once at the end. One invocation filters one row (`rows`) or one column (`cols`) in place.
// CPU twin: `edges::RecursiveGaussian::filter_line`.

// Twin: gpu::edges::GaussParams (32 bytes).
struct GaussParams {
    width: u32,
    height: u32,
    iterations: u32,
    _pad0: u32,
    lambda: f32,
    boundary: f32,
    gain: f32,
    _pad1: f32,
}

@group(0) @binding(0) var<uniform> params: GaussParams;
@group(0) @binding(1) var<storage, read_write> img: array<f32>;

fn filter_line(start: u32, len: u32, stride: u32) {
    let l = params.lambda;
    let last = start + (len - 1u) * stride;
    for (var it = 0u; it < params.iterations; it++) {
        img[start] = img[start] * params.boundary;
        var prev = img[start];
        for (var i = 1u; i < len; i++) {
            let k = start + i * stride;
            prev = img[k] + l * prev;
            img[k] = prev;
        }
        img[last] = img[last] * params.boundary;
        prev = img[last];
        for (var i = len - 1u; i > 0u; i--) {
            let k = start + (i - 1u) * stride;
            prev = img[k] + l * prev;
            img[k] = prev;
        }
    }
    for (var i = 0u; i < len; i++) {
        let k = start + i * stride;
        img[k] = img[k] * params.gain;
    }
}

@compute @workgroup_size(64)
fn rows(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.height {
        return;
    }
    filter_line(id.x * params.width, params.width, 1u);
}

@compute @workgroup_size(64)
fn cols(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width {
        return;
    }
    filter_line(id.x, params.height, params.width);
}
