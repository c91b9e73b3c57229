//! The default windows fitted to the frame size ([`fit_window`]): what `shimmer detect`,
//! `shimmer watch` and the Python module run when no window was asked for
//! (`docs/choices.md`, "Streaming").

use super::{Error, Pipeline, PipelineConfig};

/// The peak the default window is fitted to: 3.5 GiB (3.76 GB), so that a 1080p run stays
/// under 4 GB with the estimate's margin (issue 15; `SHIMMER_MEMORY_LIMIT` replaces it for
/// the command, `memory_limit` for the Python module).
pub const WINDOW_BUDGET: u64 = 7 << 29;

/// The shortest window the default may shrink to: 3-D curvelets need 12 fields for their 3
/// scales, and 16 keeps a quarter-window overlap of 4.
pub const SHORTEST_FITTED_WINDOW: usize = 16;

/// `cfg` with its windows fitted to frames of `dim` (`frames`: the clip's length when known):
/// when the estimated peak of `cfg`'s windows ([`Pipeline::memory_estimate`], plus `extra`
/// of the configuration: what the caller holds besides, such as the command's report sample)
/// exceeds `budget`, the longest window `W` (a multiple of 4, down to
/// [`SHORTEST_FITTED_WINDOW`]) whose estimate fits, with overlap `W / 4` (the default's
/// proportion, 16 of 64); the shortest when none fits (the estimate then exceeds `budget`:
/// the command's memory check refuses a run the machine cannot hold). `None` when `cfg`'s
/// windows fit as they are, are one window (`[stream] window = 0`, asked for on purpose), or
/// are no longer than the shortest. Only memory is weighed: a decomposition set to more
/// scales than the fitted window holds is refused by [`Pipeline::check`], which names the
/// window (set the windows, and they are not fitted).
///
/// # Errors
/// A configuration the pipeline refuses.
pub fn fit_window(
    cfg: &PipelineConfig,
    frames: Option<usize>,
    dim: (usize, usize),
    budget: u64,
    extra: &dyn Fn(&PipelineConfig) -> u64,
) -> Result<Option<PipelineConfig>, Error> {
    let need = |c: &PipelineConfig| -> Result<Option<u64>, Error> {
        let p = Pipeline::new(c.clone())?;
        Ok(p.memory_estimate(frames, dim).map(|b| b + extra(c)))
    };
    // The causal decomposition has no windows to fit.
    if cfg.decompose.is_causal()
        || cfg.stream.window <= SHORTEST_FITTED_WINDOW
        || need(cfg)?.is_none_or(|b| b <= budget)
    {
        return Ok(None);
    }
    let mut fitted = cfg.clone();
    for w in (SHORTEST_FITTED_WINDOW..cfg.stream.window).rev().filter(|w| w % 4 == 0) {
        (fitted.stream.window, fitted.stream.overlap) = (w, w / 4);
        if need(&fitted)?.is_some_and(|b| b <= budget) {
            return Ok(Some(fitted));
        }
    }
    (fitted.stream.window, fitted.stream.overlap) = (SHORTEST_FITTED_WINDOW, SHORTEST_FITTED_WINDOW / 4);
    Ok(Some(fitted))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::{BYTES_PER_PIXEL_FIELD, DETECTOR_BYTES_PER_PIXEL_FIELD};

    /// The estimate is `(73 (W + 1) + 28 (integrate − 1)) · pixels` (`memory_estimate`); a
    /// fitted W fits the budget and W + 4 would not: at 720p (0.92 Mpx) 73 (W + 1) ≤
    /// 3.76 GB / 0.92 Mpx − 392 = 3,686 gives W = 48.
    #[test]
    fn the_fitted_window_is_the_longest_that_fits() {
        let cfg = PipelineConfig::default();
        let none = |_: &PipelineConfig| 0;
        for (h, w) in [(720, 1280), (1080, 1920)] {
            let px = (h * w) as u64;
            let held = DETECTOR_BYTES_PER_PIXEL_FIELD * (cfg.detect.integrate as u64 - 1);
            let f = fit_window(&cfg, None, (h, w), WINDOW_BUDGET, &none).unwrap().unwrap();
            let n = f.stream.window as u64;
            assert_eq!((n % 4, f.stream.overlap as u64), (0, n / 4));
            assert!((BYTES_PER_PIXEL_FIELD * (n + 1) + held) * px <= WINDOW_BUDGET, "{n}");
            // The next multiple of 4 would not fit (at 1080p it is the shortest, 16).
            assert!(
                n == SHORTEST_FITTED_WINDOW as u64 || (BYTES_PER_PIXEL_FIELD * (n + 5) + held) * px > WINDOW_BUDGET,
                "{n}"
            );
        }
        // 720p: 48 fields; what the caller holds besides shortens it (1 GiB more: 32).
        let hd = (1080, 1920);
        let f = fit_window(&cfg, None, (720, 1280), WINDOW_BUDGET, &none)
            .unwrap()
            .unwrap();
        let more = |_: &PipelineConfig| 1 << 30;
        let g = fit_window(&cfg, None, (720, 1280), WINDOW_BUDGET, &more)
            .unwrap()
            .unwrap();
        assert_eq!((f.stream.window, g.stream.window), (48, 32));
        // Small frames keep the default; one window asked for stays one window.
        assert!(fit_window(&cfg, None, (128, 128), WINDOW_BUDGET, &none)
            .unwrap()
            .is_none());
        let mut one = cfg.clone();
        one.stream.window = 0;
        assert!(fit_window(&one, Some(100), hd, WINDOW_BUDGET, &none).unwrap().is_none());
        // Nothing fits 1 byte: the shortest window.
        let s = fit_window(&cfg, None, hd, 1, &none).unwrap().unwrap();
        assert_eq!((s.stream.window, s.stream.overlap), (SHORTEST_FITTED_WINDOW, 4));
    }
}
