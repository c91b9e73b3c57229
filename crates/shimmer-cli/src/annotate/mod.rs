//! `shimmer annotate`: make multiple-track ground truth in a browser, the way the paper's
//! MATLAB app does (Ferrante, Gilles and Parameswaran): click an object's centre on a few
//! keyframes, positions and sizes are interpolated between them ([`model`]). A small HTTP
//! server on 127.0.0.1 ([`server`]) serves the page and the frames and writes GT.txt
//! (MOTChallenge text) and the keyframes (`GT.txt.keys.json`) atomically on every save.
//!
//! Frame numbers in GT.txt count the frames of the selection: with `--frames 10:`, input
//! frame 10 is GT frame 1, as for every other output of shimmer.

pub use shimmer_cli::annotate::model;
pub mod server;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use shimmer::io::mot::read_mot;
use shimmer::io::{Sequence, SourceKind};

use crate::common::{bad_input, BadInput, Context, InputArgs};
use model::{Annotations, TrackDoc};

pub const EXAMPLES: &str = "\
Examples:
  shimmer annotate clip/ --out clip-gt.txt             start from nothing, open the printed URL
  shimmer annotate clip.mp4 --out gt.txt --open        and open it in the default browser
  shimmer annotate clip/ --out gt.txt --truth old.txt  edit an existing ground truth
  shimmer annotate clip/ --out gt.txt --from-tracks run/tracks.txt
                                                       correct shimmer's own tracks

In the page: click = keyframe centre of the current track, drag a corner = resize, Alt+click =
pick the track under the pointer, ←/→ (Shift: ±10) move, Space plays, the wheel zooms, a
drag pans, N new track, D new don't-care region, E the object is absent from this frame on,
Delete removes the keyframe, Ctrl+Z / Ctrl+Y undo / redo, Ctrl+S saves (autosave is on);
? lists every key. Saving writes GT.txt and GT.txt.keys.json (the keyframes, so editing
resumes exactly); when the keys file exists it is what is loaded.";

/// `shimmer annotate` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames or a video file.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: InputArgs,
    /// Ground truth to write (MOTChallenge text); the keyframes go beside it, in
    /// OUT.keys.json. An existing OUT without a keys file is loaded to be edited.
    #[arg(long, short, value_name = "GT.txt")]
    pub out: PathBuf,
    /// Start from this ground truth (its rows become keyframes; conf 0 rows become don't-care
    /// regions). Ignored when OUT.keys.json exists.
    #[arg(long, value_name = "EXISTING.txt", conflicts_with = "from_tracks")]
    pub truth: Option<PathBuf>,
    /// Start from shimmer's tracks (a run's tracks.txt) to correct them. Ignored when
    /// OUT.keys.json exists.
    #[arg(long, value_name = "RUN/tracks.txt")]
    pub from_tracks: Option<PathBuf>,
    /// Port to listen on (127.0.0.1 only); a free one when left out.
    #[arg(long, value_name = "N")]
    pub port: Option<u16>,
    /// Open the page in the default browser (with xdg-open).
    #[arg(long)]
    pub open: bool,
}

/// The keys file (`GT.txt.keys.json`): the sequence it was made for, and the tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeysFile {
    /// Always [`KEYS_FORMAT`].
    pub format: String,
    /// Always [`KEYS_VERSION`].
    pub version: u32,
    /// The input as given (for people; not checked).
    pub input: String,
    /// Frames selected.
    pub frames: usize,
    /// Width of the frames after crop and scale.
    pub width: usize,
    /// Height of the frames after crop and scale.
    pub height: usize,
    /// First input frame of the selection (`--frames START:`).
    pub first_frame: usize,
    /// `--crop X,Y,W,H`, if any.
    pub crop: Option<[usize; 4]>,
    /// `--scale`.
    pub scale: f64,
    /// The tracks.
    #[serde(default)]
    pub tracks: Vec<TrackDoc>,
}

/// The `format` of a keys file.
pub const KEYS_FORMAT: &str = "shimmer-annotate-keys";
/// The `version` of a keys file.
pub const KEYS_VERSION: u32 = 1;

impl KeysFile {
    fn describe(seq: &Sequence) -> Self {
        let (h, w) = seq.dim();
        let o = seq.options();
        KeysFile {
            format: KEYS_FORMAT.into(),
            version: KEYS_VERSION,
            input: seq.path().display().to_string(),
            frames: seq.len(),
            width: w,
            height: h,
            first_frame: o.frames.start,
            crop: o.crop.map(|c| [c.x, c.y, c.w, c.h]),
            scale: o.scale,
            tracks: Vec::new(),
        }
    }

    /// This header with these tracks.
    pub fn with_tracks(&self, tracks: Vec<TrackDoc>) -> Self {
        KeysFile { tracks, ..self.clone() }
    }

    /// Whether both describe the same frames (the input's name aside: folders move).
    fn same_frames(&self, other: &KeysFile) -> bool {
        (
            self.frames,
            self.width,
            self.height,
            self.first_frame,
            self.crop,
            self.scale,
        ) == (
            other.frames,
            other.width,
            other.height,
            other.first_frame,
            other.crop,
            other.scale,
        )
    }

    fn summary(&self) -> String {
        let crop = match self.crop {
            Some([x, y, w, h]) => format!("crop {x},{y},{w},{h}"),
            None => "no crop".into(),
        };
        format!(
            "{} frames of {}×{} from input frame {}, {crop}, scale {}",
            self.frames, self.width, self.height, self.first_frame, self.scale
        )
    }
}

