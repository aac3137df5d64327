//! Figures a person can read: a title, panels with labelled axes (units in the
//! label), ticks, a legend, drawn with plotters as PNG and as SVG side by side.
//!
//! Text in the PNG is rasterised from Noto Sans Regular, which the `notosans` crate
//! compiles into the binary (laid out by plotters' `ab_glyph` font path, drawn glyph by
//! glyph by [`super::glyphs`]): nothing is read from the system or fetched at run time.
//! The SVG names the `sans-serif` family and leaves the glyphs to the viewer. A legend
//! stands in a strip to the right of its plot, never over the data.

use super::glyphs::Glyphs;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// How a line stands out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Emphasis {
    /// Drawn in its colour.
    Normal,
    /// Thick: the branch the run went on with.
    Highlight,
    /// Thin and pale: a branch left behind.
    Faint,
}

/// One line of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Its legend entry (lines with an empty label have none).
    pub label: String,
    /// (x, y) points in x order; non-finite values are left out.
    pub points: Vec<(f64, f64)>,
    /// Index into the palette.
    pub colour: usize,
    /// How it stands out.
    pub emphasis: Emphasis,
}

/// One chart of a figure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// The panel's caption.
    pub title: String,
    /// The x axis's label, with its unit.
    pub x_label: String,
    /// The y axis's label, with its unit.
    pub y_label: String,
    /// A fixed y range; else the data's, padded.
    pub y_range: Option<(f64, f64)>,
    /// Only whole-number x ticks (stages, counts).
    pub whole_x: bool,
    /// Its lines.
    pub lines: Vec<Line>,
}

/// A figure: a title over a grid of panels.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Figure {
    /// The figure's title.
    pub title: String,
    /// Its panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
}

/// A figure that could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct PlotError {
    /// The image.
    pub path: PathBuf,
    /// What failed.
    pub message: String,
}

/// Line colours, chosen to stay apart for colour-blind readers (Okabe–Ito, then grey);
/// lines past the eighth repeat them dashed.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(0, 0, 0),
];

const PANEL_WIDTH: u32 = 640;
const PANEL_HEIGHT: u32 = 320;
const TITLE_HEIGHT: u32 = 40;
/// The width of the legend's strip to the right of a plot (px).
const LEGEND_STRIP: u32 = 180;

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        // The bytes are a valid TrueType font shipped by the crate; a failure would
        // only leave the PNG without text, which the SVG still carries.
        let _ =
            plotters::style::register_font("sans-serif", FontStyle::Normal, notosans::REGULAR_TTF);
    });
}

/// Draws `fig` to `dir/stem.png` and `dir/stem.svg`.
pub fn save(fig: &Figure, dir: &Path, stem: &str) -> Result<(), PlotError> {
    register_font();
    let columns = fig.columns.clamp(1, fig.panels.len().max(1));
    let rows = fig.panels.len().div_ceil(columns).max(1);
    let size = (
        PANEL_WIDTH * columns as u32,
        TITLE_HEIGHT + PANEL_HEIGHT * rows as u32,
    );
    let png = dir.join(format!("{stem}.png"));
    let failed = |path: &Path| {
        let path = path.to_path_buf();
        move |e: String| PlotError { path, message: e }
    };
    let mut rgb = vec![0u8; 3 * size.0 as usize * size.1 as usize];
    draw(
        Glyphs(BitMapBackend::with_buffer(&mut rgb, size)).into_drawing_area(),
        fig,
        rows,
        columns,
    )
    .and_then(|()| write_png(&png, size, &rgb))
    .map_err(failed(&png))?;
    let svg = dir.join(format!("{stem}.svg"));
    draw(
        SVGBackend::new(&svg, size).into_drawing_area(),
        fig,
        rows,
        columns,
    )
    .map_err(failed(&svg))
}

/// Encodes 8-bit RGB pixels, row by row from the top, as a PNG file.
fn write_png(path: &Path, (width, height): (u32, u32), rgb: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(rgb).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    rows: usize,
    columns: usize,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (title, body) = root.split_vertically(TITLE_HEIGHT);
    title.titled(&fig.title, ("sans-serif", 26)).map_err(e)?;
    let areas = body.split_evenly((rows, columns));
    for (panel, area) in fig.panels.iter().zip(areas) {
        draw_panel(&area, panel).map_err(e)?;
    }
    root.present().map_err(e)
}

