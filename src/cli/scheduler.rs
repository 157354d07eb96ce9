//! One scheduler for every command: decode → task → write. Decoding runs on a few threads ahead
//! of the device stage; the device stage runs `--jobs` images at a time within a pixel budget,
//! replaces a lost device and tries the images in flight once more; encoding and atomic writes run
//! on other threads behind it; outcomes are reported in input order. A panic on any of these
//! threads fails one input, never the batch. On a stop request (a signal, a closed stdout) no new
//! input is started and those in flight are finished. The work of each command is an
//! [`ImageTask`]; the scheduler knows nothing of what it computes. Reading and writing are
//! [`Stages`] ([`Files`] in the binary), so that tests can put doubles in their place.

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use image::{DynamicImage, ImageFormat};

use straighten::io::{Decoded, Metadata};

use super::decode::decode_input;
use super::engine::{Devices, Engine};
use super::error::Cause;
use super::names::Planned;
use super::output::encode;
use super::report::{Collector, Log, Outcome};
use super::stop;
use super::write::{commit, stage, Protected};

/// What the device stage of one input asks for next.
pub enum Step {
    /// Files to encode and write; the outcome once they are written.
    Write(WriteJob),
    /// Nothing to write: the outcome.
    Done(Outcome),
}

/// The content of an output file.
pub enum Content {
    /// An image, encoded by the writer.
    Image {
        /// The pixels.
        image: DynamicImage,
        /// The format to encode.
        format: ImageFormat,
        /// JPEG quality.
        quality: u8,
        /// ICC profile and EXIF block to carry over.
        metadata: Metadata,
    },
    /// Bytes ready to be written.
    Bytes(Vec<u8>),
}

/// One output file.
pub struct OutFile {
    /// Where it goes.
    pub path: PathBuf,
    /// What it holds.
    pub content: Content,
}

/// The outputs of one input, written all or none.
pub struct WriteJob {
    /// The files, renamed into place in this order.
    pub files: Vec<OutFile>,
    /// Replace existing files.
    pub force: bool,
    /// The command takes `--skip-existing` (for the advice when a file exists).
    pub resumable: bool,
    /// The line to log once written.
    pub message: String,
    /// The JSON line to print once written.
    pub json: String,
    /// The stage times, with `--timings`.
    pub timings: Option<String>,
}

/// Encode, stage and commit every file of a job, none over an input of the batch; the paths
/// written. A panic (a bug in an encoder) is this job's failure.
pub fn write(job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause> {
    guarded_write(&Files, job, inputs)
}

/// `stages.write`, a panic being this job's failure.
fn guarded_write(stages: &dyn Stages, job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause> {
    std::panic::catch_unwind(AssertUnwindSafe(|| stages.write(job, inputs))).unwrap_or_else(|p| Err(Cause::Internal { what: panic_message(p.as_ref()) }))
}

/// `stages.decode`, a panic (a bug in a decoder) being this input's failure.
fn guarded_decode(stages: &dyn Stages, path: &Path) -> Result<Decoded, Cause> {
    std::panic::catch_unwind(AssertUnwindSafe(|| stages.decode(path))).unwrap_or_else(|p| Err(Cause::Internal { what: panic_message(p.as_ref()) }))
}

/// The stages before and after the device: reading an input (on the decoder threads) and
/// writing an input's outputs (on the writer threads). The scheduler catches their panics.
pub trait Stages: Sync {
    /// Read and decode one input.
    fn decode(&self, path: &Path) -> Result<Decoded, Cause>;
    /// Encode, stage and commit every file of a job, none over an input of the batch.
    fn write(&self, job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause>;
}

/// The stages of the binary: files on disk.
pub struct Files;

impl Stages for Files {
    fn decode(&self, path: &Path) -> Result<Decoded, Cause> {
        decode_input(path)
    }
    fn write(&self, job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause> {
        write_files(job, inputs)
    }
}

fn write_files(job: &WriteJob, inputs: &Protected) -> Result<Vec<PathBuf>, Cause> {
    let mut staged = Vec::with_capacity(job.files.len());
    for f in &job.files {
        inputs.check(&f.path)?;
        let st = match &f.content {
            Content::Bytes(b) => stage(&f.path, b)?,
            Content::Image { image, format, quality, metadata } => {
                let bytes = encode(image, *format, *quality, metadata).map_err(|reason| Cause::Encode { reason })?;
                stage(&f.path, &bytes)?
            }
        };
        staged.push(st);
    }
    commit(staged, job.force, job.resumable)
}

/// The device stage of one command, run on one decoded input at a time.
pub trait ImageTask: Sync {
    /// Work on one input: estimate, correct, plan the outputs.
    fn run(&self, engine: &dyn Engine, item: &Planned, name: &str, decoded: &Decoded, decode_time: Duration) -> Result<Step, Cause>;
    /// The device was replaced: drop what was made for the old one.
    fn device_replaced(&self) {}
    /// The file whose existence says that an input is done (written last), if the task writes
    /// one: `--skip-existing` skips those inputs.
    fn marker(&self, _item: &Planned) -> Option<PathBuf> {
        None
    }
    /// `--force`: outputs that exist are replaced. Without it (and without `--skip-existing`) an
    /// input whose marker exists fails at once, before it is read: its outputs could not be
    /// written.
    fn force(&self) -> bool {
        false
    }
}

/// Pixels the device stage may hold at once across its workers (about 1 GB of working memory):
/// three 8-megapixel images, or one 24-megapixel image on its own.
const PIXELS_IN_FLIGHT: u64 = 26_000_000;

/// A counting semaphore over pixels. An image larger than the whole budget runs alone.
struct PixelBudget {
    used: Mutex<u64>,
    freed: Condvar,
    total: u64,
}

struct Permit<'a> {
    budget: &'a PixelBudget,
    amount: u64,
}

impl PixelBudget {
    fn new(total: u64) -> Self {
        PixelBudget { used: Mutex::new(0), freed: Condvar::new(), total }
    }

    fn acquire(&self, pixels: u64) -> Permit<'_> {
        let amount = pixels.min(self.total);
        let Ok(mut used) = self.used.lock() else {
            return Permit { budget: self, amount: 0 };
        };
        while *used > 0 && *used + amount > self.total {
            used = match self.freed.wait(used) {
                Ok(u) => u,
                Err(_) => return Permit { budget: self, amount: 0 },
            };
        }
        *used += amount;
        Permit { budget: self, amount }
    }
}

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        if let Ok(mut used) = self.budget.used.lock() {
            *used -= self.amount;
        }
        self.budget.freed.notify_all();
    }
}

