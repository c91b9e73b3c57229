//! The pictures a run leaves in `figures/`, made from data already in memory (never by
//! recomputing flow), and the report page that shows them.

use std::path::Path;

use anyhow::Context as _;
use image::{Rgb, RgbImage};
use shimmer::core::{Flow, FlowVolume, Image, Track};
use shimmer::io::mot::MotRow;
use shimmer::io::write_bytes_atomic;
use shimmer::pipeline::PipelineOutput;
use shimmer::viz::report::Figure;
use shimmer::viz::{
    annotate_frame, colour_map, draw_quiver, encode_gif, grey_to_rgb, histogram_plot, hstack, label_tile,
    threshold_plot, xt_slice, yt_slice, Annotation, FrameStats, TrackMark,
};

/// A flow field in the Middlebury colour coding, `max` px/frame at full saturation.
pub fn flow_to_rgb(flow: &Flow, max: f32) -> RgbImage {
    let a = shimmer::viz::colorwheel::flow_to_rgb(flow, max);
    let (h, w, _) = a.dim();
    RgbImage::from_raw(w as u32, h as u32, a.iter().copied().collect()).expect("h × w × 3 bytes")
}

/// Saves an RGB image as PNG, atomically.
pub fn save_png(path: &Path, img: &RgbImage) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot encode PNG", path.display()))?;
    Ok(write_bytes_atomic(path, &bytes)?)
}

/// Track marks for frame `k`: the box of every track present, with its trail of the last
/// `trail` centres.
pub fn marks_at(tracks: &[Track], k: usize, trail: usize) -> Vec<TrackMark> {
    tracks
        .iter()
        .filter_map(|t| {
            let i = t.states.iter().position(|s| s.frame == k)?;
            let from = i.saturating_sub(trail);
            Some(TrackMark {
                id: t.id,
                bbox: t.states[i].bbox,
                trail: t.states[from..=i].iter().map(|s| s.bbox.centre()).collect(),
            })
        })
        .collect()
}

/// Ground-truth boxes of frame `k` (don't-care regions excluded).
pub fn truth_at(truth: Option<&[MotRow]>, k: usize) -> Vec<(i64, shimmer::core::BBox)> {
    truth
        .unwrap_or(&[])
        .iter()
        .filter(|r| r.frame == k && !r.is_dont_care())
        .map(|r| (r.id, r.bbox))
        .collect()
}

/// Annotated frames (boxes, ids, trails, ground truth) for the whole sequence.
pub fn annotated_frames(frames: &[Image], tracks: &[Track], truth: Option<&[MotRow]>) -> Vec<RgbImage> {
    frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            annotate_frame(
                f,
                &Annotation {
                    tracks: marks_at(tracks, k, 15),
                    truth: truth_at(truth, k),
                    caption: Some(format!("frame {}", k + 1)),
                },
            )
        })
        .collect()
}

fn max_magnitude(vols: &[&FlowVolume]) -> f32 {
    vols.iter()
        .flat_map(|v| v.as_complex().iter().map(|z| z.norm()))
        .filter(|m| m.is_finite())
        .fold(0.0, f32::max)
        .max(1e-6)
}

/// The frame to show in the stage strip: the one with most track boxes (the middle one when
/// nothing was tracked).
fn showcase_frame(out: &PipelineOutput, n_fields: usize) -> usize {
    let mut count = vec![0usize; n_fields];
    for t in &out.tracks {
        for s in &t.states {
            if s.frame < n_fields {
                count[s.frame] += 1;
            }
        }
    }
    let best = count.iter().copied().max().unwrap_or(0);
    if best == 0 {
        n_fields / 2
    } else {
        // The middle-most of the frames with the most boxes: stable and representative.
        let frames: Vec<usize> = (0..n_fields).filter(|&k| count[k] == best).collect();
        frames[frames.len() / 2]
    }
}

/// The row for the x–t slices: the mean centre row of the longest track, else the middle.
fn slice_row(out: &PipelineOutput, h: usize) -> usize {
    out.tracks
        .iter()
        .max_by_key(|t| (t.states.len(), std::cmp::Reverse(t.id)))
        .map(|t| t.states.iter().map(|s| s.bbox.centre().1).sum::<f64>() / t.states.len() as f64)
        .map_or(h / 2, |y| (y.round().max(0.0) as usize).min(h - 1))
}

