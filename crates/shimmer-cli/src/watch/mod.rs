//! `shimmer watch`: the pipeline on a clip, a video or a camera's stream, shown live on a
//! page of a loopback web server: the annotated frames as their results become final (an
//! MJPEG stream), the tracks of the shown frame, frames per second and latency.
//!
//! It runs what `detect` runs: the configuration is read by the same flags and file
//! ([`crate::detect::PipelineArgs`]), the frames go through the same
//! [`shimmer::pipeline::Stream`], and with `--out` the run is [`crate::detect::detect_frames`]
//! itself (as `detect --no-report`), told of each update ([`crate::detect::Observer`]); so
//! the tracks shown are the tracks `detect` writes. Results lag the input by the stream's
//! window: the page shows the newest frame whose results are final ([`view`]).

pub mod server;
pub mod view;

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shimmer::core::Image;
use shimmer::io::run_record::RunRecord;
use shimmer::io::{PipeFrames, Sequence};
use shimmer::pipeline::{Collect, Pipeline, PipelineConfig, StreamUpdate};

use crate::common::{bad_input, Context, InputArgs};
use crate::detect::{FrameIter, PipelineArgs};
use view::{Painter, View};

pub const EXAMPLES: &str = "\
Examples:
  shimmer watch clip.mp4                               open the printed URL in a browser
  shimmer watch clip/ --rate 25 --port 8080            a folder of frames at 25 frames per second
  shimmer watch clip.mp4 --out run/                    and write what `detect --no-report` writes
  ffmpeg -i rtsp://camera/stream -f yuv4mpegpipe - | shimmer watch -
                                                       a camera, through ffmpeg
  shimmer watch clip/ --wait --exit-when-done          start with the first viewer, stop after the end

The page shows the newest frame whose results are final (they lag the input by the stream's
window, `--window`), with its tracks' boxes and ids, the tracks' boxes and velocities,
frames per second and the latency. Ctrl+C stops.";

/// `shimmer watch` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames, a video file, or `-` for standard input (YUV4MPEG2 as
    /// `ffmpeg … -f yuv4mpegpipe -` writes it, or any format with `--input-format`).
    pub input: PathBuf,
    /// The format of standard input for ffmpeg to read (`-f` of ffmpeg: mpegts, h264,
    /// matroska, … or `auto`); without it, standard input must be YUV4MPEG2.
    #[arg(long, value_name = "FMT")]
    pub input_format: Option<String>,
    #[command(flatten)]
    pub read: InputArgs,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Also write what `detect --no-report` writes (tracks, detections, run.json) into DIR.
    #[arg(long, short, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Port to listen on (127.0.0.1 only); 0: a free one. The page's URL is printed.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub port: u16,
    /// Read the input no faster than this many frames per second (a file played at its
    /// camera's pace); without it, as fast as the pipeline takes them.
    #[arg(long, value_name = "FPS")]
    pub rate: Option<f64>,
    /// Read nothing until the page (or the stream, state or frame) is first asked for.
    #[arg(long)]
    pub wait: bool,
    /// Stop once the input has ended and a viewer has seen the end (the final state
    /// answered and, when the page was loaded, its stream given the last frame); without
    /// it, the page is served until Ctrl+C.
    #[arg(long)]
    pub exit_when_done: bool,
    /// Run even when the memory the run needs (estimated from the frame size and the window)
    /// exceeds what is available.
    #[arg(long)]
    pub no_memory_check: bool,
}

/// The input, opened and checked.
enum Input {
    File(Sequence),
    Pipe(PipeFrames),
}