/// The current device and how many times it was replaced.
struct Slot {
    engine: Option<Arc<dyn Engine>>,
    generation: u64,
}

/// A panic's message.
pub fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

type Decodes = Receiver<(usize, Result<(Decoded, Duration), Cause>)>;

/// The scheduler, holding the device.
pub struct Scheduler<'a> {
    devices: &'a dyn Devices,
    stages: &'a dyn Stages,
    slot: Mutex<Slot>,
    jobs: usize,
    log: &'a Log,
}

impl<'a> Scheduler<'a> {
    /// Open the first device; read and write files.
    pub fn open(devices: &'a dyn Devices, jobs: usize, log: &'a Log) -> Result<Self, straighten::Error> {
        Self::open_with(devices, &Files, jobs, log)
    }

    /// Open the first device; read and write through `stages`.
    pub fn open_with(devices: &'a dyn Devices, stages: &'a dyn Stages, jobs: usize, log: &'a Log) -> Result<Self, straighten::Error> {
        let t = Instant::now();
        let engine = devices.open()?;
        log.verbose(&format!("adapter: {} (ready in {} ms)", engine.describe(), t.elapsed().as_millis()));
        Ok(Scheduler { devices, stages, slot: Mutex::new(Slot { engine: Some(engine), generation: 0 }), jobs: jobs.max(1), log })
    }

    /// Run `work` on the device. A panic fails this piece of work only; a lost device is
    /// replaced (by the first worker to see the loss; `replaced` runs then) and the work is tried
    /// once more on the new one.
    pub fn on_device<R>(&self, work: &dyn Fn(&dyn Engine) -> Result<R, Cause>, replaced: &dyn Fn()) -> Result<R, Cause> {
        let mut attempts = 0;
        loop {
            attempts += 1;
            let (current, generation) = match self.slot.lock() {
                Ok(g) => (g.engine.clone(), g.generation),
                Err(_) => (None, 0),
            };
            let Some(engine) = current else { return Err(Cause::NoDevice) };
            // A panic is a bug, but a batch server must not lose the other images to it.
            let step = std::panic::catch_unwind(AssertUnwindSafe(|| work(engine.as_ref())))
                .unwrap_or_else(|p| Err(Cause::Internal { what: panic_message(p.as_ref()) }));
            if !matches!(step, Err(Cause::Library(straighten::Error::DeviceLost { .. }))) {
                return step;
            }
            if let Ok(mut g) = self.slot.lock() {
                if g.generation == generation {
                    replaced();
                    g.engine = self.devices.open().ok();
                    g.generation += 1;
                    match &g.engine {
                        Some(_) => self.log.info("the GPU device was lost; continuing on a new device"),
                        None => self.log.error("the GPU device was lost and no new one could be created; the remaining images are not processed"),
                    }
                }
            }
            if attempts >= 2 {
                return step;
            }
        }
    }