/// The column for the y–t slices: the mean centre column of the longest track, else the
/// middle.
fn slice_col(out: &PipelineOutput, w: usize) -> usize {
    out.tracks
        .iter()
        .max_by_key(|t| (t.states.len(), std::cmp::Reverse(t.id)))
        .map(|t| t.states.iter().map(|s| s.bbox.centre().0).sum::<f64>() / t.states.len() as f64)
        .map_or(w / 2, |x| (x.round().max(0.0) as usize).min(w - 1))
}

/// Writes every figure of a run into `dir/figures/` and the annotated GIF (and MP4 when ffmpeg
/// exists) into `dir`, returning the figures for the report.
pub fn write_figures(
    dir: &Path,
    frames: &[Image],
    out: &PipelineOutput,
    truth: Option<&[MotRow]>,
) -> anyhow::Result<Vec<Figure>> {
    let fig_dir = dir.join("figures");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("{}: cannot create folder", fig_dir.display()))?;
    let mut figures = Vec::new();
    let n_fields = out.volumes.flow.len();
    let (h, w) = frames[0].dim();

    // Stage strip: frame | V | M | V_c | u | v, one colour scale for the flows.
    let k = showcase_frame(out, n_fields);
    let v = &out.volumes;
    let mut vols: Vec<(&str, &FlowVolume)> = vec![
        ("flow V", &v.flow),
        ("camera model M", &v.camera),
        ("compensated V_c", &v.compensated),
    ];
    if let (Some(c), Some(t)) = (&v.cartoon, &v.texture) {
        vols.push(("cartoon u", c));
        vols.push(("texture v", t));
    }
    let max = max_magnitude(&vols.iter().map(|(_, v)| *v).collect::<Vec<_>>()[..3.min(vols.len())]);
    let mut tiles = vec![label_tile(
        &annotate_frame(
            &frames[k],
            &Annotation {
                tracks: marks_at(&out.tracks, k, 0),
                truth: truth_at(truth, k),
                caption: None,
            },
        ),
        &format!("frame {}", k + 1),
    )];
    for (name, vol) in &vols {
        tiles.push(label_tile(&flow_to_rgb(&vol.field(k), max), name));
    }
    let name = format!("figures/stages_{:04}.png", k + 1);
    save_png(&dir.join(&name), &hstack(&tiles, 6))?;
    figures.push(Figure {
        path: name,
        caption: format!(
            "Stages at frame {} (flow colours on one scale, {:.2} px/frame at full saturation)",
            k + 1,
            max
        ),
    });

    // Space–time slices through the object's row.
    let row = slice_row(out, h);
    let mut slices = Vec::new();
    let mut slice_vols: Vec<(&str, &FlowVolume)> = vec![("|V_c|", &v.compensated)];
    if let (Some(c), Some(t)) = (&v.cartoon, &v.texture) {
        slice_vols.push(("|u|", c));
        slice_vols.push(("|v|", t));
    }
    let smax = max_magnitude(&slice_vols.iter().map(|(_, v)| *v).collect::<Vec<_>>());
    let col = slice_col(out, w);
    let mut yt = Vec::new();
    for (name, vol) in &slice_vols {
        let m = vol.magnitude();
        slices.push(label_tile(&colour_map(&xt_slice(&m, row), smax), name));
        yt.push(label_tile(&colour_map(&yt_slice(&m, col), smax), name));
    }
    save_png(&dir.join("figures/slices_xt.png"), &hstack(&slices, 6))?;
    figures.push(Figure {
        path: "figures/slices_xt.png".into(),
        caption: format!("x–t slices through row {row} (time downwards): an object is a streak, turbulence is noise"),
    });
    save_png(&dir.join("figures/slices_yt.png"), &hstack(&yt, 6))?;
    figures.push(Figure {
        path: "figures/slices_yt.png".into(),
        caption: format!("y–t slices through column {col} (time downwards)"),
    });

    // Threshold over time.
    let detected = |k: usize| out.detections.iter().filter(|d| d.frame == k).count();
    let stats: Vec<FrameStats> = (0..n_fields)
        .map(|k| FrameStats {
            frame: k,
            threshold: out.thresholds.get(k).copied().unwrap_or(0.0) as f32,
            peak: out.peaks.get(k).copied().unwrap_or(0.0),
            detections: detected(k),
        })
        .collect();
    save_png(&dir.join("figures/threshold.png"), &threshold_plot(&stats, 800, 320))?;
    figures.push(Figure {
        path: "figures/threshold.png".into(),
        caption: "Threshold T_i = mean + k·σ over the past frames, and the peak magnitude detection ran on".into(),
    });

    // The magnitude histogram of the showcase field with its threshold (what detection ran on).
    let on = v.cartoon.as_ref().unwrap_or(&v.compensated);
    let mags: Vec<f32> = on.plane(k).iter().map(|z| z.norm()).collect();
    let thr = out.thresholds.get(k).copied().unwrap_or(0.0) as f32;
    save_png(
        &dir.join("figures/histogram.png"),
        &histogram_plot(&mags, thr, 640, 320),
    )?;
    figures.push(Figure {
        path: "figures/histogram.png".into(),
        caption: format!(
            "Magnitudes detection ran on at frame {}, and the threshold T_i (red)",
            k + 1
        ),
    });

    // Quiver of the compensated flow over the frame.
    let mut q = grey_to_rgb(&frames[k]);
    let vc: Flow = v.compensated.field(k);
    let step = (w.max(h) / 40).max(4);
    let scale = (step as f32 * 0.8 / vc.max_magnitude().max(1e-6)).min(20.0);
    draw_quiver(&mut q, &vc, step, scale, Rgb([255, 210, 0]));
    save_png(
        &dir.join("figures/quiver.png"),
        &label_tile(&q, &format!("V_c at frame {} (arrows ×{scale:.1})", k + 1)),
    )?;
    figures.push(Figure {
        path: "figures/quiver.png".into(),
        caption: "Compensated flow as arrows".into(),
    });

    save_png(
        &dir.join("figures/tracks.png"),
        &tracks_overview(&frames[0], &out.tracks),
    )?;
    figures.push(Figure {
        path: "figures/tracks.png".into(),
        caption: "Every reported track: its whole path and its last box, over the first frame".into(),
    });

    // The annotated sequence.
    let anim = annotated_frames(frames, &out.tracks, truth);
    write_bytes_atomic(&dir.join("annotated.gif"), &encode_gif(&anim, 10))?;
    figures.push(Figure {
        path: "annotated.gif".into(),
        caption: "Tracks (colours, ids, trails) and ground truth (white) on every frame".into(),
    });
    if shimmer::io::ffmpeg_available() {
        write_mp4(&dir.join("annotated.mp4"), &anim)?;
    }
    Ok(figures)
}

