//! The `shimmer eval` manifest: a TOML list of cases (see `shimmer help eval`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use shimmer::io::{Crop, FrameRange, ReadOptions};
use shimmer::simulate::{SceneParams, TurbulenceParams};

use crate::common::bad_input;
use crate::simulate::{scene_params, SceneOptions, TurbulenceArgs};

/// Which split a case belongs to: parameters are chosen on `tune` only; `heldout` is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Cases that parameters and defaults are chosen on.
    Tune,
    /// Cases that are measured, never tuned on.
    Heldout,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Tune => "tune",
            Split::Heldout => "heldout",
        }
    }
}

/// How a case is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Moving objects, scored against ground truth.
    Objects,
    /// Nothing moves: scored as reported track boxes per frame.
    Still,
}

/// One `[[case]]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    split: Split,
    kind: Kind,
    input: Option<PathBuf>,
    truth: Option<PathBuf>,
    masks: Option<PathBuf>,
    frames: Option<String>,
    crop: Option<String>,
    scale: Option<f64>,
    degrade: Option<toml::Table>,
    simulate: Option<toml::Table>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    case: Vec<RawCase>,
}

/// Where a case's frames come from.
#[derive(Debug, Clone)]
pub enum Source {
    /// A folder of frames or a video, read with `read`; optionally degraded.
    Input {
        path: PathBuf,
        read: ReadOptions,
        truth: Option<PathBuf>,
        masks: Option<PathBuf>,
        degrade: Option<Box<(TurbulenceParams, u64)>>,
    },
    /// A simulated scene.
    Simulate(Box<SceneParams>),
}

/// One case, checked, with paths resolved against the manifest's folder.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub split: Split,
    pub kind: Kind,
    pub source: Source,
    /// The case's source as written (for the report and the flow cache's key).
    pub description: serde_json::Value,
}

/// A TOML table of command-line options (`key = value`, keys as the long flags without
/// `--`, `_` or `-` alike) as arguments: `true` is a bare flag, `false` leaves it out.
fn table_args(table: &toml::Table) -> Result<Vec<String>, String> {
    let mut args = Vec::new();
    for (k, v) in table {
        let flag = format!("--{}", k.replace('_', "-"));
        match v {
            toml::Value::Boolean(true) => args.push(flag),
            toml::Value::Boolean(false) => {}
            toml::Value::String(s) => args.extend([flag, s.clone()]),
            toml::Value::Integer(i) => args.extend([flag, i.to_string()]),
            toml::Value::Float(f) => args.extend([flag, f.to_string()]),
            other => return Err(format!("{k} = {other}: expected a string, a number or a boolean")),
        }
    }
    Ok(args)
}

/// Parses options as clap would for the command `what`, with clap's first error line.
fn parse_options<T: clap::Args + clap::FromArgMatches>(what: &'static str, table: &toml::Table) -> Result<T, String> {
    let args = table_args(table)?;
    let cmd = T::augment_args(clap::Command::new(what).no_binary_name(true));
    let matches = cmd.try_get_matches_from(&args).map_err(|e| {
        e.to_string()
            .lines()
            .next()
            .unwrap_or("")
            .trim_start_matches("error: ")
            .to_string()
    })?;
    T::from_arg_matches(&matches).map_err(|e| e.to_string())
}

