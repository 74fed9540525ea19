//! PNG plots of a fit, drawn so that no text covers data or other text.
//!
//! - [`fit_plot`]: one panel, the data points and the fitted curve of each series
//!   (direction, pump) on top, the residuals below; one legend entry per series in a
//!   strip between the title and the plot, never over the data.
//! - [`fit_grid`]: small multiples, one such panel (fit above, residuals below) per
//!   group (valve), with a single legend strip shared by all panels at the top of the
//!   figure.
//! - [`edge_grid`]: small multiples of recorded step responses (valve timing): per
//!   panel the measured traces of each edge direction, their mean, and labelled
//!   vertical marks (t_SOD, t_SOR, …) whose labels are stacked in a band above the
//!   panel's plotting area so that they overlap neither each other nor the curves.
//!
//! Every plot has a title, axis labels with units, and uses a colour-blind-safe
//! palette (Okabe–Ito). Lines two pixels wide are drawn as four offset one-pixel
//! lines: plotters joins the segments of a wide polyline with mitres, which shoot
//! far outside the plot at the sharp corners of a step response.
//!
//! Text is drawn with the font embedded in the binary ([`figure::font`]): plotters
//! panics on text when no font backend is available, and the lab's machines and CI
//! have no guaranteed system fonts.

use crate::error::{IdentifyError, Result};
use figure::axis::{fixed_label, padded_range, tick_decimals};
use figure::font::{self as plot_font, FAMILY};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// One series of a plot: measured points, the fitted curve, the residuals.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend label (e.g. `"positive"`, `"1→2"`); series of the same label share a
    /// colour across the panels of a [`fit_grid`].
    pub label: String,
    /// The fitted parameters in a few words (legend of a [`fit_plot`], note under the
    /// panel title of a [`fit_grid`]); empty for none.
    pub note: String,
    /// Measured points (x, y), in display units.
    pub points: Vec<(f64, f64)>,
    /// Fitted curve (x, y), in display units, sorted by x.
    pub curve: Vec<(f64, f64)>,
    /// Residuals (x, y − fit), in display units.
    pub residuals: Vec<(f64, f64)>,
}

/// Axis labels (with units) and title of a plot.
#[derive(Debug, Clone)]
pub struct Labels<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// x axis, with unit.
    pub x: &'a str,
    /// y axis, with unit.
    pub y: &'a str,
    /// Residual axis, with unit.
    pub residual: &'a str,
}

/// One panel of a [`fit_grid`].
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Panel title (e.g. the valve's name).
    pub title: String,
    /// The series of the panel.
    pub series: Vec<Series>,
}

/// A vertical mark of an [`EdgeGroup`] (a crossing time), labelled in the band above
/// the panel.
#[derive(Debug, Clone)]
pub struct Mark {
    /// Label (e.g. `"t_SOD"`).
    pub label: String,
    /// Position on the x axis, display units.
    pub x: f64,
    /// Level at which the mean trace crosses here (drawn as a marker), display units.
    pub level: Option<f64>,
    /// Dashed (a delay's end) or solid (a motion's end).
    pub dashed: bool,
}

/// The edges of one direction in a panel of an [`edge_grid`].
#[derive(Debug, Clone, Default)]
pub struct EdgeGroup {
    /// Measured traces (x, y) of every edge, display units.
    pub traces: Vec<Vec<(f64, f64)>>,
    /// The mean trace (x, y), display units.
    pub mean: Vec<(f64, f64)>,
    /// Vertical marks; the span between the first two is shaded.
    pub marks: Vec<Mark>,
}

/// One panel of an [`edge_grid`].
#[derive(Debug, Clone, Default)]
pub struct EdgePanel {
    /// Panel title (the valve's name).
    pub title: String,
    /// One line of text per group kind below the title (the identified times), in the
    /// group's colour.
    pub notes: Vec<String>,
    /// Per group kind ([`EdgeGrid::kinds`] order); `None` where no edge was timed.
    pub groups: Vec<Option<EdgeGroup>>,
}

/// Everything an [`edge_grid`] shows.
#[derive(Debug, Clone)]
pub struct EdgeGrid<'a> {
    /// Figure title.
    pub title: &'a str,
    /// x axis, with unit.
    pub x: &'a str,
    /// y axis, with unit.
    pub y: &'a str,
    /// Legend text of each group kind (e.g. energise, de-energise).
    pub kinds: &'a [&'a str],
    /// Legend text of the dashed and of the solid marks.
    pub marks: (&'a str, &'a str),
    /// The panels.
    pub panels: &'a [EdgePanel],
}