/// Opens the input, fits the default windows to its frame size as `detect` does
/// ([`crate::detect::fit_windows`]), and checks every stage's plan for its shape.
fn open(ctx: &Context, args: &Args, cfg: PipelineConfig) -> anyhow::Result<(Input, PipelineConfig, Pipeline)> {
    let fit = |cfg: PipelineConfig, frames: Option<usize>, dim| {
        crate::detect::fit_windows(ctx, &args.pipeline, cfg, frames, dim, false)
    };
    if args.input == Path::new("-") {
        let name = shimmer::io::pipe::STDIN_NAME;
        let frames = PipeFrames::stdin(args.input_format.as_deref(), &args.read.read_options())?;
        let (cfg, pipeline) = fit(cfg, None, frames.dim())?;
        let window = match pipeline.config().stream.window {
            0 => 64,
            w => w,
        };
        pipeline
            .check(window + 1, frames.dim())
            .map_err(|e| bad_input(format!("{name}: {e}")))?;
        return Ok((Input::Pipe(frames), cfg, pipeline));
    }
    if args.input_format.is_some() {
        return Err(bad_input(format!(
            "--input-format is for standard input (`-`), not {}",
            args.input.display()
        )));
    }
    let seq = args.read.open(&args.input)?;
    seq.require_frames(shimmer::pipeline::MIN_FRAMES)?;
    let (cfg, pipeline) = fit(cfg, Some(seq.len()), seq.dim())?;
    pipeline
        .check(seq.len(), seq.dim())
        .map_err(|e| bad_input(format!("{}: {e}", args.input.display())))?;
    if !args.no_memory_check {
        crate::detect::check_memory(&pipeline, &args.input, seq.len(), seq.dim())?;
    }
    Ok((Input::File(seq), cfg, pipeline))
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let cfg = args.pipeline.config()?;
    if let Some(r) = args.rate.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(bad_input(format!(
            "--rate {r}: must be a number of frames per second above 0"
        )));
    }
    let (mut input, cfg, pipeline) = open(ctx, &args, cfg)?;
    let dir = match (&args.out, &input) {
        (None, _) => None,
        (Some(out), Input::File(_)) => Some(shimmer::io::prepare_out_dir(out, &[&args.input])?),
        (Some(out), Input::Pipe(_)) => Some(shimmer::io::prepare_out_dir(out, &[])?),
    };
    let (dim, total, fps) = match &input {
        Input::File(seq) => (seq.dim(), Some(seq.len()), seq.info().fps),
        Input::Pipe(p) => (p.dim(), None, None),
    };
    let loopback = crate::loopback::Loopback::listen((args.port != 0).then_some(args.port))?;
    let url = loopback.url();

    let view = Arc::new(View::default());
    let name = match &input {
        Input::File(_) => args.input.display().to_string(),
        Input::Pipe(_) => shimmer::io::pipe::STDIN_NAME.to_string(),
    };
    let painter = RefCell::new(Painter::new(view.clone(), name.clone(), dim, total));
    let stop_server = Arc::new(AtomicBool::new(false));
    let app = Arc::new(server::App {
        view: view.clone(),
        hosts: loopback.hosts.clone(),
        stop: stop_server.clone(),
    });
    crate::detect::catch_stop();
    let server_thread = {
        let (server, stop) = (loopback.server.clone(), stop_server.clone());
        std::thread::spawn(move || crate::loopback::serve(server, 4, stop, move |req| server::handle(&app, req)))
    };
    println!("{url}");
    ctx.say(format!(
        "watch: {name} ({}×{}{}); open {url} in a browser, Ctrl+C stops",
        dim.1,
        dim.0,
        total.map_or(String::new(), |n| format!(", {n} frames"))
    ));
    let stop_all = |result: anyhow::Result<()>| {
        stop_server.store(true, Ordering::SeqCst);
        view.change(|_| {});
        let _ = server_thread.join();
        result
    };

    if args.wait {
        ctx.say("watch: waiting for the first viewer");
        while view.lock().viewers == 0 {
            if crate::detect::stop_requested() {
                return stop_all(Ok(()));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    // The run's record (`--out`), made before the input is read.
    let mut record = match (&dir, &input) {
        (None, _) => None,
        (Some(_), Input::File(seq)) => {
            let mut r = RunRecord::start(serde_json::to_value(&cfg)?);
            r.inputs.push(crate::detect::fingerprint(seq)?);
            Some(r)
        }
        (Some(_), Input::Pipe(_)) => {
            let mut r = RunRecord::start(serde_json::to_value(&cfg)?);
            r.results.insert("input".into(), name.clone().into());
            Some(r)
        }
    };

    // Frames as read: paced by --rate, and shown to the painter before the stream takes them.
    let period = args.rate.map(|r| Duration::from_secs_f64(1.0 / r));
    let mut next_at: Option<Instant> = None;
    let raw: FrameIter<'_> = match &mut input {
        Input::File(seq) => Box::new(seq.frames().map(|f| f.map_err(anyhow::Error::from))),
        Input::Pipe(p) => Box::new(p.by_ref().map(|f| f.map_err(anyhow::Error::from))),
    };
    let painter_ref = &painter;
    let frames: FrameIter<'_> = Box::new(raw.enumerate().map(move |(k, f)| {
        if let Some(p) = period {
            let now = Instant::now();
            if let Some(t) = next_at.filter(|t| *t > now) {
                std::thread::sleep(t - now);
            }
            next_at = Some(next_at.map_or(now, |t| t.max(now)) + p);
        }
        let f: Image = f?;
        painter_ref.borrow_mut().frame_read(k, &f);
        Ok(f)
    }));

    let result = match &dir {
        None => run_stream(ctx, &pipeline, frames, &painter, total),
        Some(dir) => {
            let observer = Observing(&painter, RefCell::new(None));
            let title = args
                .input
                .file_name()
                .map_or("run".into(), |n| n.to_string_lossy().into_owned());
            let run = crate::detect::detect_frames(
                ctx,
                dir,
                crate::detect::Frames {
                    frames,
                    total,
                    dim,
                    fps,
                    again: None,
                },
                &pipeline,
                None,
                record.as_mut().expect("made with --out"),
                &crate::detect::Outputs {
                    save_stages: false,
                    report: false,
                    masks: false,
                    title: &title,
                    frame_offset: 0,
                    shard_filter: None,
                    jsonl: None,
                    checkpoints: None,
                    resume: None,
                    observer: Some(&observer),
                },
            );
            match (run, observer.1.into_inner()) {
                (Err(e), _) | (Ok(_), Some(e)) => Err(e),
                (Ok((summary, _)), None) => {
                    ctx.say(format!(
                        "watch: {} track(s), {} detection(s) in {} frame(s) written to {}",
                        summary.tracks,
                        summary.detections,
                        summary.frames,
                        dir.display()
                    ));
                    Ok(())
                }
            }
        }
    };
    let mut painter = painter.into_inner();
    if let Err(e) = result {
        painter.finish(Some(crate::common::one_line(&e)));
        return stop_all(Err(e));
    }
    if crate::detect::stop_requested() {
        ctx.say("watch: stopped by Ctrl+C before the input's end");
        return stop_all(Ok(()));
    }
    painter.finish(None);
    let kept = view.lock().state.tracks_kept;
    ctx.say(format!(
        "watch: the input has ended ({kept} track(s) kept); {}",
        if args.exit_when_done {
            "stopping once a viewer has seen the end"
        } else {
            "the page stays up until Ctrl+C"
        }
    ));
    let done = || args.exit_when_done && view.end_seen();
    while !(crate::detect::stop_requested() || done()) {
        std::thread::sleep(Duration::from_millis(50));
    }
    stop_all(Ok(()))
}

