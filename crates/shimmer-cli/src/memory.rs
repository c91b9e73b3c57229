//! How much of a clip `detect` holds at once: the default window fitted to the frame size
//! ([`fit_window`], `docs/choices.md`, "Streaming") and the report's bounded sample
//! ([`report_sample`]).

use std::path::Path;

use shimmer::pipeline::{Pipeline, PipelineConfig};

use crate::common::bad_input;

/// The peak the default window is fitted to: 3.5 GiB (3.76 GB), so that a 1080p run stays
/// under 4 GB with the estimate's margin; `SHIMMER_MEMORY_LIMIT` replaces it when set.
pub const WINDOW_BUDGET: u64 = 7 << 29;

/// The most bytes of stage data the report keeps ([`report_sample`]).
pub const REPORT_SAMPLE_BUDGET: u64 = 256 << 20;

/// The shortest window the default may shrink to: 3-D curvelets need 12 fields for their 3
/// scales, and 16 keeps a quarter-window overlap of 4.
pub const SHORTEST_FITTED_WINDOW: usize = 16;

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

/// The default windows fitted to frames of `dim` (`frames`: the clip's length when known):
/// when the estimated peak of `cfg`'s windows ([`Pipeline::memory_estimate`], plus the
/// report's sample when `report`) exceeds `budget`, the longest window `W` (a multiple of
/// 4, down to [`SHORTEST_FITTED_WINDOW`]) whose estimate fits, with overlap `W / 4` (the
/// default's proportion, 16 of 64); the shortest when none fits (the memory check then
/// says so). `None` when `cfg`'s windows fit as they are.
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
    let need = |c: &PipelineConfig| -> anyhow::Result<Option<u64>> {
        let p = Pipeline::new(c.clone()).map_err(|e| bad_input(format!("configuration: {e}")))?;
        let window = c.stream.window_for(frames.map(|f| f.saturating_sub(1)));
        let sample = if report { report_sample(window, dim) as u64 } else { 0 };
        Ok(p.memory_estimate(frames, dim)
            .map(|b| b + sample * report_field_bytes(dim)))
    };
    if cfg.stream.window == 0 || need(cfg)?.is_none_or(|b| b <= budget) {
        return Ok(None);
    }
    let mut fitted = cfg.clone();
    for w in (SHORTEST_FITTED_WINDOW..cfg.stream.window).rev().filter(|w| w % 4 == 0) {
        (fitted.stream.window, fitted.stream.overlap) = (w, w / 4);
        if need(&fitted)?.is_some_and(|b| b <= budget) {
            return Ok(Some(fitted));
        }
    }
    Ok(Some(fitted))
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