/// Writes a single-panel fit plot to `path` (PNG, 1100×820).
pub fn fit_plot(path: &Path, labels: &Labels<'_>, series: &[Series]) -> Result<()> {
    plot_font::register();
    draw_single(path, labels, series).map_err(|e| IdentifyError::Output { file: path.to_path_buf(), detail: e })
}

/// Writes small multiples of fit plots to `path` (PNG, 420×440 per panel, at most
/// four panels a row).
pub fn fit_grid(path: &Path, labels: &Labels<'_>, panels: &[Panel]) -> Result<()> {
    plot_font::register();
    draw_grid(path, labels, panels).map_err(|e| IdentifyError::Output { file: path.to_path_buf(), detail: e })
}

/// Writes small multiples of step responses to `path` (PNG, 420×400 per panel, at
/// most four panels a row).
pub fn edge_grid(path: &Path, g: &EdgeGrid<'_>) -> Result<()> {
    plot_font::register();
    draw_edges(path, g).map_err(|e| IdentifyError::Output { file: path.to_path_buf(), detail: e })
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;
type Res<T> = std::result::Result<T, String>;

fn er(x: impl std::fmt::Display) -> String {
    x.to_string()
}

/// Okabe–Ito colours (yellow left out: unreadable on white), then plotters' palette.
pub fn color(k: usize) -> RGBColor {
    const C: [RGBColor; 7] = [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(86, 180, 233),
        RGBColor(230, 159, 0),
        RGBColor(0, 0, 0),
    ];
    match C.get(k) {
        Some(c) => *c,
        None => {
            let c = Palette99::pick(k - C.len()).to_rgba();
            RGBColor(c.0, c.1, c.2)
        }
    }
}

const GREY: RGBColor = RGBColor(90, 90, 90);

/// (lo, hi) of the finite values, padded by 5 %; (0, 1) when there are none.
fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    padded_range(vals, 0.05, 1e-12)
}

/// Decimals for the tick labels of an axis spanning `lo..hi` with at most `n`
/// labels: as many as the step between labels needs.
fn decimals(lo: f64, hi: f64, n: usize) -> usize {
    tick_decimals(lo, hi, n, 12)
}

/// A tick label with `d` decimals ("0" rather than "-0.00"); scientific notation
/// for more than five decimals.
fn tick(v: f64, d: usize) -> String {
    if d > 5 {
        return if v == 0.0 || (v.abs() < 1e-12) { "0".into() } else { format!("{v:.1e}") };
    }
    fixed_label(v, d)
}

/// Text style of `px` pixels in colour `c`, anchored at `pos`.
fn font<'a>(px: u32, c: &'a RGBColor, pos: Pos) -> TextStyle<'a> {
    TextStyle::from((FAMILY, px).into_font()).color(c).pos(pos)
}

fn text_width(area: &Area<'_>, s: &str, px: u32) -> Res<i32> {
    let (w, _) = area.estimate_text_size(s, &font(px, &BLACK, Pos::new(HPos::Left, VPos::Top))).map_err(er)?;
    Ok(w as i32)
}

/// Draws `pts` (data coordinates of `c`) as a line two pixels wide: four one-pixel
/// polylines offset by a pixel right, down and both. A wide polyline of plotters joins its
/// segments with mitres, which shoot far out at a step response's sharp corners;
/// separate wide segments leave beads at the joints.
fn polyline(c: &Chart<'_, '_>, pts: &[(f64, f64)], col: RGBColor) -> Res<()> {
    if pts.len() < 2 {
        return Ok(());
    }
    let area = c.plotting_area().strip_coord_spec();
    let (bx, by) = area.get_base_pixel();
    let px: Vec<(i32, i32)> = pts.iter().map(|p| c.backend_coord(p)).map(|(x, y)| (x - bx, y - by)).collect();
    for (ox, oy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
        let shifted: Vec<(i32, i32)> = px.iter().map(|&(x, y)| (x + ox, y + oy)).collect();
        area.draw(&PathElement::new(shifted, col.stroke_width(1))).map_err(er)?;
    }
    Ok(())
}

// ---------------------------------------------------------------- legend strip

/// What a legend entry shows in front of its text.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Glyph {
    /// A filled square in the series colour.
    Swatch,
    /// A data marker.
    Marker,
    /// A line.
    Line,
    /// A marker on a line.
    MarkerLine,
    /// A vertical dashed line.
    VDashed,
    /// A vertical solid line over a shaded band.
    VBand,
}