/// The x and y ranges of a panel's data, widened where they are empty or flat.
fn ranges(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let finite = || {
        panel
            .lines
            .iter()
            .flat_map(|l| l.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let span = |vals: &mut dyn Iterator<Item = f64>| {
        vals.fold(None, |acc: Option<(f64, f64)>, v| {
            Some(acc.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))))
        })
    };
    let (x0, x1) = span(&mut finite().map(|p| p.0)).unwrap_or((0.0, 1.0));
    let (x0, x1) = if x1 - x0 < 1e-9 {
        (x0 - 0.5, x1 + 0.5)
    } else if panel.whole_x {
        (x0 - 0.2, x1 + 0.2)
    } else {
        (x0, x1)
    };
    let y = panel.y_range.unwrap_or_else(|| {
        let (lo, hi) = span(&mut finite().map(|p| p.1)).unwrap_or((0.0, 1.0));
        let pad = ((hi - lo) * 0.05).max(1e-3 * hi.abs().max(1.0));
        (lo - pad, hi + pad)
    });
    ((x0, x1), y)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let ((x0, x1), (y0, y1)) = ranges(panel);
    let labelled: Vec<&Line> = panel.lines.iter().filter(|l| !l.label.is_empty()).collect();
    // The legend goes in a strip to the right of the plot, where it hides no line.
    let strip = !labelled.is_empty();
    let (w, _) = area.dim_in_pixel();
    let (plot, legend) = if strip {
        area.split_horizontally(w.saturating_sub(LEGEND_STRIP))
    } else {
        area.split_horizontally(w)
    };
    let mut chart = ChartBuilder::on(&plot)
        .caption(&panel.title, ("sans-serif", 19))
        .margin(10)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let whole = |x: &f64| {
        if (x - x.round()).abs() < 1e-6 {
            format!("{}", x.round() as i64)
        } else {
            String::new()
        }
    };
    let tick = |y: &f64| {
        // A tick a rounding error off 0 is 0; one a rounding error under 0.01, 0.01.
        let a = y.abs();
        if a < 1e-12 {
            "0".to_string()
        } else if !(0.00995..1e5).contains(&a) {
            format!("{y:.1e}")
        } else {
            let s = format!("{y:.3}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(238, 238, 238))
        .y_label_formatter(&tick);
    if panel.whole_x {
        mesh.x_label_formatter(&whole);
    } else {
        mesh.x_label_formatter(&tick);
    }
    mesh.draw()?;
    for line in &panel.lines {
        let style = line_style(line);
        let pts: Vec<(f64, f64)> = line
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let few = pts.len() <= 24;
        if line.colour >= PALETTE.len() {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, style))?;
        } else {
            chart.draw_series(LineSeries::new(pts.clone(), style))?;
        }
        if few {
            let r = if line.emphasis == Emphasis::Highlight {
                4
            } else {
                3
            };
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, r, style.filled())))?;
        }
    }
    if strip {
        for (k, line) in labelled.iter().enumerate() {
            let y = 40 + 20 * k as i32;
            let style = line_style(line);
            // Two dashes for a dashed line, one stroke for a solid one.
            let dashes: &[(i32, i32)] = if line.colour >= PALETTE.len() {
                &[(4, 12), (16, 24)]
            } else {
                &[(4, 24)]
            };
            for &(a, b) in dashes {
                legend.draw(&PathElement::new(vec![(a, y), (b, y)], style))?;
            }
            legend.draw(&Text::new(
                line.label.clone(),
                (30, y - 8),
                ("sans-serif", 14).into_font(),
            ))?;
        }
    }
    Ok(())
}