/// Encodes RGB frames as an H.264 MP4 (10 fps) through ffmpeg, atomically.
pub fn write_mp4(path: &Path, frames: &[RgbImage]) -> anyhow::Result<()> {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let Some(first) = frames.first() else { return Ok(()) };
    // H.264 in yuv420p needs even sides: pad by one pixel where needed.
    let (w, h) = first.dimensions();
    let tmp = path.with_file_name(format!(".{}.tmp-shimmer.mp4", std::process::id()));
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
        .arg(format!("{w}x{h}"))
        .args([
            "-r",
            "10",
            "-i",
            "-",
            "-vf",
            "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-pix_fmt",
            "yuv420p",
        ])
        .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "20"])
        .arg(&tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot start ffmpeg")?;
    {
        let mut stdin = child.stdin.take().expect("stdin was piped");
        for f in frames {
            stdin.write_all(f.as_raw()).context("ffmpeg stopped reading frames")?;
        }
    }
    let out = child.wait_with_output()?;
    if !out.status.success() {
        let _ = std::fs::remove_file(&tmp);
        anyhow::bail!(
            "{}: ffmpeg failed: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr).lines().next().unwrap_or("")
        );
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}

/// Every reported track over one frame: its whole path and its last box.
pub fn tracks_overview(frame: &Image, tracks: &[Track]) -> RgbImage {
    annotate_frame(
        frame,
        &Annotation {
            tracks: tracks
                .iter()
                .filter_map(|t| {
                    let last = t.states.last()?;
                    Some(TrackMark {
                        id: t.id,
                        bbox: last.bbox,
                        trail: t.states.iter().map(|s| s.bbox.centre()).collect(),
                    })
                })
                .collect(),
            truth: Vec::new(),
            caption: Some(format!("{} track(s)", tracks.len())),
        },
    )
}