struct Item {
    label: String,
    color: RGBColor,
    glyph: Glyph,
    /// Starts a new row.
    brk: bool,
}

impl Item {
    fn new(label: impl Into<String>, color: RGBColor, glyph: Glyph) -> Item {
        Item { label: label.into(), color, glyph, brk: false }
    }
    fn row(mut self) -> Item {
        self.brk = true;
        self
    }
}

const GLYPH_W: i32 = 28;
const ITEM_GAP: i32 = 26;

/// A row of a legend strip: (item, width) of its entries, and its width.
type Row = (Vec<(usize, i32)>, i32);

/// Rows of a legend strip `width` wide: a new row where the next item does not fit
/// or asks for one.
fn legend_rows(area: &Area<'_>, items: &[Item], px: u32, width: i32) -> Res<Vec<Row>> {
    let mut rows: Vec<Row> = vec![(Vec::new(), 0)];
    for (k, it) in items.iter().enumerate() {
        let w = GLYPH_W + 6 + text_width(area, &it.label, px)?;
        let row = rows.last_mut().expect("one row");
        let need = if row.0.is_empty() { w } else { row.1 + ITEM_GAP + w };
        if (need > width || it.brk) && !row.0.is_empty() {
            rows.push((vec![(k, w)], w));
        } else {
            row.0.push((k, w));
            row.1 = need;
        }
    }
    Ok(rows)
}

fn row_height(px: u32) -> i32 {
    px as i32 + 10
}

/// Height of the legend strip of `items` across `area`.
fn legend_height(area: &Area<'_>, items: &[Item], px: u32) -> Res<u32> {
    let w = area.dim_in_pixel().0 as i32 - 40;
    Ok((legend_rows(area, items, px, w)?.len() as i32 * row_height(px) + 8) as u32)
}

