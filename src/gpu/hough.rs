//! Stage 2 on the GPU: atomic voting into fixed-point accumulators across distortion slices
//! (`shaders/hough_vote.wgsl`) and the search for candidate cells (`shaders/hough_peaks.wgsl`).
//!
//! The accumulator of a slice (angle cells × distance cells) is split into chunks of angle
//! ranges so that no binding exceeds the device's limit, and as many chunks as fit in one
//! accumulator buffer are voted and searched per submission. Only the candidates are read back.

use super::context::{dispatch_2d, GpuContext};
use super::shaders;
use crate::error::Result;
use crate::hough::{split_slice, Candidate, ChunkInfo, HoughGrid, HoughVoter, Peak, VotePoint, DISTANCE_WINDOW};

/// Uniforms of `hough_vote.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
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
const _: () = assert!(std::mem::size_of::<VoteParams>() == 32);

/// Uniforms of `hough_peaks.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct PeakParams {
    angle_cells: u32,
    distance_cells: u32,
    centre_cell: u32,
    min_score: u32,
}
const _: () = assert!(std::mem::size_of::<PeakParams>() == 16);

/// The voting and candidate pipelines, bound to a context.
#[derive(Debug)]
pub struct GpuHough {
    ctx: GpuContext,
    vote: wgpu::ComputePipeline,
    peaks: wgpu::ComputePipeline,
    /// Largest accumulator buffer, in bytes.
    pub accumulator_budget: u64,
}

/// One submission's worth of chunks.
struct Batch {
    chunks: Vec<ChunkInfo>,
    /// Slice of each chunk.
    slices: Vec<usize>,
    /// The slices whose points are uploaded, in upload order.
    uploaded: Vec<usize>,
    cells: u64,
    /// Points uploaded.
    points: u64,
}

impl GpuHough {
    /// Build the pipelines. The accumulator buffer is the device's largest storage binding, at
    /// most `budget` bytes (0: 128 MiB).
    pub fn new(ctx: &GpuContext, budget: u64) -> Result<Self> {
        let constants = [("DISTANCE_WINDOW", f64::from(DISTANCE_WINDOW))];
        let budget = if budget == 0 { 128 << 20 } else { budget };
        Ok(GpuHough {
            ctx: ctx.clone(),
            vote: ctx.compute_pipeline("hough.vote", shaders::HOUGH_VOTE, "main", &constants)?,
            peaks: ctx.compute_pipeline("hough.peaks", shaders::HOUGH_PEAKS, "main", &[])?,
            accumulator_budget: budget.min(ctx.max_binding()),
        })
    }

