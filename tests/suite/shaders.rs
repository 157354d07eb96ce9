//! Every shipped shader parses and validates with naga (the version wgpu uses), and the structs
//! shared with Rust have the sizes the Rust side assumes.

use straighten::gpu::shaders;
use wgpu::naga;

fn module(name: &str, src: &str) -> naga::Module {
    let m = naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string_with_path(src, name)));
    let mut v = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all());
    if let Err(e) = v.validate(&m) {
        panic!("{name}: {}", e.emit_to_string_with_path(src, name));
    }
    m
}

#[test]
fn every_shader_validates() {
    let all = shaders::all();
    assert_eq!(all.len(), 6);
    for (name, src) in &all {
        module(name, src);
    }
    // Every instantiation of the remap template, too.
    use wgpu::TextureFormat as F;
    for (i, o) in [(F::Rgba16Uint, F::Rgba16Uint), (F::Rgba8Unorm, F::Rgba8Unorm), (F::Rgba16Float, F::Rgba32Float), (F::Rgba8UnormSrgb, F::Rgba16Float)] {
        let src = straighten::gpu::remap::RemapKernels::source(i, o).unwrap();
        module("remap.wgsl", &src);
    }
    let buffers = module("remap_buffers.wgsl", &straighten::gpu::remap::RemapKernels::buffer_source());
    assert_eq!(struct_size(&buffers, "RemapParams"), 48);
}

fn struct_size(m: &naga::Module, name: &str) -> u32 {
    m.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).map(|(_, t)| t.inner.size(m.to_ctx())).unwrap_or_else(|| panic!("no struct {name}"))
}

#[test]
fn shared_structs_have_the_rust_sizes() {
    let vote = module("hough_vote.wgsl", shaders::HOUGH_VOTE);
    assert_eq!(struct_size(&vote, "VotePoint") as usize, std::mem::size_of::<straighten::hough::VotePoint>());
    assert_eq!(struct_size(&vote, "ChunkInfo") as usize, std::mem::size_of::<straighten::hough::ChunkInfo>());
    assert_eq!(struct_size(&vote, "VoteParams"), 32);
    let peaks = module("hough_peaks.wgsl", shaders::HOUGH_PEAKS);
    assert_eq!(struct_size(&peaks, "Candidate") as usize, std::mem::size_of::<straighten::hough::Candidate>());
    assert_eq!(struct_size(&peaks, "PeakParams"), 16);
    assert_eq!(struct_size(&module("gauss.wgsl", shaders::GAUSS), "GaussParams"), 32);
    assert_eq!(struct_size(&module("gradient.wgsl", shaders::GRADIENT), "GradientParams"), 16);
    let remap = straighten::gpu::remap::RemapKernels::source(wgpu::TextureFormat::Rgba8Uint, wgpu::TextureFormat::Rgba8Uint).unwrap();
    assert_eq!(struct_size(&module("remap.wgsl", &remap), "RemapParams"), 48);
}