/// `simulate turbulence` options and the seed, as a manifest's `degrade` table gives them.
#[derive(clap::Args, Debug)]
struct DegradeOptions {
    #[command(flatten)]
    turbulence: TurbulenceArgs,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Reads and checks a manifest; every error names the manifest and, where it can, the case.
pub fn read_manifest(path: &Path) -> anyhow::Result<Vec<Case>> {
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    parse_manifest(path, &text)
}

/// Parses and checks a manifest's text; `path` names it in errors and is the folder that
/// relative paths are resolved against (nothing is read: paths are only joined). Every error
/// is bad input (exit code 2), one line.
pub fn parse_manifest(path: &Path, text: &str) -> anyhow::Result<Vec<Case>> {
    let raw: RawManifest = toml::from_str(text)
        .map_err(|e| bad_input(format!("{}: {}", path.display(), e.to_string().replace('\n', " "))))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut names = BTreeSet::new();
    let mut cases = Vec::new();
    for (i, c) in raw.case.into_iter().enumerate() {
        let bad = |msg: String| bad_input(format!("{}: case {:?}: {msg}", path.display(), c.name));
        if c.name.is_empty()
            || !c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
        {
            return Err(bad_input(format!(
                "{}: case {} has name {:?}: use letters, digits, '-', '_' and '.' only",
                path.display(),
                i + 1,
                c.name
            )));
        }
        if !names.insert(c.name.clone()) {
            return Err(bad("two cases have this name".into()));
        }
        let description = serde_json::json!({
            "input": c.input, "truth": c.truth, "masks": c.masks, "frames": c.frames, "crop": c.crop,
            "scale": c.scale, "degrade": c.degrade, "simulate": c.simulate,
        });
        let source = match (&c.input, &c.simulate) {
            (Some(_), Some(_)) => return Err(bad("give either input or simulate, not both".into())),
            (None, None) => return Err(bad("no source: give input (a folder or video) or simulate".into())),
            (None, Some(sim)) => {
                if c.truth.is_some() || c.masks.is_some() || c.degrade.is_some() {
                    return Err(bad(
                        "a simulated case brings its own truth and turbulence: truth, masks and degrade go with input"
                            .into(),
                    ));
                }
                if c.frames.is_some() || c.crop.is_some() || c.scale.is_some() {
                    return Err(bad(
                        "frames, crop and scale go with input; simulate takes size and frames".into(),
                    ));
                }
                let opts: SceneOptions = parse_options("simulate", sim).map_err(|e| bad(format!("simulate: {e}")))?;
                let params = scene_params(&opts).map_err(|e| bad(format!("simulate: {e}")))?;
                Source::Simulate(Box::new(params))
            }
            (Some(input), None) => {
                let mut read = ReadOptions::default();
                if let Some(f) = &c.frames {
                    read.frames = f.parse::<FrameRange>().map_err(|e| bad(format!("frames: {e}")))?;
                }
                if let Some(cr) = &c.crop {
                    read.crop = Some(cr.parse::<Crop>().map_err(|e| bad(format!("crop: {e}")))?);
                }
                if let Some(s) = c.scale {
                    read.scale = s;
                }
                if c.kind == Kind::Objects && c.truth.is_none() && c.masks.is_none() {
                    return Err(bad("an objects case needs truth (MOTChallenge) or masks".into()));
                }
                let degrade = match &c.degrade {
                    None => None,
                    Some(t) => {
                        let d: DegradeOptions =
                            parse_options("degrade", t).map_err(|e| bad(format!("degrade: {e}")))?;
                        let params = d
                            .turbulence
                            .apply(TurbulenceParams::default())
                            .map_err(|e| bad(format!("degrade: {e}")))?;
                        Some(Box::new((params, d.seed)))
                    }
                };
                Source::Input {
                    path: base.join(input),
                    read,
                    truth: c.truth.as_ref().map(|p| base.join(p)),
                    masks: c.masks.as_ref().map(|p| base.join(p)),
                    degrade,
                }
            }
        };
        cases.push(Case {
            name: c.name,
            split: c.split,
            kind: c.kind,
            source,
            description,
        });
    }
    if cases.is_empty() {
        return Err(bad_input(format!("{}: no [[case]]", path.display())));
    }
    Ok(cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(text: &str) -> anyhow::Result<Vec<Case>> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.toml");
        std::fs::write(&p, text).unwrap();
        read_manifest(&p)
    }

    #[test]
    fn options_are_the_commands_long_flags() {
        let cases = manifest(
            r#"
[[case]]
name = "f2"
split = "heldout"
kind = "objects"
simulate = { preset = "field2", seed = 101, size = "64", frames = 12, object_speed = 0.5, no-near-layer = true }
[[case]]
name = "clip"
split = "tune"
kind = "objects"
input = "clip"
truth = "gt.txt"
frames = "2:10"
degrade = { seed = 3, tilt-px = 1.5 }
"#,
        )
        .unwrap();
        match &cases[0].source {
            Source::Simulate(p) => {
                assert_eq!((p.width, p.height, p.frames, p.seed), (64, 64, 12, 101));
                assert_eq!(p.objects.speed_px, 0.5);
            }
            s => panic!("{s:?}"),
        }
        match &cases[1].source {
            Source::Input { read, degrade, .. } => {
                assert_eq!(read.frames.start, 2);
                let (t, seed) = degrade.as_deref().unwrap();
                assert_eq!(*seed, 3);
                assert!(matches!(t.tilt, shimmer::simulate::TiltAmplitude::Pixels { sigma_px } if sigma_px == 1.5));
            }
            s => panic!("{s:?}"),
        }
    }

    #[test]
    fn bad_manifests_name_the_case() {
        let head = "[[case]]\nname = \"a\"\nsplit = \"tune\"\nkind = \"objects\"\n";
        for (body, says) in [
            ("simulate = { preset = \"nope\" }", "case \"a\": simulate: --preset"),
            (
                "simulate = { presett = \"tiny\" }",
                "case \"a\": simulate: unexpected argument '--presett'",
            ),
            ("input = \"x\"", "case \"a\": an objects case needs truth"),
            (
                "input = \"x\"\ntruth = \"t\"\ndegrade = { tilt-px = \"big\" }",
                "case \"a\": degrade: invalid value 'big'",
            ),
            ("", "case \"a\": no source"),
            (
                "input = \"x\"\ntruth = \"t\"\nframes = \"5:2\"",
                "case \"a\": frames: empty frame range",
            ),
        ] {
            let e = manifest(&format!("{head}{body}")).unwrap_err().to_string();
            assert!(e.contains(says), "{body}: {e}");
            assert!(!e.contains('\n'), "one line: {e}");
        }
        let e = manifest(&format!(
            "{head}simulate = {{ preset = \"tiny\" }}\n{head}simulate = {{ preset = \"tiny\" }}"
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("two cases have this name"), "{e}");
        let e = manifest("[[case]]\nname = \"a\"\nsplit = \"test\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.toml") && e.contains("unknown variant `test`"), "{e}");
    }

    /// The project's own manifests (`eval/*.toml`) parse, and no simulated scene of a held-out
    /// case is also a tune case of any of them (same preset and seed): a held-out figure must
    /// come from a scene that no parameter was chosen on.
    #[test]
    fn the_projects_manifests_parse_and_keep_the_splits_apart() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../eval");
        // (preset, seed) of every simulated case, per split, with where it is.
        let mut scenes: Vec<(Split, (String, i64), String)> = Vec::new();
        let mut read = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            // Config files (`[detect]`, `[camera]` …) sit beside the manifests.
            let text = std::fs::read_to_string(&path).unwrap();
            if !text.contains("[[case]]") {
                continue;
            }
            read += 1;
            for c in read_manifest(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())) {
                if let Some(sim) = c.description["simulate"].as_object() {
                    let preset = sim.get("preset").and_then(|p| p.as_str()).unwrap_or("courtyard1");
                    let seed = sim.get("seed").and_then(|s| s.as_i64()).unwrap_or(1);
                    let origin = format!("{}: {}", path.display(), c.name);
                    scenes.push((c.split, (preset.to_string(), seed), origin));
                }
            }
        }
        assert!(
            read >= 3,
            "tune, heldout and still manifests expected in {}",
            dir.display()
        );
        let tune: std::collections::BTreeMap<&(String, i64), &String> = scenes
            .iter()
            .filter(|(split, ..)| *split == Split::Tune)
            .map(|(_, scene, origin)| (scene, origin))
            .collect();
        for (split, scene, origin) in &scenes {
            if let (Split::Heldout, Some(tuned)) = (split, tune.get(scene)) {
                panic!("held-out {origin} is the tune scene {tuned}");
            }
        }
    }
}
