//! The legend drawn on a picture: the simulated time, and a colour bar with the coloured
//! quantity's name, units and scale (the values at its two ends).
//!
//! It sits in a white panel in the top-left corner, drawn over the scene, in the built-in bitmap
//! font (`super::font`) at a size that grows with the image (one font pixel per image pixel up
//! to 599 pixels on the shorter side, two up to 899, and so on):
//!
//! ```text
//! t = 0.2500 s
//! speed (m/s)
//! [colour bar, viridis from left to right]
//! 0                  2.46
//! ```

use super::Image;
use super::colormap::{to_byte, viridis};
use super::font::{GLYPH_HEIGHT, draw_text, fill_rect, text_width};

/// What [`Image::draw_legend`] writes on a picture.
#[derive(Debug, Clone, PartialEq)]
pub struct Legend {
    /// Name of the coloured quantity, e.g. `speed`.
    pub quantity: String,
    /// Its units, e.g. `m/s` (empty: none shown).
    pub unit: String,
    /// The value drawn with the colour map's first colour (left end of the bar).
    pub min: f64,
    /// The value drawn with its last colour (right end; larger values are drawn in it too).
    pub max: f64,
    /// The simulated time of the picture in s, shown above the bar (`None`: not shown).
    pub time: Option<f64>,
}

impl Legend {
    /// The legend of [`render`](super::render)'s colouring: speed in m/s from 0 to `max_speed`
    /// (the scale [`speed_scale`](super::speed_scale) gives), at simulated time `time`.
    pub fn speed(max_speed: f64, time: Option<f64>) -> Legend {
        Legend {
            quantity: "speed".into(),
            unit: "m/s".into(),
            min: 0.0,
            max: max_speed,
            time,
        }
    }

    /// The title above the bar: `quantity (unit)`.
    fn title(&self) -> String {
        if self.unit.is_empty() {
            self.quantity.clone()
        } else {
            format!("{} ({})", self.quantity, self.unit)
        }
    }
}

/// Panel background, border, text and bar frame colours.
const PANEL: [u8; 3] = [255, 255, 255];
const BORDER: [u8; 3] = [150, 150, 150];
const TEXT: [u8; 3] = [20, 20, 20];

/// A rectangle of pixels: top-left corner, width and height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Rect {
    pub(super) x: u32,
    pub(super) y: u32,
    pub(super) width: u32,
    pub(super) height: u32,
}

/// Where each part of the legend goes on an image.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Layout {
    /// Image pixels per font pixel.
    pub(super) scale: u32,
    /// The white panel behind it all.
    pub(super) panel: Rect,
    /// The time line, its top-left corner and text (when there is a time).
    pub(super) time: Option<(u32, u32, String)>,
    /// The title's top-left corner and text.
    pub(super) title: (u32, u32, String),
    /// The colour bar.
    pub(super) bar: Rect,
    /// The scale's two labels: top-left corners and texts (the maximum right-aligned).
    pub(super) labels: [(u32, u32, String); 2],
}

/// The legend's layout on an image of `width` × `height` pixels.
pub(super) fn layout(legend: &Legend, width: u32, height: u32) -> Layout {
    let scale = (width.min(height) / 300).max(1);
    let unit = |n: u32| n * scale;
    let line = unit(GLYPH_HEIGHT + 2);
    let (margin, pad) = (unit(3), unit(3));
    let time = legend.time.map(|t| format!("t = {} s", format_time(t)));
    let title = legend.title();
    let low = format_value(legend.min);
    let high = format_value(legend.max);
    let bar_width = [
        unit(64),
        text_width(&title, scale),
        time.as_deref().map_or(0, |t| text_width(t, scale)),
        text_width(&low, scale) + unit(6) + text_width(&high, scale),
    ]
    .into_iter()
    .max()
    .unwrap_or(0);
    let left = margin + pad;
    let mut y = margin + pad;
    let time = time.map(|text| {
        let placed = (left, y, text);
        y += line;
        placed
    });
    let title = (left, y, title);
    y += line;
    let bar = Rect {
        x: left,
        y,
        width: bar_width,
        height: unit(5),
    };
    y += bar.height + unit(2);
    let high_x = left + bar_width - text_width(&high, scale);
    let labels = [(left, y, low), (high_x, y, high)];
    y += unit(GLYPH_HEIGHT);
    Layout {
        scale,
        panel: Rect {
            x: margin,
            y: margin,
            width: bar_width + 2 * pad,
            height: y + pad - margin,
        },
        time,
        title,
        bar,
        labels,
    }
}

impl Image {
    /// Draws `legend` in the top-left corner, over what is there: a white panel with the
    /// simulated time, the quantity's name and units, a colour bar running through the colour
    /// map (viridis) from `legend.min` on the left to `legend.max` on the right, and those two
    /// values under its ends (laid out as `render::legend` describes). What does not fit a small
    /// image is clipped.
    pub fn draw_legend(&mut self, legend: &Legend) {
        let layout = layout(legend, self.width, self.height);
        let Layout {
            scale, panel, bar, ..
        } = layout;
        fill_rect(self, panel.x, panel.y, panel.width, panel.height, BORDER);
        fill_rect(
            self,
            panel.x + 1,
            panel.y + 1,
            panel.width.saturating_sub(2),
            panel.height.saturating_sub(2),
            PANEL,
        );
        for (x, y, text) in layout.time.iter().chain([&layout.title]) {
            draw_text(self, *x, *y, text, scale, TEXT);
        }
        for (x, y, text) in &layout.labels {
            draw_text(self, *x, *y, text, scale, TEXT);
        }
        // A one-pixel frame, then the colours, one per column.
        fill_rect(
            self,
            bar.x.saturating_sub(1),
            bar.y.saturating_sub(1),
            bar.width + 2,
            bar.height + 2,
            TEXT,
        );
        for i in 0..bar.width {
            let t = (f64::from(i) + 0.5) / f64::from(bar.width);
            let colour = viridis(t).map(to_byte);
            fill_rect(self, bar.x + i, bar.y, 1, bar.height, colour);
        }
    }
}

/// A value of the scale to three significant digits: `0`, `2.46`, `24.6`, `0.0123`, `1.23e-5`.
pub(super) fn format_value(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor();
    if (-2.0..4.0).contains(&magnitude) {
        let decimals = (2.0 - magnitude).max(0.0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.2e}")
    }
}

/// A simulated time in s: four decimals (`0.2500`, `12.0000`), or three significant digits in
/// scientific notation below 0.01 s (`1.23e-4`).
pub(super) fn format_time(t: f64) -> String {
    if t != 0.0 && t.abs() < 0.01 {
        format!("{t:.2e}")
    } else {
        format!("{t:.4}")
    }
}
