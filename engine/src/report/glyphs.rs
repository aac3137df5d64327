//! The PNG's text, drawn glyph by glyph from the compiled-in Noto Sans.
//!
//! plotters' `ab_glyph` text path places each glyph's outline at the pen position
//! without the glyph's left side bearing and rounds the pen to whole pixels, so
//! letters crowd or part ("cl" reads as "d", the space of "timeout rate" vanishes).
//! [`Glyphs`] wraps a backend and draws text itself: every outline at the pen plus its
//! bearing, the pen advanced by the glyph's advance and the pair's kerning in
//! fractional pixels. It keeps plotters' layout box (the width the axes were laid out
//! with, the baseline half the font size below the box's top), its anchors and its
//! rotations; everything else goes to the wrapped backend.

use ab_glyph::{point, Font, FontRef, ScaleFont};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};
use std::sync::OnceLock;

/// The font every PNG text is drawn in (`notosans`' Noto Sans Regular).
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(notosans::REGULAR_TTF).ok())
        .as_ref()
}

/// The pixels of `text` at `size` px as (x, y, coverage), x from the pen's start and
/// y from the top of plotters' layout box.
pub fn rasterise(text: &str, size: f32) -> Vec<(i32, i32, f32)> {
    let Some(font) = font() else {
        return Vec::new();
    };
    let scaled = font.as_scaled(size);
    let baseline = size / 2.0;
    let mut pen = 0.0f32;
    let mut prev = None;
    let mut out = Vec::new();
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            pen += scaled.kern(p, id);
        }
        prev = Some(id);
        let glyph = id.with_scale_and_position(size, point(pen, baseline));
        if let Some(outline) = scaled.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|x, y, a| {
                out.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, a));
            });
        }
        pen += scaled.h_advance(id);
    }
    out
}

/// A backend whose text is drawn by [`rasterise`].
pub struct Glyphs<B>(pub B);

impl<B: DrawingBackend> DrawingBackend for Glyphs<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.0.estimate_text_size(text, style)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let ((min_x, min_y), (max_x, max_y)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let turn = style.transform();
        let (w, h) = self.get_size();
        for (x, y, a) in rasterise(text, style.size() as f32) {
            let (x, y) = turn.transform(x + dx - min_x, y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                let c = BackendColor {
                    alpha: color.alpha * f64::from(a),
                    rgb: color.rgb,
                };
                self.0.draw_pixel((x, y), c)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The columns of `text` holding ink (coverage over a half), left to right.
    fn inked_columns(text: &str, size: f32) -> Vec<i32> {
        let mut cols: Vec<i32> = rasterise(text, size)
            .into_iter()
            .filter(|p| p.2 > 0.5)
            .map(|p| p.0)
            .collect();
        cols.sort_unstable();
        cols.dedup();
        cols
    }

    /// The widest run of empty columns between the first and last inked one.
    fn widest_gap(text: &str, size: f32) -> i32 {
        inked_columns(text, size)
            .windows(2)
            .map(|w| w[1] - w[0] - 1)
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn letters_keep_their_bearings_and_spaces_their_width() {
        for size in [14.0f32, 16.0, 19.0, 26.0] {
            let font = font().unwrap().as_scaled(size);
            // Each glyph's ink starts at the pen plus its left side bearing: the "l" of
            // "cl" where the "c"'s advance and the bearing put it (plotters' path drew
            // it a bearing too far left, joining the two into a "d").
            let (c, l) = (font.glyph_id('c'), font.glyph_id('l'));
            let at = font.h_advance(c) + font.kern(c, l) + font.h_side_bearing(l);
            let alone = inked_columns("l", size)[0];
            let in_pair = *inked_columns("cl", size)
                .iter()
                .filter(|&&x| x as f32 >= at - 1.5)
                .min()
                .unwrap();
            assert!(
                (in_pair - alone) as f32 - (font.h_advance(c) + font.kern(c, l)) <= 1.0
                    && in_pair as f32 >= at - 1.5,
                "the l of cl at {in_pair} px, its place {at} px at {size} px"
            );
            if size >= 16.0 {
                assert!(widest_gap("cl", size) >= 1, "cl joined at {size} px");
            }
            // The space of "timeout rate" moves "rate" by its advance (plotters' path
            // rounded the pen and lost it): the ink ends that much further right than
            // without the space.
            let end = |t: &str| *inked_columns(t, size).last().unwrap();
            let space = font.h_advance(font.glyph_id(' '));
            let moved = (end("timeout rate") - end("timeoutrate")) as f32;
            assert!(
                (moved - space).abs() <= 1.0,
                "the space moved the text {moved} px, its advance is {space} px at {size} px"
            );
        }
    }

    #[test]
    fn the_ink_spans_the_width_the_axes_were_laid_out_with() {
        // plotters lays text out by advances and kerning; the drawn ink must fill that
        // box (to within the last glyph's side bearing), or labels drift off their ticks.
        let font = font().unwrap().as_scaled(16.0);
        for text in ["clipped surrogate loss", "timeout rate (TOR)", "0.25"] {
            let width: f32 = text.chars().map(|c| font.h_advance(font.glyph_id(c))).sum();
            let cols = inked_columns(text, 16.0);
            let (first, last) = (cols[0], *cols.last().unwrap());
            assert!((0..=2).contains(&first), "{text}: ink starts at {first}");
            assert!(
                (last as f32 - width).abs() <= 3.0,
                "{text}: ink ends at {last}, layout width {width}"
            );
        }
    }
}
