// Image gradient with the paper's 3x3 masks (§2.1 step 2), whose norm is invariant under
// rotations of 45 degrees; the image border is replicated. CPU twin: `edges::gradient`.

// Twin: gpu::edges::GradientParams (16 bytes).
struct GradientParams {
    width: u32,
    height: u32,
    _pad0: u32,
    _pad1: u32,
}

override CENTRE: f32;
override CORNER: f32;

@group(0) @binding(0) var<uniform> params: GradientParams;
@group(0) @binding(1) var<storage, read> img: array<f32>;
@group(0) @binding(2) var<storage, read_write> gx: array<f32>;
@group(0) @binding(3) var<storage, read_write> gy: array<f32>;

fn at(x: u32, y: u32) -> f32 {
    return img[y * params.width + x];
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let x = id.x;
    let y = id.y;
    if x >= params.width || y >= params.height {
        return;
    }
    let xm = select(x - 1u, 0u, x == 0u);
    let xp = min(x + 1u, params.width - 1u);
    let ym = select(y - 1u, 0u, y == 0u);
    let yp = min(y + 1u, params.height - 1u);
    let dx_c = at(xp, y) - at(xm, y);
    let dx_k = (at(xp, ym) - at(xm, ym)) + (at(xp, yp) - at(xm, yp));
    let dy_c = at(x, yp) - at(x, ym);
    let dy_k = (at(xm, yp) - at(xm, ym)) + (at(xp, yp) - at(xp, ym));
    let k = y * params.width + x;
    gx[k] = CENTRE * dx_c + CORNER * dx_k;
    gy[k] = CENTRE * dy_c + CORNER * dy_k;
}
