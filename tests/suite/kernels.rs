//! Every GPU kernel against its CPU twin on seeded random inputs, with odd sizes so that partial
//! workgroups are exercised. Integer outputs (votes, candidates) must be exactly equal.

use crate::common::{gpu, Rng};
use straighten::correct::{remap_cpu, RemapPlan};
use straighten::edges::{gradient, RecursiveGaussian};
use straighten::hough::{self, ChunkInfo, CpuVoter, HoughGrid, HoughVoter, VotePoint};
use straighten::model::{DistortionModel, ModelKind};
use straighten::params::{CorrectParams, Framing, HoughParams, Interpolation};

fn random_image(w: usize, h: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    // Smooth-ish content plus noise, on the 0..255 scale.
    (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            (128.0 + 60.0 * (x * 0.21).sin() * (y * 0.13).cos() + rng.range(-40.0, 40.0)) as f32
        })
        .collect()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn gaussian_matches_cpu_twin() {
    let Some(c) = gpu() else { return };
    for (w, h, sigma) in [(65usize, 33usize, 2.0), (130, 71, 1.0), (7, 300, 3.5)] {
        let img = random_image(w, h, 11 + w as u64);
        let filter = RecursiveGaussian::new(sigma, (2.0 * sigma).floor() as u32);
        let gpu_out = c.edge_kernels().unwrap().run(c.context().unwrap(), &img, w as u32, h as u32, &filter, true).unwrap().gx;
        let mut cpu = img.clone();
        filter.apply(&mut cpu, w, h);
        let d = max_diff(&gpu_out, &cpu);
        assert!(d < 2e-3, "{w}x{h} sigma {sigma}: max diff {d}");
    }
}

#[test]
fn gradient_matches_cpu_twin() {
    let Some(c) = gpu() else { return };
    for (w, h) in [(65usize, 33usize), (17, 129)] {
        let img = random_image(w, h, 5 + h as u64);
        let filter = RecursiveGaussian::new(2.0, 4);
        let g = c.edge_kernels().unwrap().run(c.context().unwrap(), &img, w as u32, h as u32, &filter, false).unwrap();
        let mut smooth = img.clone();
        filter.apply(&mut smooth, w, h);
        let (gx, gy) = gradient(&smooth, w, h);
        assert!(max_diff(&g.gx, &gx) < 2e-3, "gx");
        assert!(max_diff(&g.gy, &gy) < 2e-3, "gy");
    }
}

/// The native CPU path that a CPU adapter takes (`GradientChoice::Auto`) against the kernels, on
/// sizes with partial strips and workgroups; and the Corrector's choice of it.
#[test]
fn native_gradient_matches_the_kernels() {
    let Some(c) = gpu() else { return };
    for (w, h, sigma) in [(65usize, 33usize, 2.0), (131, 70, 1.5), (9, 200, 3.0)] {
        let img = random_image(w, h, 17 + w as u64);
        let filter = RecursiveGaussian::new(sigma, (2.0 * sigma).floor() as u32);
        let g = c.edge_kernels().unwrap().run(c.context().unwrap(), &img, w as u32, h as u32, &filter, false).unwrap();
        let (gx, gy) = straighten::edges::smooth_gradient(&img, w, h, &filter);
        assert!(max_diff(&g.gx, &gx) < 2e-3, "gx {w}x{h}");
        assert!(max_diff(&g.gy, &gy) < 2e-3, "gy {w}x{h}");
    }
    let choose = |g| straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_gradient(g).native_gradient();
    assert!(choose(straighten::GradientChoice::Cpu) && !choose(straighten::GradientChoice::Gpu));
    assert_eq!(choose(straighten::GradientChoice::Auto), c.context().unwrap().is_cpu());
}