/// Draws the legend strip of `items` centred in `area`.
fn draw_legend(area: &Area<'_>, items: &[Item], px: u32) -> Res<()> {
    let (w, _) = area.dim_in_pixel();
    let rows = legend_rows(area, items, px, w as i32 - 40)?;
    let rh = row_height(px);
    // The rows left-aligned, as a block centred in the strip.
    let widest = rows.iter().map(|r| r.1).max().unwrap_or(0);
    for (r, (row, _)) in rows.iter().enumerate() {
        let mut x = (w as i32 - widest) / 2;
        let y = 4 + r as i32 * rh + rh / 2;
        for &(k, iw) in row {
            let it = &items[k];
            let c = it.color;
            let g = (x, y);
            match it.glyph {
                Glyph::Swatch => {
                    area.draw(&Rectangle::new([(g.0 + 6, g.1 - 7), (g.0 + 22, g.1 + 7)], c.filled())).map_err(er)?;
                }
                Glyph::Marker => area.draw(&Circle::new((g.0 + 14, g.1), 4, c.filled())).map_err(er)?,
                Glyph::Line => area
                    .draw(&PathElement::new(vec![(g.0, g.1), (g.0 + GLYPH_W, g.1)], c.stroke_width(2)))
                    .map_err(er)?,
                Glyph::MarkerLine => {
                    area.draw(&PathElement::new(vec![(g.0, g.1), (g.0 + GLYPH_W, g.1)], c.stroke_width(2)))
                        .map_err(er)?;
                    area.draw(&Circle::new((g.0 + 14, g.1), 3, c.mix(0.45).filled())).map_err(er)?;
                }
                Glyph::VDashed => {
                    for k in 0..3 {
                        let y0 = g.1 - 8 + k * 6;
                        area.draw(&PathElement::new(vec![(g.0 + 14, y0), (g.0 + 14, y0 + 3)], c.stroke_width(1)))
                            .map_err(er)?;
                    }
                }
                Glyph::VBand => {
                    area.draw(&Rectangle::new([(g.0 + 4, g.1 - 8), (g.0 + 14, g.1 + 8)], c.mix(0.15).filled()))
                        .map_err(er)?;
                    area.draw(&PathElement::new(vec![(g.0 + 14, g.1 - 8), (g.0 + 14, g.1 + 8)], c.stroke_width(1)))
                        .map_err(er)?;
                }
            }
            area.draw(&Text::new(
                it.label.clone(),
                (x + GLYPH_W + 6, y),
                font(px, &BLACK, Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(er)?;
            x += iw + ITEM_GAP;
        }
    }
    Ok(())
}

/// The figure's title, and below it the legend strip; returns the area left.
fn head<'a>(root: &Area<'a>, title: &str, items: &[Item], px: u32) -> Res<Area<'a>> {
    root.fill(&WHITE).map_err(er)?;
    let body = root.titled(title, (FAMILY, 24)).map_err(er)?;
    let lh = legend_height(&body, items, px)?;
    let (leg, rest) = body.split_vertically(lh);
    draw_legend(&leg, items, px)?;
    Ok(rest)
}

// ---------------------------------------------------------------- fit panels

/// Sizes of the text and label areas of a fit panel.
struct Style {
    tick_px: u32,
    desc_px: u32,
    y_area: u32,
    x_area: u32,
    marker: u32,
    ticks: usize,
}

const BIG: Style = Style { tick_px: 15, desc_px: 16, y_area: 90, x_area: 50, marker: 4, ticks: 10 };
const SMALL: Style = Style { tick_px: 12, desc_px: 13, y_area: 64, x_area: 40, marker: 3, ticks: 6 };

/// The fit (top area) and residual (bottom area) charts of `series`, each series in
/// `colors[k]`.
fn fit_charts(
    top: &Area<'_>,
    bottom: &Area<'_>,
    labels: &Labels<'_>,
    series: &[Series],
    colors: &[RGBColor],
    st: &Style,
) -> Res<()> {
    let xr = range(series.iter().flat_map(|s| s.points.iter().chain(&s.curve).chain(&s.residuals).map(|p| p.0)));
    let yr = range(series.iter().flat_map(|s| s.points.iter().chain(&s.curve).map(|p| p.1)));
    let rr = range(series.iter().flat_map(|s| s.residuals.iter().map(|p| p.1)).chain([0.0]));
    let (dx, dy, dr) =
        (decimals(xr.0, xr.1, st.ticks), decimals(yr.0, yr.1, st.ticks), decimals(rr.0, rr.1, st.ticks / 2 + 1));
    let light = RGBColor(225, 225, 225);
    let mut c = ChartBuilder::on(top)
        .margin_left(6)
        .margin_right(16)
        .margin_top(6)
        .x_label_area_size(st.x_area / 2 + 4)
        .y_label_area_size(st.y_area)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(er)?;
    c.configure_mesh()
        .y_desc(labels.y)
        .x_labels(st.ticks)
        .y_labels(st.ticks)
        .x_label_formatter(&|v| tick(*v, dx))
        .y_label_formatter(&|v| tick(*v, dy))
        .label_style((FAMILY, st.tick_px))
        .axis_desc_style((FAMILY, st.desc_px))
        .bold_line_style(light)
        .light_line_style(WHITE)
        .draw()
        .map_err(er)?;
    for (s, &col) in series.iter().zip(colors) {
        polyline(&c, &s.curve, col)?;
        let m = st.marker;
        c.draw_series(s.points.iter().map(|&p| Circle::new(p, m, col.mix(0.55).filled()))).map_err(er)?;
        c.draw_series(s.points.iter().map(|&p| Circle::new(p, m, col.stroke_width(1)))).map_err(er)?;
    }
    let mut r = ChartBuilder::on(bottom)
        .margin_left(6)
        .margin_right(16)
        .margin_top(4)
        .margin_bottom(4)
        .x_label_area_size(st.x_area)
        .y_label_area_size(st.y_area)
        .build_cartesian_2d(xr.0..xr.1, rr.0..rr.1)
        .map_err(er)?;
    r.configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.residual)
        .x_labels(st.ticks)
        .y_labels(st.ticks / 2 + 1)
        .x_label_formatter(&|v| tick(*v, dx))
        .y_label_formatter(&|v| tick(*v, dr))
        .label_style((FAMILY, st.tick_px))
        .axis_desc_style((FAMILY, st.desc_px))
        .bold_line_style(light)
        .light_line_style(WHITE)
        .draw()
        .map_err(er)?;
    r.draw_series(LineSeries::new([(xr.0, 0.0), (xr.1, 0.0)], BLACK.stroke_width(1))).map_err(er)?;
    for (s, &col) in series.iter().zip(colors) {
        let m = st.marker;
        r.draw_series(s.residuals.iter().map(|&p| Circle::new(p, m, col.mix(0.55).filled()))).map_err(er)?;
        r.draw_series(s.residuals.iter().map(|&p| Circle::new(p, m, col.stroke_width(1)))).map_err(er)?;
    }
    Ok(())
}

