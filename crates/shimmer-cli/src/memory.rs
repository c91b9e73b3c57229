//! How much of a clip `detect` holds at once: the default window fitted to the frame size
//! ([`fit_window`], `docs/choices.md`, "Streaming") and the report's bounded sample
//! ([`report_sample`]).

use std::path::Path;

use shimmer::pipeline::PipelineConfig;

use crate::common::bad_input;

pub use shimmer::pipeline::WINDOW_BUDGET;

/// The most bytes of stage data the report keeps ([`report_sample`]).
pub const REPORT_SAMPLE_BUDGET: u64 = 256 << 20;

/// Bytes the report keeps per sample field of `h × w`: five complex planes (`V`, `M`, `V_c`,
/// `u`, `v`) and the frame.
pub fn report_field_bytes((h, w): (usize, usize)) -> u64 {
    (5 * 8 + 4) * (h * w) as u64
}

/// Fields the report shows: the first window's (`window`; `None`: unbounded), and no more
/// than [`REPORT_SAMPLE_BUDGET`] holds (at least one). Up to about 300² pixels (0.095 Mpx)
/// that is the whole window of 64 fields; at 1080p, 2 fields.
pub fn report_sample(window: Option<usize>, dim: (usize, usize)) -> usize {
    let cap = (REPORT_SAMPLE_BUDGET / report_field_bytes(dim).max(1)).max(1) as usize;
    window.unwrap_or(usize::MAX).min(cap)
}

/// Whether the windows were set by the user: `--window`, `--overlap`, or a `[stream]`
/// `window` or `overlap` in the configuration file.
pub fn windows_set(window: Option<usize>, overlap: Option<usize>, config: Option<&Path>) -> anyhow::Result<bool> {
    if window.is_some() || overlap.is_some() {
        return Ok(true);
    }
    let Some(path) = config else { return Ok(false) };
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    let value: toml::Table = toml::from_str(&text)
        .map_err(|e| bad_input(format!("{}: {}", path.display(), e.to_string().replace('\n', " "))))?;
    Ok(value
        .get("stream")
        .and_then(|s| s.as_table())
        .is_some_and(|s| s.contains_key("window") || s.contains_key("overlap")))
}

/// The budget [`fit_window`] fits to: `SHIMMER_MEMORY_LIMIT` when set, else [`WINDOW_BUDGET`].
pub fn window_budget() -> anyhow::Result<u64> {
    match std::env::var("SHIMMER_MEMORY_LIMIT") {
        Ok(text) => crate::common::parse_bytes(&text).ok_or_else(|| {
            bad_input(format!(
                "SHIMMER_MEMORY_LIMIT={text:?}: expected bytes, or a number with K, M or G (e.g. 8G)"
            ))
        }),
        Err(_) => Ok(WINDOW_BUDGET),
    }
}

/// The default windows fitted to frames of `dim` ([`shimmer::pipeline::fit_window`]), with
/// the report's sample counted when `report`. `None` when `cfg`'s windows fit as they are.
///
/// # Errors
/// A configuration the pipeline refuses.
pub fn fit_window(
    cfg: &PipelineConfig,
    frames: Option<usize>,
    dim: (usize, usize),
    report: bool,
    budget: u64,
) -> anyhow::Result<Option<PipelineConfig>> {
    let sample = |c: &PipelineConfig| -> u64 {
        let window = c.stream.window_for(frames.map(|f| f.saturating_sub(1)));
        match report {
            true => report_sample(window, dim) as u64 * report_field_bytes(dim),
            false => 0,
        }
    };
    shimmer::pipeline::fit_window(cfg, frames, dim, budget, &sample)
        .map_err(|e| bad_input(format!("configuration: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 64 fields fit small frames untouched; 1080p gets the longest multiple of 4 whose
    /// estimate (`Pipeline::memory_estimate`) fits the budget, and the
    /// report's share shortens it further.
    #[test]
    fn the_default_window_shrinks_only_for_frames_too_large_for_it() {
        let cfg = PipelineConfig::default();
        assert!(fit_window(&cfg, Some(2000), (128, 128), true, WINDOW_BUDGET)
            .unwrap()
            .is_none());
        let hd = (1080, 1920);
        let px = (1080 * 1920) as u64;
        let bytes = shimmer::pipeline::BYTES_PER_PIXEL_FIELD;
        let held = shimmer::pipeline::DETECTOR_BYTES_PER_PIXEL_FIELD * (cfg.detect.integrate as u64 - 1);
        for report in [false, true] {
            let f = fit_window(&cfg, Some(2000), hd, report, WINDOW_BUDGET)
                .unwrap()
                .unwrap();
            let w = f.stream.window as u64;
            assert_eq!(f.stream.overlap as u64, w / 4);
            let sample = if report {
                report_sample(Some(w as usize), hd) as u64 * report_field_bytes(hd)
            } else {
                0
            };
            // It fits, and the next multiple of 4 would not.
            assert!((bytes * (w + 1) + held) * px + sample <= WINDOW_BUDGET, "{w}");
            assert!((bytes * (w + 5) + held) * px + sample > WINDOW_BUDGET, "{w}");
        }
        // A clip shorter than the window holds only its fields: 1080p × 10 frames fits.
        assert!(fit_window(&cfg, Some(10), hd, false, WINDOW_BUDGET).unwrap().is_none());
    }

    #[test]
    fn the_report_sample_is_the_window_up_to_its_budget() {
        assert_eq!(report_sample(Some(64), (128, 128)), 64);
        assert_eq!(report_sample(Some(64), (1080, 1920)), 2);
        assert_eq!(report_sample(None, (4000, 4000)), 1);
    }
}