    /// Group the chunks of every non-empty slice into batches that fit the accumulator budget
    /// and the point buffer's binding limit.
    fn batches(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>]) -> Vec<Batch> {
        let max_cells = self.accumulator_budget / 4;
        let max_point_bytes = self.ctx.max_binding();
        let parts = split_slice(grid, max_cells);
        let mut out: Vec<Batch> = Vec::new();
        let empty = || Batch { chunks: Vec::new(), slices: Vec::new(), uploaded: Vec::new(), cells: 0, points: 0 };
        let mut cur = empty();
        for (s, pts) in slices.iter().enumerate() {
            if pts.is_empty() {
                continue;
            }
            let n = pts.len() as u64;
            for &(first, angles) in &parts {
                let cells = grid.chunk_cells(angles);
                let new_slice = cur.uploaded.last() != Some(&s);
                let extra_points = if new_slice { n } else { 0 };
                if !cur.chunks.is_empty() && (cur.cells + cells > max_cells || (cur.points + extra_points) * 16 > max_point_bytes) {
                    out.push(std::mem::replace(&mut cur, empty()));
                }
                if cur.uploaded.last() != Some(&s) {
                    cur.uploaded.push(s);
                    cur.points += n;
                }
                cur.chunks.push(ChunkInfo {
                    first_angle: first,
                    angles,
                    columns: angles + 2,
                    acc_offset: cur.cells as u32,
                    point_offset: (cur.points - n) as u32,
                    point_count: n as u32,
                    _pad: [0; 2],
                });
                cur.slices.push(s);
                cur.cells += cells;
            }
        }
        if !cur.chunks.is_empty() {
            out.push(cur);
        }
        out
    }

    /// Vote the chunks of one batch and return (candidates, raw accumulator if asked).
    fn run_batch(
        &self,
        grid: &HoughGrid,
        slices: &[Vec<VotePoint>],
        batch: &Batch,
        min_score: u32,
        capacity: u32,
        want_accumulator: bool,
    ) -> Result<(Vec<Candidate>, u32, Option<Vec<u32>>)> {
        let ctx = &self.ctx;
        let n_points = batch.chunks.iter().map(|c| c.point_count).max().unwrap_or(0);
        let acc_bytes = batch.cells * 4;
        let cand_bytes = u64::from(capacity) * 16;
        let (rb_count, rb_cand, rb_acc) = ctx.scoped("hough", || {
            let mut pts: Vec<VotePoint> = Vec::with_capacity(batch.points as usize);
            for &s in &batch.uploaded {
                pts.extend_from_slice(&slices[s]);
            }
            let points = ctx.storage_with("hough.points", &pts, wgpu::BufferUsages::empty());
            let chunks = ctx.storage_with("hough.chunks", &batch.chunks, wgpu::BufferUsages::empty());
            let trig = ctx.storage_with("hough.trig", &grid.trig, wgpu::BufferUsages::empty());
            let weights = ctx.storage_with("hough.weights", &grid.weights, wgpu::BufferUsages::empty());
            let acc = ctx.storage("hough.accumulator", acc_bytes, wgpu::BufferUsages::COPY_SRC);
            let out = ctx.storage("hough.candidates", cand_bytes, wgpu::BufferUsages::COPY_SRC);
            let counter = ctx.storage("hough.counter", 16, wgpu::BufferUsages::COPY_SRC);
            let vote_params = ctx.uniform(
                "hough.vote.params",
                &VoteParams {
                    angle_cells: grid.angle_cells,
                    window: grid.window,
                    distance_cells: grid.distance_cells,
                    centre_cell: grid.centre_cell,
                    points: n_points,
                    weight_row: grid.weight_row,
                    inv_resolution: 1.0 / grid.resolution as f32,
                    _pad: 0,
                },
            );
            let peak_params = ctx.uniform(
                "hough.peaks.params",
                &PeakParams { angle_cells: grid.angle_cells, distance_cells: grid.distance_cells, centre_cell: grid.centre_cell, min_score },
            );
            let bg_vote = ctx.bind(
                "hough.vote",
                &self.vote,
                &[
                    vote_params.as_entire_binding(),
                    points.as_entire_binding(),
                    chunks.as_entire_binding(),
                    trig.as_entire_binding(),
                    weights.as_entire_binding(),
                    acc.as_entire_binding(),
                ],
            );
            let bg_peaks = ctx.bind(
                "hough.peaks",
                &self.peaks,
                &[
                    peak_params.as_entire_binding(),
                    chunks.as_entire_binding(),
                    wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &acc, offset: 0, size: wgpu::BufferSize::new(acc_bytes) }),
                    out.as_entire_binding(),
                    wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &counter, offset: 0, size: wgpu::BufferSize::new(4) }),
                ],
            );
            let rb_count = ctx.readback("hough.readback.count", 16);
            let rb_cand = ctx.readback("hough.readback.candidates", cand_bytes);
            let rb_acc = want_accumulator.then(|| ctx.readback("hough.readback.accumulator", acc_bytes));
            let max = ctx.limits.max_compute_workgroups_per_dimension;
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("hough") });
            enc.clear_buffer(&acc, 0, None);
            enc.clear_buffer(&counter, 0, None);
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("hough.vote"), timestamp_writes: None });
                pass.set_pipeline(&self.vote);
                pass.set_bind_group(0, &bg_vote, &[]);
                pass.dispatch_workgroups(n_points.div_ceil(64).max(1), batch.chunks.len() as u32, 1);
            }
            {
                let max_bins = batch.chunks.iter().map(|c| u64::from(c.angles) * u64::from(grid.distance_cells)).max().unwrap_or(0);
                let groups = max_bins.div_ceil(256) as u32;
                let (x, y) = dispatch_2d(groups, max);
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("hough.peaks"), timestamp_writes: None });
                pass.set_pipeline(&self.peaks);
                pass.set_bind_group(0, &bg_peaks, &[]);
                pass.dispatch_workgroups(x, y, batch.chunks.len() as u32);
            }
            enc.copy_buffer_to_buffer(&counter, 0, &rb_count, 0, 16);
            enc.copy_buffer_to_buffer(&out, 0, &rb_cand, 0, cand_bytes);
            if let Some(rb) = &rb_acc {
                enc.copy_buffer_to_buffer(&acc, 0, rb, 0, acc_bytes);
            }
            ctx.queue.submit([enc.finish()]);
            Ok((rb_count, rb_cand, rb_acc))
        })?;
        let count: Vec<u32> = bytemuck::pod_collect_to_vec(&ctx.read("hough readback", &rb_count, 16)?);
        let found = count[0];
        let n = found.min(capacity);
        let cands: Vec<Candidate> = bytemuck::pod_collect_to_vec(&ctx.read("hough readback", &rb_cand, u64::from(n) * 16)?);
        let acc = match rb_acc {
            Some(rb) => Some(bytemuck::pod_collect_to_vec(&ctx.read("hough readback", &rb, acc_bytes)?)),
            None => None,
        };
        Ok((cands, found, acc))
    }

    /// Vote one slice into chunks of at most `max_chunk_cells` cells and return the raw
    /// accumulators of the chunks, in order (for the tests against [`crate::hough::vote_chunk`]).
    pub fn accumulators(&self, grid: &HoughGrid, points: &[VotePoint], max_chunk_cells: u64) -> Result<Vec<(ChunkInfo, Vec<u32>)>> {
        let mut out = Vec::new();
        for (first, angles) in split_slice(grid, max_chunk_cells) {
            let chunk =
                ChunkInfo { first_angle: first, angles, columns: angles + 2, acc_offset: 0, point_offset: 0, point_count: points.len() as u32, _pad: [0; 2] };
            let batch = Batch { chunks: vec![chunk], slices: vec![0], uploaded: vec![0], cells: grid.chunk_cells(angles), points: points.len() as u64 };
            let (_, _, acc) = self.run_batch(grid, &[points.to_vec()], &batch, u32::MAX, 1, true)?;
            out.push((chunk, acc.unwrap_or_default()));
        }
        Ok(out)
    }
}

impl HoughVoter for GpuHough {
    fn vote(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>], min_score: u32) -> Result<Vec<Vec<Peak>>> {
        let mut result: Vec<Vec<Peak>> = vec![Vec::new(); slices.len()];
        let mut capacity: u32 = 1 << 16;
        for batch in self.batches(grid, slices) {
            let (mut cands, mut found, _) = self.run_batch(grid, slices, &batch, min_score, capacity, false)?;
            if found > capacity {
                // More candidates than room: run this batch again with enough room.
                capacity = found.next_power_of_two();
                (cands, found, _) = self.run_batch(grid, slices, &batch, min_score, capacity, false)?;
                debug_assert!(found <= capacity);
            }
            for c in cands {
                result[batch.slices[c.chunk as usize]].push(Peak::from(c));
            }
        }
        for r in &mut result {
            r.sort_by_key(|c| (c.angle, c.distance));
        }
        Ok(result)
    }
}