fn random_points(n: usize, seed: u64, grid: &HoughGrid, spread: f32) -> Vec<VotePoint> {
    let mut rng = Rng::new(seed);
    let mut v: Vec<VotePoint> = Vec::with_capacity(n);
    for i in 0..n {
        if i % 3 == 0 {
            // Points on a few lines, so that there are real peaks.
            let line = (i / 3) % 7;
            let theta = line as f64 * 0.41 + 0.2;
            let (s, c) = theta.sin_cos();
            let t = rng.range(-1.0, 1.0) * f64::from(spread);
            let rho = line as f64 * 23.0 - 60.0;
            let angle = ((theta / grid.angle_step).round() as u32) % grid.angle_cells;
            v.push(VotePoint { x: (c * rho - s * t) as f32, y: (s * rho + c * t) as f32, angle, _pad: 0 });
        } else {
            v.push(VotePoint {
                x: rng.range(-1.0, 1.0) as f32 * spread,
                y: rng.range(-1.0, 1.0) as f32 * spread,
                angle: (rng.next_u64() % u64::from(grid.angle_cells)) as u32,
                _pad: 0,
            });
        }
    }
    v.sort_by_key(|p| p.angle);
    v
}

#[test]
fn gpu_votes_equal_cpu_votes_exactly() {
    let Some(c) = gpu() else { return };
    let grid = HoughGrid::new(&HoughParams::default(), 300.0);
    let pts = random_points(2001, 7, &grid, 300.0);
    // One chunk with every angle (its halo columns duplicate the seam), and small chunks.
    for max_cells in [grid.chunk_cells(grid.angle_cells), grid.chunk_cells(257)] {
        let gpu_chunks = c.hough_voter().unwrap().accumulators(&grid, &pts, max_cells).unwrap();
        for (chunk, acc) in gpu_chunks {
            let mut cpu = vec![0u32; grid.chunk_cells(chunk.angles) as usize];
            hough::vote_chunk(&grid, &pts, &chunk, &mut cpu);
            assert_eq!(acc.len(), cpu.len());
            if let Some(i) = (0..cpu.len()).find(|&i| acc[i] != cpu[i]) {
                panic!(
                    "chunk {chunk:?}: cell {i} (column {}, distance {}): gpu {} cpu {}",
                    i / grid.distance_cells as usize,
                    i % grid.distance_cells as usize,
                    acc[i],
                    cpu[i]
                );
            }
            assert!(cpu.iter().any(|&v| v > 0));
        }
    }
}

#[test]
fn candidates_agree_between_gpu_twin_and_gather() {
    let Some(c) = gpu() else { return };
    let grid = HoughGrid::new(&HoughParams::default(), 250.0);
    let slices: Vec<Vec<VotePoint>> = (0..3).map(|s| random_points(1500, 100 + s, &grid, 250.0)).collect();
    let min = 3 * hough::VOTE_SCALE;
    let from_gpu = c.hough_voter().unwrap().vote(&grid, &slices, min).unwrap();
    let from_gather = CpuVoter::default().vote(&grid, &slices, min).unwrap();
    assert_eq!(from_gpu, from_gather);
    // The literal twins: whole-slice vote, then the peak search.
    for (s, pts) in slices.iter().enumerate() {
        let chunk =
            ChunkInfo { first_angle: 0, angles: grid.angle_cells, columns: grid.angle_cells + 2, acc_offset: 0, point_offset: 0, point_count: 0, _pad: [0; 2] };
        let mut acc = vec![0u32; grid.chunk_cells(grid.angle_cells) as usize];
        hough::vote_chunk(&grid, pts, &chunk, &mut acc);
        let twin: Vec<hough::Peak> = hough::peaks_chunk(&grid, &chunk, s as u32, &acc, min).into_iter().map(hough::Peak::from).collect();
        assert_eq!(twin, from_gather[s], "slice {s}");
        assert!(!twin.is_empty());
    }
    // Chunked gathering gives the same candidates.
    let chunked = CpuVoter { max_chunk_cells: grid.chunk_cells(100) }.vote(&grid, &slices, min).unwrap();
    assert_eq!(chunked, from_gather);
}