fn draw_single(path: &Path, labels: &Labels<'_>, series: &[Series]) -> Res<()> {
    let root = BitMapBackend::new(path, (1100, 820)).into_drawing_area();
    let colors: Vec<RGBColor> = (0..series.len()).map(color).collect();
    let mut items = vec![Item::new("measured", GREY, Glyph::Marker), Item::new("fit", GREY, Glyph::Line)];
    // Series with their fitted parameters one a row, series without any side by side.
    for (s, &c) in series.iter().zip(&colors) {
        items.push(if s.note.is_empty() {
            Item::new(s.label.clone(), c, Glyph::Swatch)
        } else {
            Item::new(format!("{}: {}", s.label, s.note), c, Glyph::Swatch).row()
        });
    }
    let rest = head(&root, labels.title, &items, 15)?;
    let h = rest.dim_in_pixel().1;
    let (top, bottom) = rest.split_vertically(h * 64 / 100);
    fit_charts(&top, &bottom, labels, series, &colors, &BIG)?;
    root.present().map_err(er)?;
    Ok(())
}

/// Columns and rows of a grid of `n` panels: about square, at most four columns.
fn grid_shape(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let cols = ((n as f64).sqrt().ceil() as usize).clamp(1, 4);
    (cols, n.div_ceil(cols))
}

/// Panel title and up to `notes.len()` coloured note lines at the top of `area`;
/// returns the area left.
fn panel_head<'a>(area: &Area<'a>, title: &str, notes: &[(String, RGBColor)]) -> Res<Area<'a>> {
    let (w, _) = area.dim_in_pixel();
    area.draw(&Text::new(title.to_string(), (w as i32 / 2, 4), font(17, &BLACK, Pos::new(HPos::Center, VPos::Top))))
        .map_err(er)?;
    let mut y = 26;
    for (s, c) in notes {
        area.draw(&Text::new(s.clone(), (w as i32 / 2, y), font(12, c, Pos::new(HPos::Center, VPos::Top))))
            .map_err(er)?;
        y += 15;
    }
    Ok(area.split_vertically(y as u32 + 2).1)
}

fn draw_grid(path: &Path, labels: &Labels<'_>, panels: &[Panel]) -> Res<()> {
    // One colour per series label, in order of first appearance.
    let mut names: Vec<&str> = Vec::new();
    for s in panels.iter().flat_map(|p| &p.series) {
        if !names.contains(&s.label.as_str()) {
            names.push(&s.label);
        }
    }
    let col_of = |l: &str| color(names.iter().position(|n| *n == l).unwrap_or(0));
    let (cols, rows) = grid_shape(panels.len());
    let (pw, ph) = (420u32.max(1000 / cols as u32), 440u32);
    let width = pw * cols as u32;
    let mut items = vec![Item::new("measured", GREY, Glyph::Marker), Item::new("fit", GREY, Glyph::Line)];
    items.extend(names.iter().map(|n| Item::new(n.to_string(), col_of(n), Glyph::Swatch)));
    // The legend's height is known only once the font can measure it: draw on a
    // scratch canvas of the figure's width first.
    let lh = {
        let mut scratch = vec![0u8; width as usize * 3];
        let probe = BitMapBackend::with_buffer(&mut scratch, (width, 1)).into_drawing_area();
        legend_height(&probe, &items, 15)?
    };
    let height = 44 + lh + ph * rows as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    let rest = head(&root, labels.title, &items, 15)?;
    let cells = rest.split_evenly((rows, cols));
    for (p, cell) in panels.iter().zip(&cells) {
        let colors: Vec<RGBColor> = p.series.iter().map(|s| col_of(&s.label)).collect();
        let notes: Vec<(String, RGBColor)> = p
            .series
            .iter()
            .zip(&colors)
            .filter(|(s, _)| !s.note.is_empty())
            .map(|(s, &c)| (format!("{}: {}", s.label, s.note), c))
            .collect();
        let body = panel_head(&cell.margin(4, 10, 4, 4), &p.title, &notes)?;
        let h = body.dim_in_pixel().1;
        let (top, bottom) = body.split_vertically(h * 62 / 100);
        fit_charts(&top, &bottom, labels, &p.series, &colors, &SMALL)?;
    }
    root.present().map_err(er)?;
    Ok(())
}

