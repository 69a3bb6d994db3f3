//! `plots/*.png`: error per frame per camera, and the optimiser's progress.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use clothfit_cloth::scene::RunResult;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// Where setup.sh's `fonts-dejavu-core` puts the font the plots' text is drawn in.
const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Registers the plot font once; plots cannot be drawn without it.
fn ensure_font() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT)
                .map_err(|e| format!("{FONT}: {e} (install fonts-dejavu-core)"))?;
            // The font lives for the whole process; plotters wants it 'static.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| format!("{FONT}: not a usable font"))
        })
        .clone()
        .map_err(|e| anyhow!(e))
}

/// Tableau's 20 colours: the ten strong ones first, then their light partners, so that a plot
/// of up to 20 lines never repeats one. Beyond that, lines are told apart by point marks.
const COLOURS: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
];

/// One named line of (x, y) points.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// Draws `series` as lines into a PNG at `path`.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<()> {
    ensure_font()?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, 0.0f64, f64::NEG_INFINITY);
    for &(x, y) in all.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    // An empty or single-valued axis still needs a finite range to draw (plotters loops
    // forever placing ticks on an infinite one).
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        let start = if x0.is_finite() { x0.min(0.0) } else { 0.0 };
        (x0, x1) = (start, x0.min(x1).max(0.0) + 1.0);
    }
    if y0.partial_cmp(&y1) != Some(std::cmp::Ordering::Less) {
        y1 = y0 + 1.0;
    }
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    let draw = || -> Result<(), Box<dyn std::error::Error + '_>> {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1 * 1.05)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()?;
        for (k, s) in series.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let marked = (k / COLOURS.len()) % 2 == 1;
            chart
                .draw_series(
                    LineSeries::new(s.points.iter().copied(), colour.stroke_width(2))
                        .point_size(if marked { 4 } else { 0 }),
                )?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("drawing {}: {e}", path.display()))
}

/// `plots/error_per_frame.png`: each camera's normalised XOR per frame.
pub fn error_per_frame(dir: &Path, result: &RunResult) -> Result<()> {
    let Some(first) = result.frames.first() else {
        return Ok(());
    };
    let series: Vec<Series> = first
        .cameras
        .iter()
        .map(|(name, score)| Series {
            name: if score.usage.is_fit() {
                name.clone()
            } else {
                format!("{name} (validate)")
            },
            points: result
                .frames
                .iter()
                .map(|f| (f.frame as f64, f.cameras[name].xor))
                .collect(),
        })
        .collect();
    line_plot(
        &dir.join("plots/error_per_frame.png"),
        "Silhouette error per frame",
        "frame",
        "XOR / observed area",
        &series,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drawn(series: &[Series]) -> bool {
        let dir = std::env::temp_dir().join(format!("clothfit-plot-{}", std::process::id()));
        let path = dir.join(format!("{}.png", series.len()));
        line_plot(&path, "t", "x", "y", series).unwrap();
        let ok = std::fs::metadata(&path).is_ok_and(|m| m.len() > 0);
        let _ = std::fs::remove_dir_all(&dir);
        ok
    }

    #[test]
    fn plots_with_no_points_or_one_point_are_drawn() {
        assert!(drawn(&[]));
        let one = |x: f64| Series {
            name: "a".into(),
            points: vec![(x, 2.0)],
        };
        assert!(drawn(&[one(5.0)]));
        assert!(drawn(&[one(-3.0), one(-3.0)]));
        assert!(drawn(&[Series {
            name: "nan".into(),
            points: vec![(f64::NAN, f64::INFINITY)],
        }]));
    }
}