#[test]
fn gpu_remap_matches_cpu_twin() {
    let Some(c) = gpu() else { return };
    let mut rng = Rng::new(9);
    let (w, h) = (97u32, 61u32);
    let rgba: Vec<u8> = (0..w * h * 4).map(|_| (rng.next_u64() % 256) as u8).collect();
    for (kind, p1, p2, framing) in [
        (ModelKind::Division, 0.8, 0.1, Framing::Authors),
        (ModelKind::Polynomial, 0.3, 0.05, Framing::Fit),
        (ModelKind::Division, -0.2, -0.04, Framing::Same),
        (ModelKind::Polynomial, 1.5, 0.2, Framing::Fill),
    ] {
        let m = DistortionModel::from_normalized(kind, p1, p2, 50.3, 28.7, w, h);
        let plan = RemapPlan::new(&m, w, h, &{ let mut p = CorrectParams::default(); p.framing = framing; p }).unwrap();
        let gpu_out = c.remap_kernels().unwrap().remap_rgba(&plan, &rgba).unwrap();
        let src: Vec<f32> = rgba.iter().map(|&v| f32::from(v) / 255.0).collect();
        let cpu = remap_cpu(&plan, &src, 4);
        let mut off = 0;
        for (g, c) in gpu_out.iter().zip(&cpu) {
            let c = (c.clamp(0.0, 1.0) * 255.0).round() as i32;
            let d = (i32::from(*g) - c).abs();
            assert!(d <= 1, "{kind:?}: gpu {g} cpu {c}");
            off += usize::from(d > 0);
        }
        assert!(off * 200 < cpu.len(), "{kind:?}: {off} channel values differ by 1");
    }
}

#[test]
fn sixteen_bit_remap_keeps_every_bit() {
    let Some(c) = gpu() else { return };
    let mut rng = Rng::new(10);
    let (w, h) = (41u32, 23u32);
    let rgba: Vec<u16> = (0..w * h * 4).map(|_| (rng.next_u64() % 65536) as u16).collect();
    let m = DistortionModel::identity(ModelKind::Division, 20.0, 11.0);
    let plan = RemapPlan::new(&m, w, h, &{ let mut p = CorrectParams::default(); p.framing = Framing::Same; p }).unwrap();
    let out = c.remap_kernels().unwrap().remap_rgba(&plan, &rgba).unwrap();
    assert_eq!(out, rgba);
}

#[test]
fn buffer_and_texture_remaps_agree_bit_for_bit() {
    // Images from the CPU go through storage buffers, or through textures when too large for a
    // binding: the two preludes must give the same integers, at 8 and 16 bits, with every filter.
    use straighten::gpu::remap::RemapIo;
    let Some(c) = gpu() else { return };
    let mut rng = Rng::new(21);
    let (w, h) = (73u32, 45u32);
    let rgba8: Vec<u8> = (0..w * h * 4).map(|_| (rng.next_u64() % 256) as u8).collect();
    let rgba16: Vec<u16> = (0..w * h * 4).map(|_| (rng.next_u64() % 65536) as u16).collect();
    let m = DistortionModel::from_normalized(ModelKind::Division, 0.9, 0.15, 38.2, 20.6, w, h);
    for interpolation in [Interpolation::Bilinear, Interpolation::Bicubic, Interpolation::Lanczos3, Interpolation::Nearest] {
        for framing in [Framing::Authors, Framing::Fit] {
            let mut correct = CorrectParams::default();
            correct.framing = framing;
            correct.interpolation = interpolation;
            correct.output_size = Some((61, 52));
            let plan = RemapPlan::new(&m, w, h, &correct).unwrap();
            let k = c.remap_kernels().unwrap();
            let b8 = k.remap_rgba_via(&plan, &rgba8, RemapIo::Buffers).unwrap().0;
            assert_eq!(b8.len(), 61 * 52 * 4);
            assert!(b8.iter().any(|&v| v != 0));
            assert_eq!(b8, k.remap_rgba_via(&plan, &rgba8, RemapIo::Textures).unwrap().0, "{interpolation:?} {framing:?} 8-bit");
            let b16 = k.remap_rgba_via(&plan, &rgba16, RemapIo::Buffers).unwrap().0;
            assert_eq!(b16, k.remap_rgba_via(&plan, &rgba16, RemapIo::Textures).unwrap().0, "{interpolation:?} {framing:?} 16-bit");
            assert_eq!(b8, k.remap_rgba(&plan, &rgba8).unwrap());
        }
    }
    // Data of the wrong length is an error, not a panic.
    let plan = RemapPlan::new(&m, w, h, &CorrectParams::default()).unwrap();
    assert!(c.remap_kernels().unwrap().remap_rgba(&plan, &rgba8[..100]).is_err());
}

