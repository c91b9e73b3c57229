//! The optional near layer: a structure in front of the scene, nearer to the camera than the
//! reference plane by `depth_ratio = Z / Z_near`, so camera translation moves it faster than
//! the background (parallax: eq. 1's translation term times `depth_ratio`) and its edges are
//! flow discontinuities (the paper's depth-step figure and its first future-work item). Drawn
//! analytically in its own plane's coordinates (frame-0 pixels), periodic along `x` so that a
//! translating camera never runs out of it, in one of three styles ([`NearStyle`]):
//! - a fence (the default): vertical posts standing on two horizontal rails, covering the frame
//!   below `top_fraction` of its height, with a wood-grain texture;
//! - poles: isolated vertical posts (lamp posts, trunks) from `top_fraction` down, no rails;
//! - billboards: wide panels with a printed poster between `top_fraction` and
//!   `bottom_fraction`, each on one leg.
//!
//! None of them is an object: they get no box in the ground truth, and they hide the objects
//! behind them.

use serde::{Deserialize, Serialize};

use super::error::{check_positive, check_range, Error};

/// What the near layer shows (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum NearStyle {
    /// Posts of `post_width_px` every `post_spacing_px` on two rails, below `top_fraction`.
    /// Default (not written to `scene.json`).
    #[default]
    Fence,
    /// Posts of `post_width_px` every `post_spacing_px` from `top_fraction` down, without
    /// rails (`rail_px` unused).
    Poles,
    /// Panels `post_width_px` wide every `post_spacing_px`, from `top_fraction` to
    /// `bottom_fraction` of the frame height, each on a leg of `leg_px` below its centre
    /// (`rail_px` unused).
    Billboard {
        /// Bottom of the panels as a fraction of the frame height from the top, in
        /// `(top_fraction, 1]`. Default 0.45.
        bottom_fraction: f64,
        /// Width of each panel's leg, pixels, in `[0, post_width_px]` (0: no leg). Default 4.
        leg_px: f64,
    },
}

impl NearStyle {
    fn is_fence(&self) -> bool {
        *self == NearStyle::Fence
    }
}

/// Near-layer parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NearLayerParams {
    /// `Z / Z_near`, in `(1, 20]`: 2 is twice as near as the background. Default 2.5.
    pub depth_ratio: f64,
    /// Top of the fence as a fraction of the frame height from the top, in `[0, 1]`.
    /// Default 0.72.
    pub top_fraction: f64,
    /// Distance between posts, pixels (> width). Default 48.
    pub post_spacing_px: f64,
    /// Width of a post, pixels, > 0. Default 7.
    pub post_width_px: f64,
    /// Height of a rail, pixels, > 0. Default 5.
    pub rail_px: f64,
    /// Mean grey level of the wood (or of the poster), in `[0, 255]`. Default 70.
    pub grey: f64,
    /// What the layer shows. Default [`NearStyle::Fence`] (the defaults above are the
    /// fence's; [`NearLayerParams::poles`] and [`NearLayerParams::billboard`] give the other
    /// styles' geometry).
    #[serde(default, skip_serializing_if = "NearStyle::is_fence")]
    pub style: NearStyle,
}

impl Default for NearLayerParams {
    fn default() -> Self {
        NearLayerParams {
            depth_ratio: 2.5,
            top_fraction: 0.72,
            post_spacing_px: 48.0,
            post_width_px: 7.0,
            rail_px: 5.0,
            grey: 70.0,
            style: NearStyle::Fence,
        }
    }
}

impl NearLayerParams {
    /// Poles at 2.5 times the background's nearness: 6 px wide every 64 px over the whole frame
    /// height (three or four in a 192-px frame, each a depth step over its full height).
    pub fn poles() -> Self {
        NearLayerParams {
            top_fraction: 0.0,
            post_spacing_px: 64.0,
            post_width_px: 6.0,
            style: NearStyle::Poles,
            ..NearLayerParams::default()
        }
    }

    /// Billboards at 2.5 times the background's nearness: panels 56 px wide every 160 px from
    /// 15 % to 45 % of the frame height, light posters (grey 150) on 4-px legs: a large flat
    /// region of near flow with straight steps on all four sides.
    pub fn billboard() -> Self {
        NearLayerParams {
            top_fraction: 0.15,
            post_spacing_px: 160.0,
            post_width_px: 56.0,
            grey: 150.0,
            style: NearStyle::Billboard {
                bottom_fraction: 0.45,
                leg_px: 4.0,
            },
            ..NearLayerParams::default()
        }
    }

    /// The default geometry of `style` ([`NearLayerParams::default`], [`NearLayerParams::poles`],
    /// [`NearLayerParams::billboard`]).
    pub fn of_style(style: NearStyle) -> Self {
        match style {
            NearStyle::Fence => NearLayerParams::default(),
            NearStyle::Poles => NearLayerParams::poles(),
            NearStyle::Billboard { .. } => NearLayerParams {
                style,
                ..NearLayerParams::billboard()
            },
        }
    }

