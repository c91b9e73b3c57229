//! `shimmer info` and the shared input handling, run as a user runs them: the real binary,
//! its exit code and its one-line errors.

use std::path::Path;
use std::process::{Command, Output};

#[path = "../../shimmer/tests/common/mod.rs"]
mod common;
use common::data;

fn shimmer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer")).args(args).output().unwrap()
}

/// Asserts a bad-input failure: exit code 2 and one error line naming `name` and `what`.
fn assert_bad_input(out: &Output, name: &str, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line expected: {err}");
    assert!(
        err.starts_with("error: ") && err.contains(name) && err.contains(what),
        "{err}"
    );
}

fn write_frames(dir: &Path, n: usize, h: usize, w: usize) {
    for k in 0..n {
        let img = ndarray::Array2::from_elem((h, w), (k * 10) as f32);
        shimmer::io::write_png(&dir.join(format!("frame{k}.png")), &img, shimmer::io::BitDepth::Eight).unwrap();
    }
}

#[test]
fn info_on_the_airport_folder() {
    let Some(data) = data() else { return };
    let airport = data.join("turbulence_static/airport");
    let out = shimmer(&["info", airport.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("frames          90") && text.contains("220 × 220") && text.contains("bit depth       8"));
    let out = shimmer(&[
        "info",
        airport.to_str().unwrap(),
        "--json",
        "--frames",
        "10:20",
        "--crop",
        "0,0,100,50",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["frames"].as_u64(), v["total_frames"].as_u64()), (Some(10), Some(90)));
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(100), Some(50)));
}

#[test]
fn info_on_the_street_video() {
    let Some(data) = data() else { return };
    if !shimmer::io::ffmpeg_available() {
        eprintln!("skipped: ffmpeg is not installed");
        return;
    }
    let video = data.join("video/street_side_by_side.mp4");
    let out = shimmer(&["info", video.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "video");
    assert_eq!(v["frames"].as_u64(), Some(297));
    assert_eq!(v["fps"].as_f64(), Some(30.0));
    assert_eq!(v["bit_depth"].as_u64(), Some(8));
}

#[test]
fn info_on_a_flo_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.flo");
    let u = ndarray::array![[3.0f32, 0.0], [1e10, 0.0]];
    let v = ndarray::array![[4.0f32, 0.0], [1e10, 0.0]];
    shimmer::io::flo::write_flo(&p, &shimmer::core::Flow::new(u, v)).unwrap();
    let out = shimmer(&["info", p.to_str().unwrap(), "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(2), Some(2)));
    assert_eq!(
        (j["known_pixels"].as_u64(), j["unknown_pixels"].as_u64()),
        (Some(3), Some(1))
    );
    // A 3-4-5 vector is the largest known one; exact in f32.
    assert_eq!(j["max_magnitude"].as_f64(), Some(5.0));
}

#[test]
fn bad_inputs_give_one_line_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // Missing path.
    assert_bad_input(
        &shimmer(&["info", &s(&root.join("missing"))]),
        "missing",
        "no such file or folder",
    );

    // Empty folder (a non-image file does not count as a frame).
    let empty = root.join("empty");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join("readme.txt"), "hello").unwrap();
    assert_bad_input(&shimmer(&["info", &s(&empty)]), "empty", "no image frames");

    // Frames of different sizes: the first that differs is named.
    let mixed = root.join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    write_frames(&mixed, 3, 16, 20);
    let odd = ndarray::Array2::<f32>::zeros((17, 20));
    shimmer::io::write_png(&mixed.join("frame10.png"), &odd, shimmer::io::BitDepth::Eight).unwrap();
    assert_bad_input(&shimmer(&["info", &s(&mixed)]), "frame10.png", "20×17");

    // A corrupt PNG among frames: named at open (its header) or when decoded.
    let corrupt = root.join("corrupt");
    std::fs::create_dir(&corrupt).unwrap();
    write_frames(&corrupt, 2, 16, 16);
    std::fs::write(corrupt.join("frame5.png"), b"\x89PNG\r\n\x1a\ngarbage").unwrap();
    assert_bad_input(&shimmer(&["info", &s(&corrupt)]), "frame5.png", "decode");

    // A truncated TIFF as the first frame.
    let tif = root.join("tif");
    std::fs::create_dir(&tif).unwrap();
    let buf: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(64, 64, vec![1000; 64 * 64]).unwrap();
    buf.save(tif.join("a.tif")).unwrap();
    let bytes = std::fs::read(tif.join("a.tif")).unwrap();
    std::fs::write(tif.join("a.tif"), &bytes[..bytes.len() / 3]).unwrap();
    assert_bad_input(&shimmer(&["info", &s(&tif)]), "a.tif", "decode");

    // .flo: wrong magic, truncated, absurd header.
    let flo = root.join("bad.flo");
    std::fs::write(&flo, [0u8; 20]).unwrap();
    assert_bad_input(&shimmer(&["info", &s(&flo)]), "bad.flo", "wrong magic");
    let mut head = Vec::new();
    head.extend_from_slice(&202021.25f32.to_le_bytes());
    head.extend_from_slice(&4u32.to_le_bytes());
    head.extend_from_slice(&4u32.to_le_bytes());
    std::fs::write(&flo, &head).unwrap();
    assert_bad_input(&shimmer(&["info", &s(&flo)]), "bad.flo", "truncated");
    head.truncate(4);
    head.extend_from_slice(&u32::MAX.to_le_bytes());
    head.extend_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&flo, &head).unwrap();
    assert_bad_input(&shimmer(&["info", &s(&flo)]), "bad.flo", "absurd size");

    // --crop outside the frame, --frames past the end, a bad --frames value.
    let good = root.join("good");
    std::fs::create_dir(&good).unwrap();
    write_frames(&good, 3, 16, 20);
    assert_bad_input(
        &shimmer(&["info", &s(&good), "--crop", "10,0,11,16"]),
        "good",
        "outside the 20×16 frame",
    );
    assert_bad_input(
        &shimmer(&["info", &s(&good), "--frames", "1:4"]),
        "good",
        "past the end",
    );
    let out = shimmer(&["info", &s(&good), "--frames", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("START:END"));
}

#[test]
fn video_without_ffmpeg_says_how_to_install_it() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("clip.mp4");
    std::fs::write(&video, b"not decoded anyway").unwrap();
    let no_path = dir.path().join("empty-bin");
    std::fs::create_dir(&no_path).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_shimmer"))
        .args(["info", video.to_str().unwrap()])
        .env("PATH", &no_path)
        .output()
        .unwrap();
    assert_bad_input(&out, "clip.mp4", "apt-get install ffmpeg");
}

#[test]
fn help_lists_subcommands_with_examples() {
    let out = shimmer(&["--help"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success() && text.contains("info") && text.contains("Examples:"));
    let out = shimmer(&["help", "info"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("--crop") && text.contains("Examples:"));
    let out = shimmer(&["--version"]);
    assert!(String::from_utf8(out.stdout).unwrap().starts_with("shimmer "));
    // Unknown subcommands are usage errors.
    assert_eq!(shimmer(&["frobnicate"]).status.code(), Some(2));
}