/// An `Rgba8Unorm` texture of `w`×`h` on `dev`.
fn rgba8_texture(dev: &wgpu::Device, w: u32, h: u32, usage: wgpu::TextureUsages) -> wgpu::Texture {
    dev.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage,
        view_formats: &[],
    })
}

/// A source texture (sampled, copied to) holding the tightly packed RGBA8 `rgba`.
fn rgba8_source(dev: &wgpu::Device, queue: &wgpu::Queue, w: u32, h: u32, rgba: &[u8]) -> wgpu::Texture {
    let t = rgba8_texture(dev, w, h, wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST);
    queue.write_texture(
        wgpu::TexelCopyTextureInfo { texture: &t, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        rgba,
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * w), rows_per_image: Some(h) },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    t
}

/// A target texture (storage, copied from).
fn rgba8_target(dev: &wgpu::Device, w: u32, h: u32) -> wgpu::Texture {
    rgba8_texture(dev, w, h, wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC)
}

/// The pixels of an RGBA8 texture of `w`×`h`, tightly packed, after what was submitted before.
fn read_rgba8(dev: &wgpu::Device, queue: &wgpu::Queue, t: &wgpu::Texture, w: u32, h: u32) -> Vec<u8> {
    let row = (4 * w).next_multiple_of(256);
    let rb = dev.create_buffer(&wgpu::BufferDescriptor { label: None, size: u64::from(row * h), usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
    let mut enc = dev.create_command_encoder(&Default::default());
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo { texture: t, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
        wgpu::TexelCopyBufferInfo { buffer: &rb, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(row), rows_per_image: Some(h) } },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    queue.submit([enc.finish()]);
    let slice = rb.slice(..);
    slice.map_async(wgpu::MapMode::Read, |_| {});
    dev.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = slice.get_mapped_range().unwrap();
    (0..h as usize).flat_map(|y| data[y * row as usize..y * row as usize + (4 * w) as usize].to_vec()).collect()
}

#[test]
fn texture_to_texture_matches_the_readback_path() {
    let Some(c) = gpu() else { return };
    let dev = &c.context().unwrap().device;
    let queue = &c.context().unwrap().queue;
    let mut rng = Rng::new(12);
    let (w, h) = (83u32, 57u32);
    let rgba: Vec<u8> = (0..w * h * 4).map(|_| (rng.next_u64() % 256) as u8).collect();
    let m = DistortionModel::from_normalized(ModelKind::Division, 0.7, 0.1, 40.0, 30.0, w, h);
    let plan = RemapPlan::new(&m, w, h, &CorrectParams::default()).unwrap();
    let via_cpu = c.remap_kernels().unwrap().remap_rgba(&plan, &rgba).unwrap();
    let src = rgba8_source(dev, queue, w, h, &rgba);
    let dst = rgba8_target(dev, w, h);
    let mut enc = dev.create_command_encoder(&Default::default());
    c.correct_texture(
        &mut enc,
        &plan,
        &src.create_view(&Default::default()),
        wgpu::TextureFormat::Rgba8Unorm,
        &dst.create_view(&Default::default()),
        wgpu::TextureFormat::Rgba8Unorm,
    )
    .unwrap();
    queue.submit([enc.finish()]);
    let data = read_rgba8(dev, queue, &dst, w, h);
    for y in 0..h as usize {
        for x in 0..(4 * w) as usize {
            let a = i32::from(data[y * (4 * w) as usize + x]);
            let b = i32::from(via_cpu[y * (4 * w) as usize + x]);
            assert!((a - b).abs() <= 1, "({x}, {y}): {a} vs {b}");
        }
    }
}

/// `correct_texture` over a ring of frames with one plan (issue 19): the plan's uniform, table
/// and a bind group per pair of views are made once, then every frame only records its pass
/// (two pairs, eight frames: two bind groups); each frame is still the readback path's
/// correction of its own source, and a new plan binds its own table at once (no stale bind
/// group: the next frame is the new plan's correction).
#[test]
fn a_ring_of_frames_reuses_its_bind_groups() {
    let Some(shared) = gpu() else { return };
    // A corrector of its own on the shared device: the other tests' remaps must not count here.
    let c = straighten::Corrector::from_context(shared.context().unwrap().clone()).unwrap();
    let c = &c;
    let dev = &c.context().unwrap().device;
    let queue = &c.context().unwrap().queue;
    let mut rng = Rng::new(19);
    let (w, h) = (61u32, 45u32);
    let images: Vec<Vec<u8>> = (0..2).map(|_| (0..w * h * 4).map(|_| (rng.next_u64() % 256) as u8).collect()).collect();
    let sources: Vec<wgpu::Texture> = images.iter().map(|rgba| rgba8_source(dev, queue, w, h, rgba)).collect();
    let targets: Vec<wgpu::Texture> = (0..2).map(|_| rgba8_target(dev, w, h)).collect();
    // The application's views, made once, as a renderer keeps them.
    let src_views: Vec<wgpu::TextureView> = sources.iter().map(|t| t.create_view(&Default::default())).collect();
    let dst_views: Vec<wgpu::TextureView> = targets.iter().map(|t| t.create_view(&Default::default())).collect();
    let read = |t: &wgpu::Texture| read_rgba8(dev, queue, t, w, h);
    let near = |a: &[u8], b: &[u8]| a.len() == b.len() && a.iter().zip(b).all(|(&x, &y)| (i32::from(x) - i32::from(y)).abs() <= 1);
    let frame = |plan: &RemapPlan, i: usize| {
        let mut enc = dev.create_command_encoder(&Default::default());
        c.correct_texture(&mut enc, plan, &src_views[i], wgpu::TextureFormat::Rgba8Unorm, &dst_views[i], wgpu::TextureFormat::Rgba8Unorm).unwrap();
        queue.submit([enc.finish()]);
    };
    let k = c.remap_kernels().unwrap();
    let strong = RemapPlan::new(&DistortionModel::from_normalized(ModelKind::Division, 0.8, 0.1, 30.0, 22.0, w, h), w, h, &CorrectParams::default()).unwrap();
    let before = k.bind_groups_made();
    for f in 0..8 {
        frame(&strong, f % 2);
    }
    assert_eq!(k.bind_groups_made() - before, 2, "a bind group per pair of views, once");
    for i in 0..2 {
        assert!(near(&read(&targets[i]), &k.remap_rgba(&strong, &images[i]).unwrap()), "frame {i}");
    }
    // Another plan: its own table from the next frame on.
    let mild = RemapPlan::new(&DistortionModel::from_normalized(ModelKind::Division, 0.2, 0.0, 30.0, 22.0, w, h), w, h, &CorrectParams::default()).unwrap();
    let mid = k.bind_groups_made();
    frame(&mild, 0);
    frame(&mild, 0);
    assert_eq!(k.bind_groups_made() - mid, 1);
    let got = read(&targets[0]);
    assert!(near(&got, &k.remap_rgba(&mild, &images[0]).unwrap()) && !near(&got, &k.remap_rgba(&strong, &images[0]).unwrap()));
}

#[test]
fn native_remap_is_within_one_level_of_the_kernel() {
    // Issue 18: the native CPU correction (chosen on CPU adapters) against the remap kernel, on
    // seeded random images, 8 and 16 bits (Lanczos-3 at 16 bits within two levels, below), every
    // filter and framing, another output size, and
    // 1 to 4 channels (the kernel's RGBA with the same value in each channel). Nearest copies a
    // pixel: the same values, except where the source lies within 1e-3 px of a half (the kernel's
    // f32 may round the other way there).
    use straighten::correct::{remap_native, SourceMap};
    let Some(c) = gpu() else { return };
    let mut rng = Rng::new(33);
    let (w, h) = (89u32, 57u32);
    let rgba8: Vec<u8> = (0..w * h * 4).map(|_| (rng.next_u64() % 256) as u8).collect();
    let rgba16: Vec<u16> = (0..w * h * 4).map(|_| (rng.next_u64() % 65536) as u16).collect();
    let mut unmapped = 0;
    for (kind, p1, p2) in [(ModelKind::Division, 0.9, 0.15), (ModelKind::Polynomial, -0.2, -0.03)] {
        let m = DistortionModel::from_normalized(kind, p1, p2, 47.2, 25.9, w, h);
        for interpolation in [Interpolation::Bilinear, Interpolation::Bicubic, Interpolation::Lanczos3, Interpolation::Nearest] {
            for (framing, size) in [(Framing::Authors, None), (Framing::Fit, Some((70, 66))), (Framing::Same, None)] {
                let mut correct = CorrectParams::default();
                correct.framing = framing;
                correct.interpolation = interpolation;
                correct.output_size = size;
                let plan = RemapPlan::new(&m, w, h, &correct).unwrap();
                let map = SourceMap::new(&plan).unwrap();
                let what = format!("{kind:?} {interpolation:?} {framing:?}");
                let at_half = |v: f32| ((v + 0.5) - (v + 0.5).round()).abs() < 1e-3;
                let tie: Vec<bool> = map.source.iter().map(|s| interpolation == Interpolation::Nearest && !s[0].is_nan() && (at_half(s[0]) || at_half(s[1]))).collect();
                let k8 = c.remap_kernels().unwrap().remap_rgba(&plan, &rgba8).unwrap();
                let n8 = remap_native(&plan, &map, &rgba8, 4).unwrap();
                let k16 = c.remap_kernels().unwrap().remap_rgba(&plan, &rgba16).unwrap();
                let n16 = remap_native(&plan, &map, &rgba16, 4).unwrap();
                assert_eq!((n8.len(), n16.len()), (k8.len(), k16.len()), "{what}");
                let mut differ = 0;
                for (i, (a, b)) in k8.iter().zip(&n8).enumerate() {
                    assert!(a.abs_diff(*b) <= 1 || tie[i / 4], "{what}: kernel {a}, native {b}");
                    assert!(interpolation != Interpolation::Nearest || a == b || tie[i / 4], "{what}: nearest copies, kernel {a}, native {b}");
                    differ += usize::from(a != b);
                }
                assert!(differ * 100 < n8.len(), "{what}: {differ} of {} values differ", n8.len());
                // 16 bits: within one of the 65,536 levels, but Lanczos-3, whose 36 weights in f32
                // (from two `sin`s, lavapipe's and Rust's) are summed over random 16-bit neighbours
                // up to 65,535 apart: within two (1/128 of an 8-bit level), at most 0.1 % of the
                // values beyond one (today 1 of 20,292, after the authors framing's fix of stop 31
                // moved one plan's scale; none before).
                let tolerance = if interpolation == Interpolation::Lanczos3 { 2 } else { 1 };
                let mut beyond_one = 0;
                for (i, (a, b)) in k16.iter().zip(&n16).enumerate() {
                    assert!(a.abs_diff(*b) <= tolerance || tie[i / 4], "{what} 16-bit: kernel {a}, native {b}");
                    beyond_one += usize::from(a.abs_diff(*b) > 1 && !tie[i / 4]);
                }
                assert!(beyond_one * 1000 <= n16.len(), "{what} 16-bit: {beyond_one} of {} values more than one level off", n16.len());
                assert!(n8.iter().any(|&v| v != 0), "{what}: pixels mapped");
                unmapped += map.source.iter().filter(|s| s[0].is_nan()).count();
                // One channel: the kernel's first channel of a grey image spread to RGBA.
                let grey: Vec<u8> = rgba8.chunks(4).map(|p| p[0]).collect();
                let spread: Vec<u8> = grey.iter().flat_map(|&v| [v, v, v, v]).collect();
                let kg = c.remap_kernels().unwrap().remap_rgba(&plan, &spread).unwrap();
                let ng = remap_native(&plan, &map, &grey, 1).unwrap();
                assert!(kg.chunks(4).zip(&ng).zip(&tie).all(|((k, n), t)| k[0].abs_diff(*n) <= 1 || *t), "{what}: one channel");
            }
        }
    }
    assert!(unmapped > 0, "some framing leaves pixels without a source");
    // Data that does not fit the plan is an error, not a panic.
    let plan = RemapPlan::new(&DistortionModel::identity(ModelKind::Division, 40.0, 20.0), w, h, &CorrectParams::default()).unwrap();
    let map = SourceMap::new(&plan).unwrap();
    assert!(remap_native(&plan, &map, &rgba8[..100], 4).is_err());
    assert!(remap_native(&plan, &map, &rgba8, 5).is_err());
}

#[test]
fn the_corrector_takes_the_native_correction_on_a_cpu_adapter() {
    // `RemapChoice::Auto` is native exactly where the adapter is a CPU; the two paths give the
    // same image to one grey level through `Corrector::correct`, in the image's own type.
    let Some(c) = gpu() else { return };
    let img = crate::common::photo(5);
    let m = crate::common::photo_truth();
    let params = CorrectParams::default();
    let native = straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Cpu);
    let kernel = straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Gpu);
    assert!(native.native_remap() && !kernel.native_remap());
    assert_eq!(c.native_remap(), c.context().unwrap().is_cpu());
    let (a, b) = (native.correct(&img, &m, &params).unwrap(), kernel.correct(&img, &m, &params).unwrap());
    assert_eq!(a.color(), img.color());
    assert_eq!(a.color(), b.color());
    assert!(a.as_bytes().iter().zip(b.as_bytes()).all(|(x, y)| x.abs_diff(*y) <= 1));
}

