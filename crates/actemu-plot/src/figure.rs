//! What a picture holds: plain data, built with small chained calls.

/// How the shared x axis is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scale {
    /// Linear (time).
    #[default]
    Linear,
    /// Base-10 logarithmic (frequency); x values must be > 0 (others are
    /// left out).
    Log10,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Style {
    /// A polyline through the points, in order.
    #[default]
    Line,
    /// A × at each point (poles).
    Crosses,
    /// A ○ at each point (zeros).
    Circles,
}

/// One named set of points in a panel; its colour is picked by its place
/// among the figure's labels, so a label has the same colour in every panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// The legend text.
    pub label: String,
    /// The points (x, y); non-finite ones are left out.
    pub points: Vec<(f64, f64)>,
    /// Line or markers.
    pub style: Style,
    /// Draw in the colour of the series labelled so (the zeros of a model
    /// in its poles' colour); `None`: this series' own label.
    pub colour_of: Option<String>,
}

impl Series {
    /// A line through `points`.
    pub fn line(label: impl Into<String>, points: impl IntoIterator<Item = (f64, f64)>) -> Series {
        Series {
            label: label.into(),
            points: points.into_iter().collect(),
            style: Style::Line,
            colour_of: None,
        }
    }

    /// Markers of `style` at `points`.
    pub fn markers(
        label: impl Into<String>,
        style: Style,
        points: impl IntoIterator<Item = (f64, f64)>,
    ) -> Series {
        Series {
            label: label.into(),
            points: points.into_iter().collect(),
            style,
            colour_of: None,
        }
    }
}

/// Shaded x-intervals of one kind (e.g. the ticks a flag was set), drawn
/// behind the series, the full height of the panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Band {
    /// The legend text.
    pub label: String,
    /// Intervals [x0, x1].
    pub spans: Vec<(f64, f64)>,
}

/// An annotated line across a panel at one coordinate.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Marker {
    /// Where: an x for a vertical marker, a y for a horizontal one.
    pub at: f64,
    /// Text drawn beside the line.
    pub label: String,
    /// Draw in the colour of the series labelled so (a model's bandwidth
    /// in its curve's colour); `None`: grey.
    pub colour_of: Option<String>,
}

impl Marker {
    /// A grey marker at `at` labelled `label`.
    pub fn new(at: f64, label: impl Into<String>) -> Marker {
        Marker {
            at,
            label: label.into(),
            colour_of: None,
        }
    }
    /// The same marker in the colour of the series labelled `series`.
    pub fn coloured_as(mut self, series: impl Into<String>) -> Marker {
        self.colour_of = Some(series.into());
        self
    }
}

/// Where a panel's legend sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Corner {
    /// Top right (the default).
    #[default]
    UpperRight,
    /// Top left.
    UpperLeft,
    /// Bottom left.
    LowerLeft,
    /// Bottom right.
    LowerRight,
}

/// One panel: its own y axis, series, bands and markers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Panel {
    /// The y axis label.
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Shaded x-intervals, behind the series.
    pub bands: Vec<Band>,
    /// Vertical lines at x values.
    pub vlines: Vec<Marker>,
    /// Horizontal lines at y values.
    pub hlines: Vec<Marker>,
    /// Give x and y the same scale (a pole-zero map), widening one range.
    pub equal_aspect: bool,
    /// Where the legend sits.
    pub legend: Corner,
}

impl Panel {
    /// An empty panel with the y label `y_label`.
    pub fn new(y_label: impl Into<String>) -> Panel {
        Panel {
            y_label: y_label.into(),
            ..Default::default()
        }
    }
    /// Adds a series.
    pub fn series(mut self, s: Series) -> Panel {
        self.series.push(s);
        self
    }
    /// Adds a band.
    pub fn band(mut self, b: Band) -> Panel {
        self.bands.push(b);
        self
    }
    /// Adds a vertical marker.
    pub fn vline(mut self, m: Marker) -> Panel {
        self.vlines.push(m);
        self
    }
    /// Adds a horizontal marker.
    pub fn hline(mut self, m: Marker) -> Panel {
        self.hlines.push(m);
        self
    }
    /// Puts the legend in `corner`.
    pub fn legend(mut self, corner: Corner) -> Panel {
        self.legend = corner;
        self
    }
}

/// A picture: a title, panels stacked top to bottom over one x axis, and
/// notes under them.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The title over the panels.
    pub title: String,
    /// The x axis label (under the last panel).
    pub x_label: String,
    /// The x axis scale.
    pub x_scale: Scale,
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Lines of text under the panels.
    pub notes: Vec<String>,
    /// Width, pixels (SVG user units).
    pub width_px: u32,
    /// Height of one panel, pixels.
    pub panel_height_px: u32,
}

impl Figure {
    /// An empty figure, 1000 px wide, 320 px per panel.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>) -> Figure {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            x_scale: Scale::Linear,
            panels: Vec::new(),
            notes: Vec::new(),
            width_px: 1000,
            panel_height_px: 320,
        }
    }
    /// Sets the x scale.
    pub fn x_scale(mut self, s: Scale) -> Figure {
        self.x_scale = s;
        self
    }
    /// Adds a panel under the others.
    pub fn panel(mut self, p: Panel) -> Figure {
        self.panels.push(p);
        self
    }
    /// Adds a line of notes.
    pub fn note(mut self, n: impl Into<String>) -> Figure {
        self.notes.push(n.into());
        self
    }
    /// The whole picture's size, pixels: the panels, a title line and the
    /// notes.
    pub fn size_px(&self) -> (u32, u32) {
        let panels = self.panel_height_px * self.panels.len().max(1) as u32;
        (
            self.width_px,
            TITLE_PX + panels + NOTE_PX * self.notes.len() as u32 + 8,
        )
    }
}

/// Height of the title line, pixels.
pub(crate) const TITLE_PX: u32 = 34;
/// Height of one line of notes, pixels.
pub(crate) const NOTE_PX: u32 = 20;