    /// Decoder threads over `paths[todo[k]]`, in order of `todo`, a few images ahead; they stop
    /// on a stop request.
    fn decoders<'s>(&'s self, scope: &'s std::thread::Scope<'s, '_>, paths: &'s [&'s Path], todo: &'s [usize]) -> Decodes {
        let stages = self.stages;
        let decoders = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 4);
        let (tx, rx) = sync_channel(decoders);
        let next = Arc::new(AtomicUsize::new(0));
        for _ in 0..decoders {
            let (tx, next) = (tx.clone(), next.clone());
            scope.spawn(move || loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = todo.get(k) else { break };
                if stop::requested().is_some() {
                    break;
                }
                let t = Instant::now();
                let r = guarded_decode(stages, paths[i]).map(|img| (img, t.elapsed()));
                if tx.send((i, r)).is_err() {
                    break;
                }
            });
        }
        rx
    }

    /// Decode every file, in order (for a task over all images at once).
    pub fn decode_all(&self, paths: &[&Path]) -> Vec<Result<Decoded, Cause>> {
        let todo: Vec<usize> = (0..paths.len()).collect();
        let mut out: Vec<Option<Result<Decoded, Cause>>> = (0..paths.len()).map(|_| None).collect();
        std::thread::scope(|s| {
            for (i, r) in self.decoders(s, paths, &todo) {
                out[i] = Some(r.map(|(d, _)| d));
            }
        });
        out.into_iter().map(|r| r.unwrap_or(Err(Cause::Internal { what: "an image was not decoded".into() }))).collect()
    }

    /// Run `task` on the inputs `planned[todo[..]]`, writing with two threads, never over one of
    /// `inputs`; the outcomes go to `collector` in input order.
    pub fn each(&self, task: &dyn ImageTask, planned: &[Planned], todo: &[usize], inputs: &Protected, mut collector: Collector) -> Collector {
        let writers = 2;
        let paths: Vec<&Path> = planned.iter().map(|p| p.input.as_path()).collect();
        let (log, stages) = (self.log, self.stages);
        std::thread::scope(|s| {
            let dec_rx = Mutex::new(self.decoders(s, &paths, todo));
            let (out_tx, out_rx) = channel::<(usize, String, Outcome)>();
            let (wr_tx, wr_rx) = sync_channel::<(usize, String, WriteJob)>(writers);
            let wr_rx = Arc::new(Mutex::new(wr_rx));
            for _ in 0..writers {
                let (rx, tx) = (wr_rx.clone(), out_tx.clone());
                s.spawn(move || writer(rx, tx, stages, inputs, log.timings));
            }
            let collect = s.spawn(move || {
                for (i, name, o) in out_rx {
                    collector.push(i, name, o);
                }
                collector
            });
            // Several images in flight on the device stage: the serial parts of one (Canny, the
            // Newton solver, line capture) overlap the parallel parts of another.
            let budget = &PixelBudget::new(PIXELS_IN_FLIGHT);
            std::thread::scope(|gs| {
                for _ in 0..self.jobs {
                    let (wr_tx, out_tx, dec_rx) = (wr_tx.clone(), out_tx.clone(), &dec_rx);
                    gs.spawn(move || loop {
                        let next = dec_rx.lock().ok().and_then(|rx| rx.recv().ok());
                        let Some((i, decoded)) = next else { break };
                        if stop::requested().is_some() {
                            // Drained, not done: the decoders stop and the channel closes.
                            continue;
                        }
                        let p = &planned[i];
                        let name = crate::cli::report::shown_path(&p.input);
                        let (decoded, decode_time) = match decoded {
                            Ok(x) => x,
                            Err(cause) => {
                                let _ = out_tx.send((i, name.clone(), Outcome::failed(&name, &cause)));
                                continue;
                            }
                        };
                        // Bound the memory in flight: a large image waits until it has the
                        // pixel budget to itself, small ones share it.
                        let img = &decoded.image;
                        let _permit = budget.acquire(u64::from(img.width()) * u64::from(img.height()));
                        let step = self.on_device(&|e| task.run(e, p, &name, &decoded, decode_time), &|| task.device_replaced());
                        match step {
                            Ok(Step::Write(job)) => {
                                let _ = wr_tx.send((i, name, job));
                            }
                            Ok(Step::Done(o)) => {
                                let _ = out_tx.send((i, name, o));
                            }
                            Err(cause) => {
                                let _ = out_tx.send((i, name.clone(), Outcome::failed(&name, &cause)));
                            }
                        }
                    });
                }
            });
            drop(wr_tx);
            drop(out_tx);
            // The thread that reports the results panicked (a bug): which images it reported is
            // unknown, so the batch counts every one as failed rather than exit 0.
            collect.join().unwrap_or_else(|_| {
                log.error("internal error (please report): the thread that reports the results stopped; this batch's results are unknown");
                let mut lost = Collector::new(log, false, 0);
                lost.failed = todo.len().max(1);
                lost
            })
        })
    }
}

type WriteQueue = Arc<Mutex<Receiver<(usize, String, WriteJob)>>>;

fn writer(rx: WriteQueue, tx: Sender<(usize, String, Outcome)>, stages: &dyn Stages, inputs: &Protected, timings: bool) {
    loop {
        let next = {
            let Ok(guard) = rx.lock() else { return };
            guard.recv()
        };
        let Ok((index, name, job)) = next else { return };
        let t = Instant::now();
        let outcome = match guarded_write(stages, &job, inputs) {
            Ok(_) => Outcome::Done {
                message: job.message,
                json: job.json,
                timings: job.timings.map(|s| if timings { format!("{s}, encode+write {} ms", t.elapsed().as_millis()) } else { s }),
            },
            Err(cause) => Outcome::failed(&name, &cause),
        };
        if tx.send((index, name, outcome)).is_err() {
            return;
        }
    }
}
