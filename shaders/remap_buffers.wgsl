// Prelude of `remap.wgsl` for images in storage buffers: interleaved RGBA, rows without
// padding, little-endian words. WORDS = 1: 8-bit channels, one word per pixel (R in the low
// byte); WORDS = 2: 16-bit channels, two words per pixel (R | G << 16, B | A << 16). Used for
// images read from and back to the CPU: on CPU adapters (lavapipe) plain loads and stores are
// several times faster than texel fetches and storage-texture writes. The values are the same
// integers as through textures, so both preludes give the same output bit for bit.

override WORDS: u32;

@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(3) var<storage, read_write> dst: array<u32>;

fn load_texel(x: i32, y: i32) -> vec4<f32> {
    let i = u32(y) * params.in_width + u32(x);
    if WORDS == 1u {
        let w = src[i];
        return vec4<f32>(f32(w & 0xffu), f32((w >> 8u) & 0xffu), f32((w >> 16u) & 0xffu), f32(w >> 24u));
    }
    let a = src[2u * i];
    let b = src[2u * i + 1u];
    return vec4<f32>(f32(a & 0xffffu), f32(a >> 16u), f32(b & 0xffffu), f32(b >> 16u));
}

fn store_texel(p: vec2<u32>, v: vec4<OutSample>) {
    let i = p.y * params.out_width + p.x;
    if WORDS == 1u {
        dst[i] = v.x | (v.y << 8u) | (v.z << 16u) | (v.w << 24u);
    } else {
        dst[2u * i] = v.x | (v.y << 16u);
        dst[2u * i + 1u] = v.z | (v.w << 16u);
    }
}
