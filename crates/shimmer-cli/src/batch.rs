//! `shimmer batch MANIFEST.toml --shard I/N --out DIR`: the `I`-th of `N` consecutive shares
//! of a manifest's cases ([`shimmer::pipeline::share_range`]), each case run as `shimmer eval`
//! runs it into `DIR/cases/NAME/`; `shimmer merge` of the shards' folders makes the summary
//! table ([`merge`]). Cases already finished with the same parameters are skipped, so a failed
//! array job is resubmitted as it is.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use shimmer::io::run_record::{RunRecord, ShardRecord, ShardUnit};
use shimmer::io::{write_bytes_atomic, Sequence};
use shimmer::pipeline::{share_range, PipelineConfig, ShardSpec};

use crate::common::{bad_input, Context};
use crate::eval::{read_manifest, CaseResult, Source};
use crate::merge::ShardRun;

pub const EXAMPLES: &str = "\
Examples:
  shimmer batch eval/heldout.toml --shard 0/4 --out batch/0     the first quarter of the cases
  shimmer batch eval/heldout.toml --shard $SLURM_ARRAY_TASK_ID/4 --out batch/$SLURM_ARRAY_TASK_ID
  shimmer merge batch/0 batch/1 batch/2 batch/3 --out summary/  eval.md, eval.json, eval.html

The manifest is `shimmer eval`'s (see `shimmer help eval`). Give each shard its own --out.";

/// `shimmer batch` options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The manifest (TOML, a list of [[case]], as `shimmer eval` reads).
    pub manifest: PathBuf,
    /// Run the I-th (0-based) of N consecutive shares of the cases.
    #[arg(long, value_name = "I/N", default_value = "0/1")]
    pub shard: ShardSpec,
    /// Folder to write into (one per shard; created if missing).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Pipeline parameters for every case (as `detect --config`).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

