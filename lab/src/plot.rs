//! Line plots as PNG (axes, grid, tick labels, legend), drawn by plotters on
//! its bitmap backend. Text uses a font compiled into the binary (Ubuntu
//! Light from `epaint_default_fonts`, registered with plotters' `ab_glyph`
//! renderer), so a plot looks the same on every machine and needs no system
//! fonts — plotters' default text path (font-kit) would need them.

use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow};
use image::RgbImage;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::train::EpochLog;

/// The name the bundled font is registered under.
const FONT: &str = "lhgd-sans";

/// Registers the bundled font with plotters once per process.
fn font() -> Result<&'static str> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok()
    });
    if ok {
        Ok(FONT)
    } else {
        Err(anyhow!("the bundled plot font does not parse"))
    }
}

/// One line of a chart.
pub struct Series {
    pub name: String,
    pub colour: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

/// A line chart.
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Logarithmic y axis (points with y ≤ 0 are left out).
    pub log_y: bool,
    pub series: Vec<Series>,
}

impl Chart {
    /// The series' drawable points: finite, and positive on a log axis.
    fn points(&self, s: &Series) -> Vec<(f64, f64)> {
        s.points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
            .collect()
    }

    /// The axes' ranges over every drawable point, never empty; a linear y
    /// range gets 5 % room above and below, a log one a factor 1.2.
    fn ranges(&self) -> (Range<f64>, Range<f64>) {
        let pts: Vec<(f64, f64)> = self.series.iter().flat_map(|s| self.points(s)).collect();
        let span = |v: &mut dyn Iterator<Item = f64>| {
            v.fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| {
                (a.0.min(x), a.1.max(x))
            })
        };
        let (mut x0, mut x1) = span(&mut pts.iter().map(|p| p.0));
        let (mut y0, mut y1) = span(&mut pts.iter().map(|p| p.1));
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 1.0, 2.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if self.log_y {
            if y1 <= y0 {
                y1 = y0 * 10.0;
            }
            (x0..x1, y0 / 1.2..y1 * 1.2)
        } else {
            if y1 <= y0 {
                y1 = y0 + 1.0;
            }
            let pad = (y1 - y0) * 0.05;
            (x0..x1, y0 - pad..y1 + pad)
        }
    }

    /// Render to a `width × height` image.
    pub fn render(&self, width: u32, height: u32) -> Result<RgbImage> {
        let font = font()?;
        let mut buf = vec![0u8; width as usize * height as usize * 3];
        let (xs, ys) = self.ranges();
        {
            let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
            let drawn = if self.log_y {
                self.draw(&root, font, xs, ys.log_scale())
            } else {
                self.draw(&root, font, xs, ys)
            };
            drawn.map_err(|e| anyhow!("drawing the chart `{}`: {e}", self.title))?;
        }
        RgbImage::from_raw(width, height, buf).context("the chart's pixel buffer has the wrong size")
    }

    fn draw<Y>(
        &self,
        root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
        font: &str,
        xs: Range<f64>,
        ys: Y,
    ) -> Result<(), Box<dyn std::error::Error>>
    where
        Y: AsRangedCoord<Value = f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (font, 20))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(xs, ys)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style((font, 14))
            .axis_desc_style((font, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for s in &self.series {
            let colour = RGBColor(s.colour[0], s.colour[1], s.colour[2]);
            let pts = self.points(s);
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(3)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        }
        chart
            .configure_series_labels()
            .label_font((font, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
        Ok(())
    }

    pub fn save(&self, path: &Path, width: u32, height: u32) -> Result<()> {
        self.render(width, height)?
            .save(path)
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// The training curve: train and validation loss per epoch (log scale).
pub fn loss_curve(logs: &[EpochLog], path: &Path) -> Result<()> {
    Chart {
        title: "training loss (smooth l1)".into(),
        x_label: "epoch".into(),
        y_label: "loss".into(),
        log_y: true,
        series: vec![
            Series {
                name: "train".into(),
                colour: [214, 96, 77],
                points: logs.iter().map(|l| (l.epoch as f64, l.train)).collect(),
            },
            Series {
                name: "validation".into(),
                colour: [67, 147, 195],
                points: logs.iter().map(|l| (l.epoch as f64, l.val)).collect(),
            },
        ],
    }
    .save(path, 800, 500)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(log_y: bool, points: Vec<(f64, f64)>) -> Chart {
        Chart {
            title: "a title".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            log_y,
            series: vec![Series {
                name: "a".into(),
                colour: [200, 0, 0],
                points,
            }],
        }
    }

    #[test]
    fn a_chart_draws_its_series_in_their_colours_and_its_text() {
        for log_y in [false, true] {
            let img = chart(log_y, vec![(0.0, 0.5), (1.0, 1.0), (2.0, 0.1)])
                .render(300, 200)
                .unwrap();
            let red = img.pixels().filter(|p| p.0 == [200, 0, 0]).count();
            assert!(red > 100, "log_y {log_y}: {red} red pixels");
            // Text and axes: dark pixels that are neither white nor the series.
            let ink = img.pixels().filter(|p| p.0.iter().all(|&c| c < 100)).count();
            assert!(ink > 200, "log_y {log_y}: {ink} dark pixels");
        }
    }

    #[test]
    fn degenerate_series_still_render() {
        for pts in [vec![], vec![(1.0, 1.0)], vec![(0.0, f64::NAN), (1.0, -1.0)]] {
            for log_y in [false, true] {
                let img = chart(log_y, pts.clone()).render(200, 150).unwrap();
                assert_eq!(img.dimensions(), (200, 150));
            }
        }
    }
}