// ---------------------------------------------------------------- edge panels

/// A mark's label placed in the band above a plot: leader at `x` (pixels), text from
/// `s` to `s + w`, in `row` (0 = next to the plot).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tag {
    x: i32,
    s: i32,
    w: i32,
    row: usize,
}

/// Rows of the tags (leader x, text width) so that no text overlaps another and no
/// leader (a line from the plot up to its tag) crosses another tag's text. A tag
/// starts just right of its leader, shifted left to end before `right`.
fn stack_tags(tags: &[(i32, i32)], right: i32) -> Vec<Tag> {
    const GAP: i32 = 6;
    let mut order: Vec<usize> = (0..tags.len()).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(tags[k].0));
    let mut placed: Vec<(usize, Tag)> = Vec::new();
    for k in order {
        let (x, w) = tags[k];
        let s = (x + 3).min(right - w);
        let overlaps = |a: i32, b: i32, c: i32, d: i32| a < d + GAP && c < b + GAP;
        let mut row = 0;
        loop {
            let ok = placed.iter().all(|(_, t)| {
                let text_clash = t.row == row && overlaps(s, s + w, t.s, t.s + t.w);
                // Its leader crosses this text when it reaches higher.
                let their_leader = t.row > row && t.x >= s - 3 && t.x <= s + w + 4;
                // This leader crosses a lower text.
                let our_leader = t.row < row && x >= t.s - 3 && x <= t.s + t.w + 4;
                !(text_clash || their_leader || our_leader)
            });
            if ok {
                break;
            }
            row += 1;
        }
        placed.push((k, Tag { x, s, w, row }));
    }
    placed.sort_by_key(|(k, _)| *k);
    placed.into_iter().map(|(_, t)| t).collect()
}

const TAG_PX: u32 = 12;
const TAG_ROW: i32 = 15;

fn draw_edges(path: &Path, g: &EdgeGrid<'_>) -> Res<()> {
    let (cols, rows) = grid_shape(g.panels.len());
    let (pw, ph) = (420u32.max(1000 / cols as u32), 410u32);
    let width = pw * cols as u32;
    let mut items: Vec<Item> =
        g.kinds.iter().enumerate().map(|(k, l)| Item::new(l.to_string(), color(k), Glyph::MarkerLine)).collect();
    items.push(Item::new(g.marks.0, GREY, Glyph::VDashed));
    items.push(Item::new(g.marks.1, GREY, Glyph::VBand));
    let lh = {
        let mut scratch = vec![0u8; width as usize * 3];
        let probe = BitMapBackend::with_buffer(&mut scratch, (width, 1)).into_drawing_area();
        legend_height(&probe, &items, 15)?
    };
    let height = 44 + lh + ph * rows as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    let rest = head(&root, g.title, &items, 15)?;
    let cells = rest.split_evenly((rows, cols));
    for (p, cell) in g.panels.iter().zip(&cells) {
        edge_panel(&root, &cell.margin(4, 10, 4, 4), g, p)?;
    }
    root.present().map_err(er)?;
    Ok(())
}

/// Points of `pts` with x inside `lo..=hi` (the plot's x range can be narrower than
/// the traces).
fn within(pts: &[(f64, f64)], lo: f64, hi: f64) -> Vec<(f64, f64)> {
    pts.iter().copied().filter(|p| p.0 >= lo && p.0 <= hi && p.1.is_finite()).collect()
}

