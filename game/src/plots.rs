//! What the benchmark plots share: the bundled font and the legend's style.

use plotters::coord::CoordTranslate;
use plotters::prelude::*;

/// Makes the bundled DejaVu Sans plotters' "sans-serif" (no system fonts needed).
pub fn register_font() {
    static FONT: std::sync::Once = std::sync::Once::new();
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            crate::fonts::DEJAVU_SANS,
        );
    });
}

/// Draws the series' labels in a framed, half-transparent box at `at`
/// (a corner the plot's lines leave free).
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())
}