#[test]
fn the_kernels_are_built_where_they_are_used() {
    // On a GPU every kernel is built and warmed up with the corrector. On a CPU adapter, where
    // every stage runs natively by default, none is built until one is used (a cold shader cache
    // costs llvmpipe most of a second): an estimate and a correction leave them unbuilt; the GPU
    // remap builds the remap kernels alone and gives the kernel's correction; the GPU voter
    // builds and warms every kernel.
    let Some(shared) = gpu() else { return };
    let c = straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap();
    if !shared.context().unwrap().is_cpu() {
        assert_eq!(c.kernels_built(), [true; 3]);
        return;
    }
    assert_eq!(c.kernels_built(), [false; 3]);
    let img = crate::common::photo(11);
    let est = c.estimate(&img, &straighten::EstimateParams::default()).unwrap();
    let native = c.correct(&img, &est.model, &CorrectParams::default()).unwrap();
    assert_eq!(c.kernels_built(), [false; 3]);
    let k = straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Gpu);
    assert_eq!(k.kernels_built(), [false; 3]);
    let kernel = k.correct(&img, &est.model, &CorrectParams::default()).unwrap();
    assert_eq!(k.kernels_built(), [false, false, true]);
    assert!(native.as_bytes().iter().zip(kernel.as_bytes()).all(|(x, y)| x.abs_diff(*y) <= 1));
    let v = straighten::Corrector::on_device(straighten::BackendChoice::Auto).and_then(|c| c.with_voter(straighten::VoterChoice::Gpu)).unwrap();
    assert_eq!(v.kernels_built(), [true; 3]);
    assert_eq!(v.estimate(&img, &straighten::EstimateParams::default()).unwrap().model, est.model);
}
