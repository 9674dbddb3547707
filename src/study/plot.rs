//! Log–log line plots as SVG, small and dependency-free: decade ticks, one
//! polyline with markers per series, a legend, and optional ringed points
//! (the Pareto front).

/// One series of (x, y) points, both > 0.
pub struct Series<'a> {
    pub label: &'a str,
    pub points: Vec<(f64, f64)>,
    /// (colour, dash) indices; None: by the series' position.
    pub style: Option<(usize, usize)>,
}

const COLOURS: [&str; 10] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"];
/// Line styles, one per round of the colours.
const DASHES: [&str; 4] = ["", "6 3", "2 2", "8 3 2 3"];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The decade range [10^lo, 10^hi] holding all values.
fn decades(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite() && *x > 0.0) {
        lo = lo.min(x.log10());
        hi = hi.max(x.log10());
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let (lo, hi) = (lo.floor(), hi.ceil());
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

/// A log–log plot: `series` as lines, `ringed` points marked with rings.
pub fn loglog(title: &str, xlabel: &str, ylabel: &str, series: &[Series], ringed: &[(f64, f64)]) -> String {
    let longest = series.iter().map(|s| s.label.chars().count()).max().unwrap_or(0).max(12) as f64;
    let r = 50.0 + 7.0 * longest;
    let (w, h) = (470.0 + r, 440.0f64.max(80.0 + 20.0 * (series.len() + 1) as f64));
    let (l, t, b) = (80.0, 40.0, 60.0);
    let (pw, ph) = (w - l - r, h - t - b);
    let (x0, x1) = decades(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = decades(series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let px = |x: f64| l + (x.log10() - x0) / (x1 - x0) * pw;
    let py = |y: f64| t + ph - (y.log10() - y0) / (y1 - y0) * ph;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        l + pw / 2.0,
        esc(title)
    );
    // grid and decade ticks
    for e in (x0 as i32)..=(x1 as i32) {
        let x = px(10f64.powi(e));
        s += &format!("<line x1=\"{x:.1}\" y1=\"{t}\" x2=\"{x:.1}\" y2=\"{}\" stroke=\"#ddd\"/>\n", t + ph);
        s += &format!("<text x=\"{x:.1}\" y=\"{}\" text-anchor=\"middle\">1e{e}</text>\n", t + ph + 18.0);
    }
    for e in (y0 as i32)..=(y1 as i32) {
        let y = py(10f64.powi(e));
        s += &format!("<line x1=\"{l}\" y1=\"{y:.1}\" x2=\"{}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>\n", l + pw);
        s += &format!("<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">1e{e}</text>\n", l - 6.0, y + 4.0);
    }
    s += &format!("<rect x=\"{l}\" y=\"{t}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n");
    s += &format!("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", l + pw / 2.0, h - 18.0, esc(xlabel));
    s += &format!(
        "<text x=\"18\" y=\"{}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">{}</text>\n",
        t + ph / 2.0,
        t + ph / 2.0,
        esc(ylabel)
    );
    for (i, se) in series.iter().enumerate() {
        let (ci, di) = se.style.unwrap_or((i, i / COLOURS.len()));
        let c = COLOURS[ci % COLOURS.len()];
        let dash = match DASHES[di % DASHES.len()] {
            "" => String::new(),
            d => format!(" stroke-dasharray=\"{d}\""),
        };
        let pts: Vec<(f64, f64)> =
            se.points.iter().copied().filter(|p| p.0 > 0.0 && p.1 > 0.0 && p.0.is_finite() && p.1.is_finite()).collect();
        let path: Vec<String> = pts.iter().map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1))).collect();
        s += &format!("<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"2\"{dash}/>\n", path.join(" "));
        for p in &pts {
            s += &format!("<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{c}\"/>\n", px(p.0), py(p.1));
        }
        let ly = t + 16.0 + 20.0 * i as f64;
        s += &format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{c}\" stroke-width=\"2\"{dash}/><text x=\"{}\" y=\"{}\">{}</text>\n",
            l + pw + 12.0,
            l + pw + 36.0,
            l + pw + 42.0,
            ly + 4.0,
            esc(se.label)
        );
    }
    if !ringed.is_empty() {
        for p in ringed.iter().filter(|p| p.0 > 0.0 && p.1 > 0.0) {
            s += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"7\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\"/>\n",
                px(p.0),
                py(p.1)
            );
        }
        let ly = t + 16.0 + 20.0 * series.len() as f64;
        s += &format!(
            "<circle cx=\"{}\" cy=\"{ly}\" r=\"7\" fill=\"none\" stroke=\"black\" stroke-width=\"1.5\"/><text x=\"{}\" y=\"{}\">Pareto front</text>\n",
            l + pw + 24.0,
            l + pw + 42.0,
            ly + 4.0
        );
    }
    s + "</svg>\n"
}