/// Hex SHA-256 of a file's bytes.
fn sha256_of(path: &Path) -> anyhow::Result<String> {
    let bytes = std::fs::read(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    Ok(shimmer::io::run_record::sha256_hex(&bytes))
}

pub fn run(ctx: &Context, args: Args) -> anyhow::Result<()> {
    let cases = read_manifest(&args.manifest)?;
    let (cfg, pipeline) = crate::detect::pipeline_from(args.config.as_deref())?;
    let own = share_range(cases.len(), args.shard).map_err(|e| {
        bad_input(format!(
            "{}: {} case(s), --shard {}: {e}",
            args.manifest.display(),
            cases.len(),
            args.shard
        ))
    })?;
    let dir = shimmer::io::prepare_out_dir(&args.out, &crate::eval::input_folders(&cases))?;
    let mine = &cases[own.clone()];
    let mut names = Vec::new();
    for (k, case) in mine.iter().enumerate() {
        let case_dir = dir.join("cases").join(&case.name);
        let mut planned = RunRecord::start(serde_json::json!({ "config": cfg, "case": case.description }));
        if let Source::Input { path, read, .. } = &case.source {
            planned
                .inputs
                .push(crate::detect::fingerprint(&Sequence::open(path, read)?)?);
        }
        let done = RunRecord::read(&case_dir.join("run.json")).is_ok_and(|r| r.finished_same_work(&planned))
            && case_dir.join("metrics.json").is_file();
        if done {
            ctx.say(format!(
                "[{}/{}] {}: finished before, skipped",
                k + 1,
                mine.len(),
                case.name
            ));
        } else {
            ctx.say(format!("[{}/{}] {}", k + 1, mine.len(), case.name));
            let r = crate::eval::run_case(ctx, case, &pipeline, &dir, None)
                .with_context(|| format!("case {:?}", case.name))?;
            ctx.say(format!("    {}", crate::eval::report::one_line(&r)));
            planned.finish(&case_dir.join("run.json"), Some(r.shape[0]))?;
        }
        names.push(case.name.clone());
    }
    let mut record = RunRecord::start(serde_json::to_value(&cfg)?);
    record.shard = Some(ShardRecord {
        unit: ShardUnit::Cases,
        index: args.shard.index,
        count: args.shard.count,
        total: cases.len(),
        overlap: 0,
        own: [own.start, own.end],
        read: [own.start, own.end],
        options: serde_json::json!({
            "manifest": args.manifest,
            "manifest_sha256": sha256_of(&args.manifest)?,
        }),
    });
    record.results.insert("cases".into(), serde_json::to_value(&names)?);
    record.finish(&dir.join("run.json"), None)?;
    println!(
        "shard {}: {} of {} case(s) ({} to {}); results in {}",
        args.shard,
        names.len(),
        cases.len(),
        own.start + 1,
        own.end,
        dir.display()
    );
    Ok(())
}

/// The files of a case folder that `eval.html` and `eval.md` refer to or that a reader wants.
const CASE_FILES: &[&str] = &["tracks.txt", "gt.txt", "tracks.png", "metrics.json"];

/// `shimmer merge` of a batch's shards: every case's results, the summary tables of
/// `shimmer eval` (`eval.md`, `eval.json`, `eval.html`) and the case folders, in `dir`.
pub fn merge(ctx: &Context, runs: &[ShardRun], dir: &Path) -> anyhow::Result<()> {
    let ranges = runs
        .iter()
        .map(|r| crate::shard::range_of(&r.dir, &r.shard))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let order = shimmer::pipeline::merge::check_shards(&ranges)?;
    let first = &runs[0];
    let cfg: PipelineConfig = serde_json::from_value(first.record.parameters.clone())
        .map_err(|e| bad_input(format!("{}: run.json: parameters: {e}", first.dir.display())))?;
    let manifest: PathBuf = first.shard.options["manifest"]
        .as_str()
        .map(PathBuf::from)
        .unwrap_or_default();
    let mut results: Vec<CaseResult> = Vec::new();
    for &pos in &order {
        let r = &runs[pos];
        let names: Vec<String> = serde_json::from_value(r.record.results.get("cases").cloned().unwrap_or_default())
            .map_err(|e| bad_input(format!("{}: run.json: cases: {e}", r.dir.display())))?;
        if names.len() != ranges[pos].own.len() {
            return Err(bad_input(format!(
                "{}: run.json lists {} case(s) for a share of {}",
                r.dir.display(),
                names.len(),
                ranges[pos].own.len()
            )));
        }
        for name in names {
            let from = r.dir.join("cases").join(&name);
            let path = from.join("metrics.json");
            let text = std::fs::read_to_string(&path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
            let result: CaseResult = serde_json::from_str(&text)
                .map_err(|e| bad_input(format!("{}: not a case's metrics.json: {e}", path.display())))?;
            let to = dir.join("cases").join(&name);
            std::fs::create_dir_all(&to).with_context(|| format!("{}: cannot create folder", to.display()))?;
            for f in CASE_FILES {
                if from.join(f).is_file() {
                    let bytes =
                        std::fs::read(from.join(f)).with_context(|| format!("{}: cannot read", from.display()))?;
                    write_bytes_atomic(&to.join(f), &bytes)?;
                }
            }
            results.push(result);
        }
    }
    let summary = crate::eval::report::Summary::of(&results);
    crate::eval::report::write_all(dir, &manifest, &cfg, &results, &summary)?;
    let mut record = RunRecord::start(first.record.parameters.clone());
    record.results.insert("cases".into(), results.len().into());
    record.results.insert(
        "shards".into(),
        order
            .iter()
            .map(|&p| serde_json::json!({ "dir": runs[p].dir, "index": runs[p].shard.index }))
            .collect::<Vec<_>>()
            .into(),
    );
    record.finish(&dir.join("run.json"), None)?;
    ctx.say(format!("merged {} case(s) from {} shard(s)", results.len(), runs.len()));
    print!("{}", crate::eval::report::markdown(&manifest, &results, &summary));
    println!("results in {}", dir.display());
    Ok(())
}
