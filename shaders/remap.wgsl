// Distortion-free image (§2.4, Alg. 8 and 22-23): every output pixel is taken to the undistorted
// frame (scale and offset of the chosen framing), its radius r' about the distortion centre is
// turned into the distorted radius with the inverse table (r/r-hat sampled at r-hat = 0, 1, 2, ...,
// linearly interpolated), and the input is sampled there, every channel (interpolation 0 bilinear,
// 1 bicubic, 2 Lanczos-3, 3 nearest).
// CPU twin: `correct::remap_cpu`.
//
// This is the body of the kernel. `gpu::remap` puts one of two preludes in front of it, which
// bind the source (binding 1) and the destination (binding 3) and define
// `load_texel(x, y) -> vec4<f32>` (the texel's raw channel values, x and y in range) and
// `store_texel(p, v)`: `remap_textures.wgsl` (textures; IN_SAMPLE u32 or f32, OUT_SAMPLE
// likewise, OUT_FORMAT a storage format) or `remap_buffers.wgsl` (packed 8- or 16-bit RGBA in
// storage buffers, faster on CPU adapters).

alias InSample = IN_SAMPLE;
alias OutSample = OUT_SAMPLE;

// Twin: gpu::remap::RemapParams (48 bytes).
struct RemapParams {
    out_width: u32,
    out_height: u32,
    in_width: u32,
    in_height: u32,
    centre: vec2<f32>,
    out_centre: vec2<f32>,
    scale: f32,
    lut_len: u32,
    interpolation: u32,
    _pad: u32,
}

// Decoding: texel / IN_SCALE is in [0, 1] (1 for float textures).
override IN_SCALE: f32;
// Encoding: value * OUT_SCALE, rounded and clamped when OUT_INTEGER.
override OUT_SCALE: f32;
override OUT_INTEGER: bool;

@group(0) @binding(0) var<uniform> params: RemapParams;
@group(0) @binding(2) var<storage, read> lut: array<f32>;

fn texel(x: i32, y: i32) -> vec4<f32> {
    let xc = clamp(x, 0, i32(params.in_width) - 1);
    let yc = clamp(y, 0, i32(params.in_height) - 1);
    return load_texel(xc, yc) / IN_SCALE;
}

// Cubic convolution weights (Catmull-Rom, a = -0.5).
fn cubic(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
    return vec4<f32>(
        -0.5 * t3 + t2 - 0.5 * t,
        1.5 * t3 - 2.5 * t2 + 1.0,
        -1.5 * t3 + 2.0 * t2 + 0.5 * t,
        0.5 * t3 - 0.5 * t2,
    );
}

fn sinc(x: f32) -> f32 {
    if abs(x) < 1e-6 {
        return 1.0;
    }
    let px = 3.14159265358979 * x;
    return sin(px) / px;
}

fn lanczos3(x: f32) -> f32 {
    if abs(x) >= 3.0 {
        return 0.0;
    }
    return sinc(x) * sinc(x / 3.0);
}

fn sample(s: vec2<f32>) -> vec4<f32> {
    if params.interpolation == 3u {
        // Nearest: floor(s + 1/2), as `correct::nearest` (never a half-to-even round).
        let n = floor(s + vec2<f32>(0.5));
        return texel(i32(n.x), i32(n.y));
    }
    let f = floor(s);
    let t = s - f;
    let x0 = i32(f.x);
    let y0 = i32(f.y);
    if params.interpolation == 1u {
        let wx = cubic(t.x);
        let wy = cubic(t.y);
        var acc = vec4<f32>(0.0);
        for (var j = 0; j < 4; j++) {
            var row = vec4<f32>(0.0);
            for (var i = 0; i < 4; i++) {
                row += wx[i] * texel(x0 - 1 + i, y0 - 1 + j);
            }
            acc += wy[j] * row;
        }
        return acc;
    }
    if params.interpolation == 2u {
        var acc = vec4<f32>(0.0);
        var wsum = 0.0;
        for (var j = -2; j <= 3; j++) {
            let wy = lanczos3(f32(j) - t.y);
            for (var i = -2; i <= 3; i++) {
                let w = wy * lanczos3(f32(i) - t.x);
                acc += w * texel(x0 + i, y0 + j);
                wsum += w;
            }
        }
        return acc / wsum;
    }
    let a = texel(x0, y0);
    let b = texel(x0 + 1, y0);
    let c = texel(x0, y0 + 1);
    let d = texel(x0 + 1, y0 + 1);
    return mix(mix(a, b, t.x), mix(c, d, t.x), t.y);
}

fn encode(v: vec4<f32>) -> vec4<OutSample> {
    let scaled = select(v * OUT_SCALE, round(clamp(v, vec4<f32>(0.0), vec4<f32>(1.0)) * OUT_SCALE), OUT_INTEGER);
    return vec4<OutSample>(scaled);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.out_width || id.y >= params.out_height {
        return;
    }
    let u = vec2<f32>(f32(id.x), f32(id.y));
    let t = params.centre + (u - params.out_centre) * params.scale;
    let dv = t - params.centre;
    let r = length(dv);
    let fi = floor(r);
    let i = u32(fi);
    var value = vec4<f32>(0.0);
    if i + 1u < params.lut_len {
        let w = r - fi;
        let ratio = (1.0 - w) * lut[i] + w * lut[i + 1u];
        let s = params.centre + dv * ratio;
        let inside = s.x >= 0.0 && s.y >= 0.0 && s.x <= f32(params.in_width - 1u) && s.y <= f32(params.in_height - 1u);
        if inside {
            value = sample(s);
        }
    }
    store_texel(id.xy, encode(value));
}