/// A line's stroke: its colour (the palette again, dashed, past its end) and weight.
fn line_style(line: &Line) -> ShapeStyle {
    let c = PALETTE[line.colour % PALETTE.len()];
    match line.emphasis {
        Emphasis::Highlight => c.stroke_width(3),
        Emphasis::Normal => c.stroke_width(2),
        Emphasis::Faint => c.mix(0.45).stroke_width(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        Figure {
            title: "Test metrics".into(),
            columns: 2,
            panels: vec![
                Panel {
                    title: "success".into(),
                    x_label: "stage".into(),
                    y_label: "rate (%)".into(),
                    y_range: Some((0.0, 100.0)),
                    whole_x: true,
                    lines: vec![Line {
                        label: "SR".into(),
                        points: vec![(1.0, 20.0), (2.0, 55.0), (3.0, f64::NAN)],
                        colour: 0,
                        emphasis: Emphasis::Highlight,
                    }],
                },
                Panel {
                    title: "empty".into(),
                    x_label: "episode".into(),
                    y_label: "return".into(),
                    ..Panel::default()
                },
            ],
        }
    }

    #[test]
    fn a_figure_is_written_as_png_and_svg_with_its_text() {
        let dir = tempfile::tempdir().unwrap();
        save(&figure(), dir.path(), "m").unwrap();
        let png = std::fs::read(dir.path().join("m.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let svg = std::fs::read_to_string(dir.path().join("m.svg")).unwrap();
        let texts: Vec<&str> = svg
            .split("<text")
            .skip(1)
            .filter_map(|t| Some(t.split_once('>')?.1.split_once("</text>")?.0.trim()))
            .collect();
        // Title, panel captions, axis labels, legend, and ticks: whole stages on x
        // (no "1.5"), 0–100 on y.
        for text in [
            "Test metrics",
            "success",
            "rate (%)",
            "stage",
            "SR",
            "1",
            "2",
            "0",
            "100",
            "episode",
            "return",
        ] {
            assert!(
                texts.contains(&text),
                "{text} missing from the SVG's {texts:?}"
            );
        }
        assert!(!texts.contains(&"1.5"), "{texts:?}");
    }

    #[test]
    fn the_png_carries_rasterised_text() {
        // The same figure with and without its words: the words must change pixels
        // (a PNG backend without a font draws none).
        let dir = tempfile::tempdir().unwrap();
        let mut bare = figure();
        bare.title.clear();
        for p in &mut bare.panels {
            p.title.clear();
            p.x_label.clear();
            p.y_label.clear();
        }
        save(&figure(), dir.path(), "a").unwrap();
        save(&bare, dir.path(), "b").unwrap();
        let a = std::fs::read(dir.path().join("a.png")).unwrap();
        let b = std::fs::read(dir.path().join("b.png")).unwrap();
        assert_ne!(a, b);
    }

    #[test]
    fn legends_stand_beside_the_data_not_on_it() {
        // Lines over the whole x range, in every corner: wherever a legend stood inside
        // the plot it would cover one. Each label must lie right of every data point.
        let corners = |c: usize, up: bool| Line {
            label: format!("line {c} with a long label (chosen)"),
            points: (0..=50)
                .map(|i| {
                    (
                        f64::from(i),
                        if up {
                            f64::from(i)
                        } else {
                            50.0 - f64::from(i)
                        },
                    )
                })
                .collect(),
            colour: c,
            emphasis: Emphasis::Normal,
        };
        let few = Panel {
            title: "few".into(),
            lines: vec![corners(0, true), corners(1, false)],
            ..Panel::default()
        };
        let many = Panel {
            title: "many".into(),
            lines: (0..9).map(|c| corners(c, c % 2 == 0)).collect(),
            ..Panel::default()
        };
        let fig = Figure {
            title: "legends".into(),
            columns: 2,
            panels: vec![few, many],
        };
        let dir = tempfile::tempdir().unwrap();
        save(&fig, dir.path(), "l").unwrap();
        let svg = std::fs::read_to_string(dir.path().join("l.svg")).unwrap();
        let attr = |tag: &str, name: &str| -> Option<String> {
            let (_, rest) = tag.split_once(&format!(" {name}=\""))?;
            Some(rest.split_once('"')?.0.to_string())
        };
        // The data lines (stroke 2) by panel: the left panel's and the right one's.
        let mut rightmost = [0i32; 2];
        for tag in svg.split("<polyline").skip(1) {
            if attr(tag, "stroke-width").as_deref() != Some("2") {
                continue;
            }
            for p in attr(tag, "points").unwrap().split_whitespace() {
                let x: i32 = p.split_once(',').unwrap().0.parse().unwrap();
                let k = usize::from(x >= PANEL_WIDTH as i32);
                rightmost[k] = rightmost[k].max(x);
            }
        }
        let mut labels = 0;
        for t in svg.split("<text").skip(1) {
            let (tag, rest) = t.split_once('>').unwrap();
            let text = rest.split_once("</text>").unwrap().0.trim();
            if !text.starts_with("line ") {
                continue;
            }
            labels += 1;
            let x: i32 = attr(tag, "x").unwrap().parse().unwrap();
            let k = usize::from(x >= PANEL_WIDTH as i32);
            assert!(
                x > rightmost[k],
                "{text} at x {x}, data up to {}",
                rightmost[k]
            );
        }
        assert_eq!(labels, 11);
    }

    #[test]
    fn flat_and_empty_data_get_a_usable_range() {
        let mut p = figure().panels[0].clone();
        p.y_range = None;
        p.lines[0].points = vec![(1.0, 5.0)];
        let ((x0, x1), (y0, y1)) = ranges(&p);
        assert!(x0 < 1.0 && x1 > 1.0 && y0 < 5.0 && y1 > 5.0);
        let ((x0, x1), (y0, y1)) = ranges(&Panel::default());
        assert!(x1 > x0 && y1 > y0);
    }
}