/// A 2D body to scale with crack paths: the body's box `lo..hi`, each
/// growth step's meshfree region (thin, fading from the first), the cracks
/// as given (thick grey) and the grown paths (red, a dot per step).
pub fn crack_paths(
    title: &str,
    (lo, hi): ([f64; 2], [f64; 2]),
    regions: &[Vec<([f64; 2], [f64; 2])>],
    given: &[Vec<[f64; 2]>],
    paths: &[Vec<[f64; 2]>],
) -> String {
    let (bw, bh) = (hi[0] - lo[0], hi[1] - lo[1]);
    let scale = 480.0 / bw.max(bh);
    let (m, t) = (30.0, 40.0);
    let (w, h) = (2.0 * m + bw * scale, t + m + bh * scale);
    let px = |x: f64| m + (x - lo[0]) * scale;
    let py = |y: f64| t + (hi[1] - y) * scale;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{w:.0}\" height=\"{h:.0}\" fill=\"white\"/>\n<text x=\"{:.1}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        w / 2.0,
        esc(title)
    );
    s += &format!(
        "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"#f4f4f4\" stroke=\"black\"/>\n",
        px(lo[0]),
        py(hi[1]),
        bw * scale,
        bh * scale
    );
    let n = regions.len().max(1) as f64;
    // each step's box(es), later steps darker
    for (k, (a, b)) in regions.iter().enumerate().flat_map(|(k, r)| r.iter().map(move |b| (k, b))) {
        let o = 0.25 + 0.75 * (k as f64 + 1.0) / n;
        s += &format!(
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"{}\" stroke-opacity=\"{o:.2}\" stroke-dasharray=\"4 2\"/>\n",
            px(a[0]),
            py(b[1]),
            (b[0] - a[0]) * scale,
            (b[1] - a[1]) * scale,
            COLOURS[0]
        );
    }
    let line = |p: &[[f64; 2]], style: &str| {
        let pts: Vec<String> = p.iter().map(|q| format!("{:.2},{:.2}", px(q[0]), py(q[1]))).collect();
        format!("<polyline points=\"{}\" fill=\"none\" {style}/>\n", pts.join(" "))
    };
    for p in paths {
        s += &line(p, &format!("stroke=\"{}\" stroke-width=\"2\"", COLOURS[1]));
        for q in p {
            s += &format!("<circle cx=\"{:.2}\" cy=\"{:.2}\" r=\"2.5\" fill=\"{}\"/>\n", px(q[0]), py(q[1]), COLOURS[1]);
        }
    }
    for p in given {
        s += &line(p, "stroke=\"#555\" stroke-width=\"4\"");
    }
    s += &format!(
        "<text x=\"{m}\" y=\"{:.1}\" font-size=\"11\">grey: as given; red: grown, a dot per step; dashed: each step's meshfree region</text>\n",
        h - 8.0
    );
    s + "</svg>\n"
}

/// Errors of rasterising a plot.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("the plot's SVG does not parse: {0}")]
    Svg(String),
    #[error("no font for the plot's text: install fonts-dejavu-core (or any sans-serif TrueType font)")]
    NoFont,
    #[error("the PNG could not be encoded: {0}")]
    Encode(String),
}

/// The SVG rasterised at twice its size (a PNG for documents that take no
/// SVG). Text is set in the system's sans-serif font (DejaVu Sans first).
pub fn png(svg: &str) -> Result<Vec<u8>, PngError> {
    use resvg::{tiny_skia, usvg};
    static FONTS: std::sync::OnceLock<std::sync::Arc<usvg::fontdb::Database>> = std::sync::OnceLock::new();
    let fonts = FONTS.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_system_fonts();
        db.set_sans_serif_family("DejaVu Sans");
        std::sync::Arc::new(db)
    });
    if fonts.is_empty() {
        return Err(PngError::NoFont);
    }
    let opt = usvg::Options { fontdb: fonts.clone(), ..Default::default() };
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| PngError::Svg(e.to_string()))?;
    let scale = 2.0;
    let size = tree.size().to_int_size().scale_by(scale).ok_or_else(|| PngError::Encode("empty plot".into()))?;
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| PngError::Encode("empty plot".into()))?;
    resvg::render(&tree, tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| PngError::Encode(e.to_string()))
}