/// The keys file of a ground-truth file: `GT.txt` → `GT.txt.keys.json`.
pub fn keys_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".keys.json");
    out.with_file_name(name)
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let seq = args.read.open(&args.input)?;
    check_out(&args.out, &args.input)?;
    let keys_path = keys_path(&args.out);
    let meta = KeysFile::describe(&seq);
    let ann = load(ctx, &args, &seq, &meta, &keys_path)?;

    let crate::loopback::Loopback { server, port, hosts } = crate::loopback::Loopback::listen(args.port)?;
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("cannot handle Ctrl+C")?;
    }

    let is_video = matches!(seq.source(), SourceKind::Video { .. });
    let (frames, (h, w)) = (seq.len(), seq.dim());
    let app = Arc::new(server::App {
        seq: seq.clone(),
        out: args.out.clone(),
        keys_path: keys_path.clone(),
        keys_meta: meta,
        state: Mutex::new((ann, 0)),
        hosts,
        cache: server::FrameCache::default(),
    });
    let url = format!("http://127.0.0.1:{port}/");
    println!("{url}");
    ctx.say(format!(
        "annotate: {} ({frames} frames, {w}×{h}); saves go to {} and {}; open {url} in a browser, Ctrl+C stops",
        args.input.display(),
        args.out.display(),
        keys_path.display()
    ));
    if args.open {
        open_browser(ctx, &url);
    }
    if is_video {
        server::prefill(&app, stop.clone());
    }
    server::serve(app.clone(), server, 4, stop);
    let revision = app.state().1;
    ctx.say(if revision == 0 {
        "annotate: stopped; nothing was saved in this session".to_string()
    } else {
        format!("annotate: stopped; {} saved {revision} time(s)", args.out.display())
    });
    Ok(())
}

/// Refuses an OUT that is a folder or lies in the input folder; creates OUT's folder.
fn check_out(out: &Path, input: &Path) -> anyhow::Result<()> {
    if out.is_dir() {
        return Err(bad_input(format!(
            "--out {}: is a folder; give the ground-truth file to write (e.g. gt.txt)",
            out.display()
        )));
    }
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(parent).with_context(|| format!("--out {}: cannot create its folder", out.display()))?;
    let (Ok(parent), Ok(input)) = (parent.canonicalize(), input.canonicalize()) else {
        return Ok(());
    };
    let inside = if input.is_dir() {
        parent.starts_with(&input)
    } else {
        out.file_name().is_some_and(|n| parent.join(n) == input)
    };
    if inside {
        return Err(bad_input(format!(
            "--out {}: refusing to write into the input {}; choose another --out",
            out.display(),
            input.display()
        )));
    }
    Ok(())
}

/// The annotations to start from: the keys file if it exists, else `--truth`, else
/// `--from-tracks`, else an existing OUT, else nothing.
fn load(ctx: &Context, args: &Args, seq: &Sequence, meta: &KeysFile, keys: &Path) -> anyhow::Result<Annotations> {
    let frames = seq.len();
    if keys.exists() {
        for (flag, given) in [("--truth", &args.truth), ("--from-tracks", &args.from_tracks)] {
            if given.is_some() {
                ctx.say(format!(
                    "annotate: {flag} ignored: resuming from {} (move it away to start over)",
                    keys.display()
                ));
            }
        }
        let text = std::fs::read_to_string(keys).with_context(|| format!("cannot read {}", keys.display()))?;
        let file: KeysFile = serde_json::from_str(&text)
            .map_err(|e| bad_input(format!("{}: not a keys file of shimmer annotate: {e}", keys.display())))?;
        if file.format != KEYS_FORMAT || file.version != KEYS_VERSION {
            return Err(bad_input(format!(
                "{}: format {:?} version {} is not {KEYS_FORMAT:?} version {KEYS_VERSION}",
                keys.display(),
                file.format,
                file.version
            )));
        }
        if !file.same_frames(meta) {
            return Err(bad_input(format!(
                "{}: made for {}, but this input gives {}; use the same --frames/--crop/--scale, or move the keys file away to start over",
                keys.display(),
                file.summary(),
                meta.summary()
            )));
        }
        let ann = Annotations::from_docs(file.tracks, frames)
            .map_err(|e| BadInput(format!("{}: {}", keys.display(), e.0)))?;
        ctx.say(format!(
            "annotate: resuming {} tracks from {}",
            ann.tracks.len(),
            keys.display()
        ));
        return Ok(ann);
    }
    let (path, gt) = match (&args.truth, &args.from_tracks) {
        (Some(t), _) => (t.clone(), true),
        (None, Some(t)) => (t.clone(), false),
        (None, None) if args.out.is_file() => {
            ctx.say(format!(
                "annotate: {} exists without a keys file: loading it to edit",
                args.out.display()
            ));
            (args.out.clone(), true)
        }
        (None, None) => return Ok(Annotations::default()),
    };
    let file = read_mot(&path)?;
    let ann = Annotations::from_mot(&file.rows, frames, gt, &path)?;
    ctx.say(format!(
        "annotate: {} tracks from {} ({} rows)",
        ann.tracks.len(),
        path.display(),
        file.rows.len()
    ));
    Ok(ann)
}

fn open_browser(ctx: &Context, url: &str) {
    use std::process::{Command, Stdio};
    match Command::new("xdg-open")
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
    {
        Ok(mut child) => {
            // Wait for it on the side (no zombie), and say so when it could not open anything.
            let (quiet, url) = (ctx.quiet, url.to_string());
            std::thread::spawn(move || match child.wait() {
                Ok(st) if !st.success() && !quiet => {
                    eprintln!("annotate: --open: xdg-open failed ({st}); open {url} yourself")
                }
                _ => {}
            });
        }
        Err(e) => ctx.say(format!(
            "annotate: --open: cannot run xdg-open ({e}); open {url} yourself"
        )),
    }
}