    pub(crate) fn validate(&self) -> Result<(), Error> {
        if !(self.depth_ratio > 1.0 && self.depth_ratio <= 20.0) {
            return Err(Error::invalid(
                "near.depth_ratio",
                self.depth_ratio,
                "must lie in (1, 20]",
            ));
        }
        check_range("near.top_fraction", self.top_fraction, 0.0, 1.0)?;
        check_positive("near.post_width_px", self.post_width_px, 1e4)?;
        if !(self.post_spacing_px.is_finite() && self.post_spacing_px > self.post_width_px) {
            return Err(Error::invalid(
                "near.post_spacing_px",
                self.post_spacing_px,
                "must be larger than the post width",
            ));
        }
        check_positive("near.rail_px", self.rail_px, 1e4)?;
        check_range("near.grey", self.grey, 0.0, 255.0)?;
        if let NearStyle::Billboard {
            bottom_fraction,
            leg_px,
        } = self.style
        {
            if !(bottom_fraction.is_finite() && bottom_fraction > self.top_fraction && bottom_fraction <= 1.0) {
                return Err(Error::invalid(
                    "near.bottom_fraction",
                    bottom_fraction,
                    format!("must lie in (top_fraction = {}, 1]", self.top_fraction),
                ));
            }
            check_range("near.leg_px", leg_px, 0.0, self.post_width_px)?;
        }
        Ok(())
    }

    /// `(alpha, grey)` of the near layer at its plane's point `(x, y)` for a frame `rows` high.
    #[inline]
    pub(crate) fn sample(&self, x: f64, y: f64, rows: usize) -> (f32, f32) {
        match self.style {
            NearStyle::Fence => self.sample_fence(x, y, rows),
            NearStyle::Poles => self.sample_poles(x, y, rows),
            NearStyle::Billboard {
                bottom_fraction,
                leg_px,
            } => self.sample_billboard(x, y, rows, bottom_fraction, leg_px),
        }
    }

    /// Coverage (1 px antialiasing) of the band of width `w` centred at the multiples of
    /// `post_spacing_px` (the fence's posts), and the position across it, `[0, w]` inside.
    #[inline]
    fn band(&self, x: f64, w: f64) -> (f64, f64) {
        let mut q = x.rem_euclid(self.post_spacing_px);
        if q > 0.5 * (self.post_spacing_px + w) {
            q -= self.post_spacing_px;
        }
        ((0.5 + q.min(w - q)).clamp(0.0, 1.0), q)
    }

    fn sample_poles(&self, x: f64, y: f64, rows: usize) -> (f32, f32) {
        let top = self.top_fraction * rows as f64;
        if y < top - 1.0 {
            return (0.0, 0.0);
        }
        let below = (0.5 + (y - top)).clamp(0.0, 1.0);
        let (post, q) = self.band(x, self.post_width_px);
        let alpha = below * post;
        if alpha <= 0.0 {
            return (0.0, 0.0);
        }
        // A round pole lit from the left (darker on the right) with bark-like streaks along it.
        let shade = 18.0 * (0.5 - q / self.post_width_px);
        let grain = 8.0 * (0.9 * x + 2.0 * (0.05 * y).sin()).sin() + 6.0 * (0.29 * y + 1.3 * (0.7 * x).sin()).sin();
        (alpha as f32, (self.grey + shade + grain).clamp(0.0, 255.0) as f32)
    }

    fn sample_billboard(&self, x: f64, y: f64, rows: usize, bottom_fraction: f64, leg_px: f64) -> (f32, f32) {
        let (top, bottom) = (self.top_fraction * rows as f64, bottom_fraction * rows as f64);
        if y < top - 1.0 {
            return (0.0, 0.0);
        }
        let w = self.post_width_px;
        let (across, q) = self.band(x, w);
        let rows_in = (0.5 + (y - top).min(bottom - y)).clamp(0.0, 1.0);
        let panel = across * rows_in;
        // The leg: a band of `leg_px` under the panel's centre, from its bottom down.
        let leg = if leg_px > 0.0 && y > bottom - 1.0 {
            let d = (q - 0.5 * w).abs();
            (0.5 + 0.5 * leg_px - d).clamp(0.0, 1.0) * (0.5 + (y - bottom)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let alpha = panel.max(leg);
        if alpha <= 0.0 {
            return (0.0, 0.0);
        }
        // A poster: large smooth blocks and stripes in the panel's own coordinates (periods of
        // 8 to 40 px, so the flow solvers find structure inside it); the leg is plain.
        let poster =
            45.0 * (0.16 * q + 1.5 * (0.07 * y).sin()).sin() * (0.12 * y).sin() + 25.0 * (0.41 * q - 0.23 * y).sin();
        let g = if panel >= leg { self.grey + poster } else { 60.0 };
        (alpha as f32, g.clamp(0.0, 255.0) as f32)
    }

    /// The fence (the original near layer: its arithmetic is unchanged).
    #[inline]
    fn sample_fence(&self, x: f64, y: f64, rows: usize) -> (f32, f32) {
        let top = self.top_fraction * rows as f64;
        if y < top - 1.0 {
            return (0.0, 0.0);
        }
        let below = (0.5 + (y - top)).clamp(0.0, 1.0);
        // Posts: distance to the nearest post's edge (1 px antialiasing).
        let w = self.post_width_px;
        let mut q = x.rem_euclid(self.post_spacing_px);
        if q > 0.5 * (self.post_spacing_px + w) {
            q -= self.post_spacing_px;
        }
        let post = (0.5 + q.min(w - q)).clamp(0.0, 1.0);
        let rail_at = |y0: f64| (0.5 + (y - y0).min(y0 + self.rail_px - y)).clamp(0.0, 1.0);
        let span = rows as f64 - top;
        let rails = rail_at(top + 0.2 * span).max(rail_at(top + 0.65 * span));
        let alpha = (below * post.max(rails)).clamp(0.0, 1.0);
        if alpha <= 0.0 {
            return (0.0, 0.0);
        }
        let grain = 12.0 * (0.9 * x + 2.5 * (0.21 * y).sin()).sin() + 8.0 * (0.37 * y + 1.3 * (0.5 * x).sin()).sin();
        (alpha as f32, (self.grey + grain).clamp(0.0, 255.0) as f32)
    }
}
