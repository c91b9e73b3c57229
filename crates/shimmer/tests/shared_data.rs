//! Reads every file under `../shared/data` that shimmer's formats cover. Each test skips with
//! a message when the data folder is absent (it is not part of the repository).

use std::path::{Path, PathBuf};

use shimmer::io::flo::read_flo;
use shimmer::io::mot::{format_mot, read_mot};
use shimmer::io::{read_image, ReadOptions, Sequence};

mod common;
use common::data;

fn files_with(dir: &Path, exts: &[&str], out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files_with(&p, exts, out);
        } else if p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| exts.contains(&e.to_ascii_lowercase().as_str()))
        {
            out.push(p);
        }
    }
}

#[test]
fn every_flo_file_has_the_size_of_its_frames() {
    let Some(data) = data() else { return };
    let mut flos = Vec::new();
    files_with(&data.join("flow"), &["flo"], &mut flos);
    assert!(
        flos.len() >= 11,
        "expected the 8 Middlebury and 3 classic .flo files, found {}",
        flos.len()
    );
    for f in flos {
        let flow = read_flo(&f).unwrap();
        let dir = f.parent().unwrap();
        let mut frames = Vec::new();
        files_with(dir, &["png"], &mut frames);
        assert!(!frames.is_empty(), "{}: no frames beside it", f.display());
        for fr in frames {
            let img = read_image(&fr).unwrap();
            assert_eq!(img.image.dim(), flow.dim(), "{} vs {}", f.display(), fr.display());
        }
        // Every value is either finite or Middlebury's "unknown" marker.
        assert!(flow.u().iter().all(|x| !x.is_nan()), "{}", f.display());
    }
}

#[test]
fn every_image_folder_opens_and_decodes() {
    let Some(data) = data() else { return };
    let folders = [
        "turbulence_static/airport",
        "turbulence_static/hill_house",
        "moving_camera/car-shadow/JPEGImages",
        "moving_camera/car-shadow/Annotations",
        "moving_camera/car-roundabout/JPEGImages",
        "moving_camera/car-roundabout/Annotations",
        "flow/middlebury/Venus",
        "flow/classic/yosemite",
    ];
    for f in folders {
        let seq = Sequence::open(&data.join(f), &ReadOptions::default()).unwrap();
        let n = seq.read_all().unwrap().len();
        assert_eq!(n, seq.len(), "{f}");
    }
    let airport = Sequence::open(&data.join("turbulence_static/airport"), &ReadOptions::default()).unwrap();
    assert_eq!((airport.len(), airport.dim()), (90, (220, 220)));
    let hill = Sequence::open(&data.join("turbulence_static/hill_house"), &ReadOptions::default()).unwrap();
    assert_eq!((hill.len(), hill.dim(), hill.info().bit_depth), (10, (480, 512), 8));
    // Every Middlebury frame decodes too (they are also read by the flow tests).
    let mut pngs = Vec::new();
    files_with(&data.join("flow"), &["png"], &mut pngs);
    for p in pngs {
        read_image(&p).unwrap();
    }
}

#[test]
fn tud_ground_truth_round_trips_byte_for_byte() {
    let Some(data) = data() else { return };
    for f in ["TUD-Campus/gt.txt", "TUD-Campus/test.txt", "TUD-Stadtmitte/gt.txt"] {
        let p = data.join("mot_reference").join(f);
        let original = std::fs::read_to_string(&p).unwrap();
        let parsed = read_mot(&p).unwrap();
        assert!(!parsed.rows.is_empty());
        assert_eq!(format_mot(&parsed), original, "{f}");
    }
}

#[test]
fn street_video_decodes_lazily_with_crop() {
    let Some(data) = data() else { return };
    if !shimmer::io::ffmpeg_available() {
        eprintln!("skipped: ffmpeg is not installed");
        return;
    }
    let p = data.join("video/street_side_by_side.mp4");
    let all = Sequence::open(&p, &ReadOptions::default()).unwrap();
    assert_eq!(all.len(), 297);
    let info = all.info();
    assert_eq!(info.fps, Some(30.0));
    // The left half is the raw turbulent scene.
    let left = ReadOptions {
        frames: "5:8".parse().unwrap(),
        crop: Some(
            format!("0,0,{},{}", info.file_width / 2, info.file_height)
                .parse()
                .unwrap(),
        ),
        scale: 0.5,
    };
    let seq = Sequence::open(&p, &left).unwrap();
    let frames = seq.read_all().unwrap();
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[0].dim(), seq.dim());
    // Random access gives the same pixels as streaming.
    assert_eq!(seq.frame(2).unwrap(), frames[2]);
    // Consecutive frames of a video differ (the sequence is not stuck on one frame).
    assert_ne!(frames[0], frames[1]);
}