fn edge_panel(root: &Area<'_>, cell: &Area<'_>, g: &EdgeGrid<'_>, p: &EdgePanel) -> Res<()> {
    let notes: Vec<(String, RGBColor)> = p.notes.iter().enumerate().map(|(k, s)| (s.clone(), color(k))).collect();
    let body = panel_head(cell, &p.title, &notes)?;
    let groups: Vec<(usize, &EdgeGroup)> =
        p.groups.iter().enumerate().filter_map(|(k, gr)| gr.as_ref().map(|gr| (k, gr))).collect();
    let all = || groups.iter().flat_map(|(_, gr)| gr.traces.iter().flatten().chain(&gr.mean));
    if groups.is_empty() {
        // Nothing to scale axes to: a framed note instead of a meaningless 0..1 chart.
        let inner = body.margin(6, SMALL.x_area, SMALL.y_area + 6, 16);
        let (iw, ih) = inner.dim_in_pixel();
        inner.draw(&Rectangle::new([(0, 0), (iw as i32 - 1, ih as i32 - 1)], GREY.mix(0.4))).map_err(er)?;
        inner
            .draw(&Text::new(
                "no edge timed",
                (iw as i32 / 2, ih as i32 / 2),
                font(14, &GREY, Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(er)?;
        return Ok(());
    }
    // x: the whole trace before the command, after it up to a little past the last
    // mark (the traces run on to several times the edge's duration, squeezing it).
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for q in all().filter(|q| q.0.is_finite()) {
        x0 = x0.min(q.0);
        x1 = x1.max(q.0);
    }
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = if x0.is_finite() { (x0, x0 + 1.0) } else { (0.0, 1.0) };
    }
    let last_mark = groups.iter().flat_map(|(_, gr)| gr.marks.iter().map(|m| m.x)).fold(f64::NEG_INFINITY, f64::max);
    if last_mark.is_finite() && last_mark > x0 {
        x1 = x1.min(last_mark + 0.35 * (last_mark - x0.min(0.0)) + 2.0);
    }
    let pad = 0.02 * (x1 - x0);
    let (x0, x1) = (x0 - pad, x1 + pad);
    let yr = range(all().filter(|p| p.0 >= x0 && p.0 <= x1).map(|p| p.1));
    let (dx, dy) = (decimals(x0, x1, 7), decimals(yr.0, yr.1, 6));
    let build = |area: &Area<'_>| -> Res<(i32, i32)> {
        let c = ChartBuilder::on(area)
            .margin_left(6)
            .margin_right(16)
            .x_label_area_size(SMALL.x_area)
            .y_label_area_size(SMALL.y_area)
            .build_cartesian_2d(x0..x1, yr.0..yr.1)
            .map_err(er)?;
        let (xs, _) = c.plotting_area().get_pixel_range();
        Ok((xs.start, xs.end))
    };
    // Tags: place with the x mapping (which does not depend on the band's height),
    // then reserve the band and draw the chart below it.
    let (px0, px1) = build(&body)?;
    let to_px = |x: f64| px0 + ((x - x0) / (x1 - x0) * (px1 - px0) as f64).round() as i32;
    let mut tag_in: Vec<(i32, i32)> = Vec::new();
    let mut tag_of: Vec<(usize, &Mark)> = Vec::new();
    for &(k, gr) in &groups {
        for m in gr.marks.iter().filter(|m| m.x >= x0 && m.x <= x1) {
            tag_in.push((to_px(m.x), text_width(root, &m.label, TAG_PX)?));
            tag_of.push((k, m));
        }
    }
    let tags = stack_tags(&tag_in, px1 + 12);
    let band_rows = tags.iter().map(|t| t.row + 1).max().unwrap_or(0);
    let band = band_rows as i32 * TAG_ROW + 4;
    let (_, chart_area) = body.split_vertically(band as u32);
    let mut c = ChartBuilder::on(&chart_area)
        .margin_left(6)
        .margin_right(16)
        .x_label_area_size(SMALL.x_area)
        .y_label_area_size(SMALL.y_area)
        .build_cartesian_2d(x0..x1, yr.0..yr.1)
        .map_err(er)?;
    c.configure_mesh()
        .x_desc(g.x)
        .y_desc(g.y)
        .x_labels(7)
        .y_labels(6)
        .x_label_formatter(&|v| tick(*v, dx))
        .y_label_formatter(&|v| tick(*v, dy))
        .label_style((FAMILY, SMALL.tick_px))
        .axis_desc_style((FAMILY, SMALL.desc_px))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(WHITE)
        .draw()
        .map_err(er)?;
    // Shaded motion spans and the vertical marks, under the data.
    for &(k, gr) in &groups {
        let col = color(k);
        if let [a, b, ..] = gr.marks.as_slice() {
            let (a, b) = (a.x.clamp(x0, x1), b.x.clamp(x0, x1));
            c.draw_series([Rectangle::new([(a.min(b), yr.0), (a.max(b), yr.1)], col.mix(0.10).filled())])
                .map_err(er)?;
        }
        for m in gr.marks.iter().filter(|m| m.x >= x0 && m.x <= x1) {
            let line = [(m.x, yr.0), (m.x, yr.1)];
            if m.dashed {
                c.draw_series(DashedLineSeries::new(line, 5, 4, col.stroke_width(1))).map_err(er)?;
            } else {
                c.draw_series(LineSeries::new(line, col.stroke_width(1))).map_err(er)?;
            }
        }
    }
    for &(k, gr) in &groups {
        let col = color(k);
        for tr in &gr.traces {
            let pts = within(tr, x0, x1);
            c.draw_series(pts.iter().map(|&q| Circle::new(q, 2, col.mix(0.35).filled()))).map_err(er)?;
        }
    }
    for &(k, gr) in &groups {
        polyline(&c, &within(&gr.mean, x0, x1), color(k))?;
        for m in gr.marks.iter().filter(|m| m.x >= x0 && m.x <= x1) {
            if let Some(l) = m.level {
                c.draw_series([Cross::new((m.x, l), 5, BLACK.stroke_width(2))]).map_err(er)?;
            }
        }
    }
    // The tags in the band, with leaders from the plot's top edge.
    let (_, ys) = c.plotting_area().get_pixel_range();
    let top = ys.start;
    for (t, (k, m)) in tags.iter().zip(&tag_of) {
        let col = color(*k);
        let ty = top - 4 - t.row as i32 * TAG_ROW - TAG_ROW / 2;
        let leader = vec![(t.x, top), (t.x, ty + 1)];
        root.draw(&PathElement::new(leader, col.stroke_width(1))).map_err(er)?;
        if t.s > t.x {
            root.draw(&PathElement::new(vec![(t.x, ty + 1), (t.s - 1, ty + 1)], col.stroke_width(1))).map_err(er)?;
        }
        root.draw(&Text::new(m.label.clone(), (t.s, ty), font(TAG_PX, &col, Pos::new(HPos::Left, VPos::Center))))
            .map_err(er)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use figure::axis::tick_step;

    fn series(label: &str) -> Series {
        Series {
            label: label.into(),
            note: "k = 1".into(),
            points: vec![(0.0, 1.0), (1.0, 2.0)],
            curve: vec![(0.0, 1.1), (1.0, 1.9)],
            residuals: vec![(0.0, -0.1), (1.0, 0.1)],
        }
    }

    fn is_png(p: &Path) -> bool {
        let bytes = std::fs::read(p).unwrap();
        &bytes[1..4] == b"PNG"
    }

    #[test]
    fn draws_a_png_with_text_without_system_fonts() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.png");
        let l = Labels { title: "test", x: "v [m/s]", y: "F [N]", residual: "r [N]" };
        fit_plot(&p, &l, &[series("a")]).unwrap();
        assert!(is_png(&p));
        // No series at all still gives a (blank) plot.
        fit_plot(&p, &l, &[]).unwrap();
        assert!(is_png(&p));
    }

    #[test]
    fn draws_a_grid_of_any_size() {
        let dir = tempfile::tempdir().unwrap();
        let l = Labels { title: "grid", x: "Δp [bar]", y: "q [L/min]", residual: "r [L/min]" };
        for n in [1, 2, 5, 11] {
            let p = dir.path().join(format!("g{n}.png"));
            let panels: Vec<Panel> = (0..n)
                .map(|k| Panel {
                    title: format!("V{k}"),
                    series: if k % 3 == 2 { vec![series("2→1")] } else { vec![series("1→2"), series("2→1")] },
                })
                .collect();
            fit_grid(&p, &l, &panels).unwrap();
            assert!(is_png(&p));
        }
    }

    #[test]
    fn tick_decimals_follow_the_label_step() {
        assert_eq!(tick_step(-790.0, 830.0, 10), 200.0);
        assert_eq!(decimals(-790.0, 830.0, 10), 0);
        assert_eq!(decimals(-0.0012, 0.0011, 4), 3);
        assert_eq!(decimals(-0.65, 0.45, 6), 1);
        assert_eq!(tick(-0.0001, 2), "0");
        assert_eq!(tick(0.25, 2), "0.25");
    }

    #[test]
    fn tags_never_overlap() {
        // Marks 4 px apart: the tags stack, the leftmost highest.
        let t = stack_tags(&[(100, 40), (104, 40), (300, 40), (302, 40)], 1000);
        for (i, a) in t.iter().enumerate() {
            for b in &t[i + 1..] {
                assert!(a.row != b.row || a.s + a.w < b.s || b.s + b.w < a.s, "{a:?} {b:?}");
            }
        }
        assert!(t[0].row > t[1].row);
        assert_eq!(t[1].row, 0);
        // One at the right edge is shifted left of the edge.
        let t = stack_tags(&[(995, 40)], 1000);
        assert!(t[0].s + t[0].w <= 1000);
    }
}
