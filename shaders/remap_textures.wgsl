// Prelude of `remap.wgsl` for textures: the source is sampled with textureLoad, the result is
// written to a storage texture. Used between the host application's textures, and for images
// whose buffers would exceed the storage-binding limit.

@group(0) @binding(1) var src: texture_2d<InSample>;
@group(0) @binding(3) var dst: texture_storage_2d<OUT_FORMAT, write>;

fn load_texel(x: i32, y: i32) -> vec4<f32> {
    return vec4<f32>(textureLoad(src, vec2<i32>(x, y), 0));
}

fn store_texel(p: vec2<u32>, v: vec4<OutSample>) {
    textureStore(dst, vec2<i32>(p), v);
}
