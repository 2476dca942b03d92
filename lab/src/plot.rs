//! Line plots as PNG, self-contained: axes, grid, tick labels, legend.
//!
//! plotters needs system fonts (font-kit) for any text, which these machines
//! may lack; this draws its own text with a 3×5 pixel font scaled up, so plots
//! render identically everywhere with no font files.

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use std::path::Path;

use crate::train::EpochLog;

/// 3×5 glyphs, rows top to bottom, '#' = ink.
fn glyph(c: char) -> [&'static str; 5] {
    match c.to_ascii_uppercase() {
        '0' => ["###", "#.#", "#.#", "#.#", "###"],
        '1' => [".#.", "##.", ".#.", ".#.", "###"],
        '2' => ["###", "..#", "###", "#..", "###"],
        '3' => ["###", "..#", "###", "..#", "###"],
        '4' => ["#.#", "#.#", "###", "..#", "..#"],
        '5' => ["###", "#..", "###", "..#", "###"],
        '6' => ["###", "#..", "###", "#.#", "###"],
        '7' => ["###", "..#", "..#", "..#", "..#"],
        '8' => ["###", "#.#", "###", "#.#", "###"],
        '9' => ["###", "#.#", "###", "..#", "###"],
        '.' => ["...", "...", "...", "...", ".#."],
        '-' => ["...", "...", "###", "...", "..."],
        '+' => ["...", ".#.", "###", ".#.", "..."],
        '%' => ["#.#", "..#", ".#.", "#..", "#.#"],
        '/' => ["..#", "..#", ".#.", "#..", "#.."],
        '(' => [".#.", "#..", "#..", "#..", ".#."],
        ')' => [".#.", "..#", "..#", "..#", ".#."],
        '=' => ["...", "###", "...", "###", "..."],
        ':' => ["...", ".#.", "...", ".#.", "..."],
        'A' => ["###", "#.#", "###", "#.#", "#.#"],
        'B' => ["##.", "#.#", "##.", "#.#", "##."],
        'C' => ["###", "#..", "#..", "#..", "###"],
        'D' => ["##.", "#.#", "#.#", "#.#", "##."],
        'E' => ["###", "#..", "##.", "#..", "###"],
        'F' => ["###", "#..", "##.", "#..", "#.."],
        'G' => ["###", "#..", "#.#", "#.#", "###"],
        'H' => ["#.#", "#.#", "###", "#.#", "#.#"],
        'I' => ["###", ".#.", ".#.", ".#.", "###"],
        'J' => ["..#", "..#", "..#", "#.#", "###"],
        'K' => ["#.#", "#.#", "##.", "#.#", "#.#"],
        'L' => ["#..", "#..", "#..", "#..", "###"],
        'M' => ["#.#", "###", "###", "#.#", "#.#"],
        'N' => ["##.", "#.#", "#.#", "#.#", "#.#"],
        'O' => ["###", "#.#", "#.#", "#.#", "###"],
        'P' => ["###", "#.#", "###", "#..", "#.."],
        'Q' => ["###", "#.#", "#.#", "###", "..#"],
        'R' => ["##.", "#.#", "##.", "#.#", "#.#"],
        'S' => ["###", "#..", "###", "..#", "###"],
        'T' => ["###", ".#.", ".#.", ".#.", ".#."],
        'U' => ["#.#", "#.#", "#.#", "#.#", "###"],
        'V' => ["#.#", "#.#", "#.#", "#.#", ".#."],
        'W' => ["#.#", "#.#", "###", "###", "#.#"],
        'X' => ["#.#", "#.#", ".#.", "#.#", "#.#"],
        'Y' => ["#.#", "#.#", ".#.", ".#.", ".#."],
        'Z' => ["###", "..#", ".#.", "#..", "###"],
        _ => ["...", "...", "...", "...", "..."],
    }
}

const INK: Rgb<u8> = Rgb([40, 40, 40]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);

fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, scale: i64, colour: Rgb<u8>) {
    for (i, c) in s.chars().enumerate() {
        for (r, row) in glyph(c).iter().enumerate() {
            for (col, ch) in row.chars().enumerate() {
                if ch == '#' {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(
                                img,
                                x + (i as i64 * 4 + col as i64) * scale + dx,
                                y + r as i64 * scale + dy,
                                colour,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn text_width(s: &str, scale: i64) -> i64 {
    s.chars().count() as i64 * 4 * scale
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn line(img: &mut RgbImage, (x0, y0): (f64, f64), (x1, y1): (f64, f64), c: Rgb<u8>, width: i64) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        for dy in -(width / 2)..=(width / 2) {
            for dx in -(width / 2)..=(width / 2) {
                put(img, x.round() as i64 + dx, y.round() as i64 + dy, c);
            }
        }
    }
}

/// One line of a plot.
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
    pub log_y: bool,
    pub series: Vec<Series>,
}

fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

impl Chart {
    /// Render to a `width × height` image.
    pub fn render(&self, width: u32, height: u32) -> RgbImage {
        let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
        let (l, r, t, b) = (90.0, 30.0, 50.0, 70.0);
        let (w, h) = (width as f64 - l - r, height as f64 - t - b);
        let pts: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
            .collect();
        let fy = |y: f64| if self.log_y { y.log10() } else { y };
        let (mut x0, mut x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.0), a.1.max(p.0))
        });
        let (mut y0, mut y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(fy(p.1)), a.1.max(fy(p.1)))
        });
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if y1 <= y0 {
            y1 = y0 + 1.0;
        }
        let pad = (y1 - y0) * 0.05;
        let (y0, y1) = (y0 - pad, y1 + pad);
        let px = |x: f64| l + (x - x0) / (x1 - x0) * w;
        let py = |y: f64| t + h - (fy(y) - y0) / (y1 - y0) * h;
        // Grid and ticks.
        for k in 0..=5 {
            let fx = x0 + (x1 - x0) * k as f64 / 5.0;
            let gx = px(fx);
            line(&mut img, (gx, t), (gx, t + h), GRID, 1);
            let lab = fmt_tick(fx);
            text(
                &mut img,
                gx as i64 - text_width(&lab, 2) / 2,
                (t + h + 10.0) as i64,
                &lab,
                2,
                INK,
            );
            let fyv = y0 + (y1 - y0) * k as f64 / 5.0;
            let v = if self.log_y { 10f64.powf(fyv) } else { fyv };
            let gy = t + h - (fyv - y0) / (y1 - y0) * h;
            line(&mut img, (l, gy), (l + w, gy), GRID, 1);
            let lab = fmt_tick(v);
            text(
                &mut img,
                l as i64 - 8 - text_width(&lab, 2),
                gy as i64 - 5,
                &lab,
                2,
                INK,
            );
        }
        line(&mut img, (l, t + h), (l + w, t + h), INK, 1);
        line(&mut img, (l, t), (l, t + h), INK, 1);
        for s in &self.series {
            let c = Rgb(s.colour);
            let ps: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
                .map(|&(x, y)| (px(x), py(y)))
                .collect();
            for w2 in ps.windows(2) {
                line(&mut img, w2[0], w2[1], c, 2);
            }
            for &p in &ps {
                line(&mut img, (p.0 - 2.0, p.1), (p.0 + 2.0, p.1), c, 3);
            }
        }
        text(&mut img, l as i64, 15, &self.title, 3, INK);
        let xl = &self.x_label;
        text(
            &mut img,
            (l + w / 2.0) as i64 - text_width(xl, 2) / 2,
            height as i64 - 28,
            xl,
            2,
            INK,
        );
        text(&mut img, 8, (t - 20.0) as i64, &self.y_label, 2, INK);
        // Legend, top right.
        for (i, s) in self.series.iter().enumerate() {
            let y = t as i64 + 10 + i as i64 * 18;
            let x = (l + w) as i64 - 10 - text_width(&s.name, 2) - 24;
            line(
                &mut img,
                (x as f64, y as f64 + 5.0),
                (x as f64 + 16.0, y as f64 + 5.0),
                Rgb(s.colour),
                3,
            );
            text(&mut img, x + 22, y, &s.name, 2, INK);
        }
        img
    }

    pub fn save(&self, path: &Path, width: u32, height: u32) -> Result<()> {
        self.render(width, height)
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

    #[test]
    fn a_chart_draws_its_series_in_their_colours() {
        let c = Chart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            log_y: false,
            series: vec![Series {
                name: "a".into(),
                colour: [200, 0, 0],
                points: vec![(0.0, 0.0), (1.0, 1.0)],
            }],
        };
        let img = c.render(300, 200);
        let red = img.pixels().filter(|p| p.0 == [200, 0, 0]).count();
        assert!(red > 100, "{red} red pixels");
    }
}
