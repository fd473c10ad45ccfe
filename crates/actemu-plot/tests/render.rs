//! Rendering figures to SVG and PNG and reading the pictures back.

use actemu_plot::{
    Band, Figure, Marker, Panel, PlotError, Scale, Series, Style, render, render_svg,
};

fn two_panels() -> Figure {
    let t: Vec<f64> = (0..500).map(|k| k as f64 * 1e-3).collect();
    Figure::new("two panels", "t (s)")
        .panel(
            Panel::new("δ (rad)")
                .series(Series::line(
                    "rudder",
                    t.iter().map(|&t| (t, (t * 20.0).sin())),
                ))
                .series(Series::line(
                    "elevon",
                    t.iter().map(|&t| (t, (t * 10.0).cos())),
                ))
                .band(Band {
                    label: "rate_limited".into(),
                    spans: vec![(0.1, 0.2), (0.3, 0.31)],
                }),
        )
        .panel(Panel::new("δ̇ (rad/s)").series(Series::line(
            "rudder",
            t.iter().map(|&t| (t, 20.0 * (t * 20.0).cos())),
        )))
        .note("a note under the panels")
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("actemu-plot-tests-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn svg_holds_the_axis_labels_legend_bands_and_notes() {
    let svg = render_svg(&two_panels()).unwrap();
    for text in [
        "two panels",
        "t (s)",
        "δ (rad)",
        "δ̇ (rad/s)",
        "rudder",
        "elevon",
        "rate_limited",
        "a note under the panels",
    ] {
        assert!(svg.contains(text), "the SVG lacks {text:?}");
    }
    // Two line series in the first panel, one in the second, plus legend
    // swatches: at least three polylines.
    assert!(
        svg.matches("<polyline").count() >= 3,
        "{}",
        svg.matches("<polyline").count()
    );
    // The two shaded spans.
    assert!(svg.matches("<rect").count() >= 3);
}

#[test]
fn png_decodes_with_the_figure_size_and_is_not_blank() {
    let fig = two_panels();
    let path = temp("two.png");
    render(&fig, &path).unwrap();
    let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), fig.size_px());
    let px = &buf[..info.buffer_size()];
    let white = px.chunks(3).filter(|p| p == &[255, 255, 255]).count();
    let total = px.len() / 3;
    // Mostly white paper, but lines and text on it.
    assert!(
        white > total / 2 && white < total * 99 / 100,
        "{white} of {total} white"
    );
    // The first series' colour (tab10 blue) is drawn.
    assert!(px.chunks(3).any(|p| p == [31, 119, 180]));
}

#[test]
fn log_axis_markers_and_equal_aspect_render() {
    let w: Vec<f64> = (0..300)
        .map(|k| 0.1 * 10f64.powf(k as f64 / 60.0))
        .collect();
    let fig = Figure::new("bode", "ω (rad/s)")
        .x_scale(Scale::Log10)
        .panel(
            Panel::new("|G| (dB)")
                .series(Series::line(
                    "lag",
                    w.iter().map(|&w| (w, -10.0 * (1.0 + w * w).log10())),
                ))
                .vline(Marker::new(1.0, "−3 dB: 1 rad/s"))
                .hline(Marker::new(-3.0103, "−3 dB")),
        );
    let svg = render_svg(&fig).unwrap();
    for text in ["ω (rad/s)", "−3 dB: 1 rad/s", "|G| (dB)", "lag"] {
        assert!(svg.contains(text), "the SVG lacks {text:?}");
    }
    // The log axis is labelled at whole decades.
    let lines: Vec<&str> = svg.lines().map(str::trim).collect();
    for decade in ["0.1", "1", "10", "100", "1000"] {
        assert!(lines.contains(&decade), "no tick label {decade}");
    }
    let fig = Figure::new("pzmap", "Re (rad/s)").panel({
        let mut p = Panel::new("Im (rad/s)")
            .series(Series::markers(
                "poles",
                Style::Crosses,
                [(-1.0, 2.0), (-1.0, -2.0)],
            ))
            .series(Series::markers("zeros", Style::Circles, [(-3.0, 0.0)]));
        p.equal_aspect = true;
        p
    });
    let svg = render_svg(&fig).unwrap();
    for text in ["Re (rad/s)", "Im (rad/s)", "poles", "zeros"] {
        assert!(svg.contains(text), "the SVG lacks {text:?}");
    }
}

#[test]
fn a_wrong_extension_or_an_empty_panel_is_an_error() {
    let e = render(&two_panels(), &temp("x.jpg")).unwrap_err();
    assert!(matches!(e, PlotError::Format { .. }), "{e}");
    assert!(e.to_string().contains(".svg or .png"));
    let empty = Figure::new("e", "t")
        .panel(Panel::new("nothing").series(Series::line("nan", [(0.0, f64::NAN)])));
    let e = render_svg(&empty).unwrap_err();
    assert!(e.to_string().contains("nothing"), "{e}");
}