/// Tells the painter of `detect_frames`'s updates; keeps the first error of the painter
/// (a JPEG that could not be encoded), which ends the run after `detect_frames`.
struct Observing<'a>(&'a RefCell<Painter>, RefCell<Option<anyhow::Error>>);

impl crate::detect::Observer for Observing<'_> {
    fn update(&self, update: &StreamUpdate, frames_in: usize) {
        if let Err(e) = self.0.borrow_mut().update(update, frames_in) {
            self.1.borrow_mut().get_or_insert(e);
        }
    }
}

/// The stream without outputs: every frame in, every update to the painter, until the
/// input ends or Ctrl+C.
fn run_stream(
    ctx: &Context,
    pipeline: &Pipeline,
    mut frames: FrameIter<'_>,
    painter: &RefCell<Painter>,
    total: Option<usize>,
) -> anyhow::Result<()> {
    let mut stream = pipeline.stream(
        0,
        Collect {
            stages: false,
            stages_before: None,
        },
    )?;
    let bar = ctx.progress();
    bar.0.set_style(
        indicatif::ProgressStyle::with_template(if total.is_some() {
            "{msg:>8} [{bar:30}] {pos}/{len} frames, {per_sec}, eta {eta}"
        } else {
            "{msg:>8} {pos} frames, {per_sec}, {elapsed_precise}"
        })
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.0.set_length(total.unwrap_or(0) as u64);
    bar.0.set_message("watch");
    let mut frames_in = 0;
    while !crate::detect::stop_requested() {
        let Some(frame) = frames.next() else { break };
        frames_in += 1;
        let u = stream.push_frame(frame?)?;
        painter.borrow_mut().update(&u, frames_in)?;
        bar.0.inc(1);
    }
    bar.0.finish_and_clear();
    let (u, _) = stream.finish()?;
    painter.borrow_mut().update(&u, frames_in)
}
