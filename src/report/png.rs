//! SVG pictures rendered to PNG with `resvg` (pure Rust; text with the system's fonts), for
//! CI artefacts and for checking a picture the way a person sees it.

/// Render an SVG document to PNG bytes at its own size.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, String> {
    render(svg)?
        .encode_png()
        .map_err(|e| format!("PNG encoding: {e}"))
}

/// The share of pixels that are not white once `svg` is rendered (a blank picture gives 0).
pub fn non_white_fraction(svg: &str) -> Result<f64, String> {
    let p = render(svg)?;
    let px = p.pixels();
    let drawn = px
        .iter()
        .filter(|c| c.red() < 250 || c.green() < 250 || c.blue() < 250)
        .count();
    Ok(drawn as f64 / px.len().max(1) as f64)
}

fn render(svg: &str) -> Result<resvg::tiny_skia::Pixmap, String> {
    let mut opt = resvg::usvg::Options::default();
    opt.fontdb_mut().load_system_fonts();
    let tree = resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| format!("SVG: {e}"))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| format!("cannot draw a {}x{} picture", size.width(), size.height()))?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}
