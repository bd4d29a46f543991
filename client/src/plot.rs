//! Plots of a session (`motion-cli plot`): what the vehicle asked of the pilot against what the
//! platform gave them, and how close the platform came to its limits — the first look at a
//! recording without Foxglove or Python.
//!
//! [`render`] draws one figure from a recording's [`Sample`]s, a grid of panels with time (the
//! samples' `time_s`, s) along every x axis:
//!
//! - specific force x, y, z (m/s²) and angular rate p, q, r (deg/s): the vehicle's and the
//!   simulated cue, two lines each, each at its own instant (a command's simulated cues are those
//!   of the previous command's time); parking commands answer no state, so the vehicle line
//!   breaks there;
//! - the platform position x, y, z (m) and attitude roll, pitch, yaw (deg), each between dashed
//!   ±limit lines ([`PlotLimits`], from the platform configuration);
//! - the leg lengths (m) between dashed stroke lines, when the commands carry them.
//!
//! The output's extension picks the format: `.svg` (vector, text kept as text) or `.png`. Text is
//! set in DejaVu Sans, embedded in the binary (`client/assets/fonts/`, license alongside), so a
//! plot renders the same on a machine without any system font.
//!
//! Every line is decimated by **min/max bucketing** to at most [`MAX_POINTS_PER_LINE`] points:
//! the samples are cut into consecutive buckets and each bucket contributes its lowest and its
//! highest point, in time order. Unlike striding this keeps every peak — a limit touched for one
//! sample still shows — and an hour at 200 Hz (720 000 samples) draws as quickly as a minute.

use std::path::Path;
use std::sync::OnceLock;

use motion_cueing::PlatformConfig;
use motion_proto::samples::Sample;
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter as _;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::register_font;

/// Most points drawn per line. Why: two points (min and max) per bucket for 2000 buckets, about
/// one bucket per pixel column of the widest panel a screen shows, so the decimation cannot be
/// seen, while an SVG of an hour-long session stays a few MB.
pub const MAX_POINTS_PER_LINE: usize = 4000;

/// The figure's size when none is asked for, px: room for the 4 × 4 panels on one screen.
pub const DEFAULT_SIZE_PX: (u32, u32) = (1600, 1200);

/// Smallest side of a figure, px: below it the 16 panels have no room for their axes.
pub const MIN_SIDE_PX: u32 = 400;

/// Largest side of a figure, px: a PNG holds width × height × 3 bytes in memory while drawing.
pub const MAX_SIDE_PX: u32 = 16_384;

/// The family every text of the figure is set in, registered with the embedded font.
const FONT_FAMILY: &str = "sans-serif";

/// DejaVu Sans 2.37 (Bitstream Vera license with public-domain DejaVu changes, see
/// `client/assets/fonts/LICENSE`).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// The vehicle's cue (matplotlib's tab:blue).
const VEHICLE: RGBColor = RGBColor(31, 119, 180);
/// The simulated cue (tab:orange).
const SIMULATED: RGBColor = RGBColor(255, 127, 14);
/// A platform DOF (tab:green).
const PLATFORM: RGBColor = RGBColor(44, 160, 44);
/// Limits and stroke (tab:red).
const LIMIT: RGBColor = RGBColor(214, 39, 40);
/// The legs, one colour each (tab10 without red, which the stroke lines use).
const LEGS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// What the platform may do, drawn as dashed lines.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotLimits {
    /// Largest excursion from neutral per DOF, symmetric: x, y, z in m, then roll, pitch, yaw in
    /// rad (as [`motion_cueing::config::LimitsConfig::si`]).
    pub position_si: [f64; 6],
    /// Shortest and longest leg, m, for a platform with legs.
    pub leg_stroke_m: Option<(f64, f64)>,
}

impl PlotLimits {
    /// The limits of a platform configuration.
    pub fn from_platform(platform: &PlatformConfig) -> Self {
        let leg_stroke_m = match platform {
            PlatformConfig::Hexapod(h) => Some((h.hexapod.leg_min_m, h.hexapod.leg_max_m)),
            PlatformConfig::Gimbal(_) | PlatformConfig::Centrifuge(_) => None,
        };
        Self {
            position_si: platform.limits().si().0,
            leg_stroke_m,
        }
    }
}

/// A figure that could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output's extension names no format this module draws.
    #[error(
        "{path}: the plot format comes from the extension, `.svg` or `.png`, {}",
        found(.extension)
    )]
    UnknownFormat {
        /// The output.
        path: String,
        /// Its extension, if it has one.
        extension: Option<String>,
    },
    /// The size asked for is out of range.
    #[error(
        "{path}: a plot of {width_px} × {height_px} px: each side must be {MIN_SIDE_PX} to {MAX_SIDE_PX} px"
    )]
    Size {
        /// The output.
        path: String,
        /// The width asked for, px.
        width_px: u32,
        /// The height asked for, px.
        height_px: u32,
    },
    /// There are no samples.
    #[error("{path}: nothing to plot: the recording has no commands")]
    NoSamples {
        /// The output.
        path: String,
    },
    /// The embedded font did not load (a broken build).
    #[error("the embedded font DejaVu Sans did not load")]
    Font,
    /// The output could not be written.
    #[error("{path}: {error}")]
    Write {
        /// The output.
        path: String,
        /// Why.
        error: std::io::Error,
    },
    /// Drawing failed (or, for a PNG, encoding and writing it).
    #[error("{path}: drawing the plot: {error}")]
    Draw {
        /// The output.
        path: String,
        /// What the backend said.
        error: String,
    },
}

fn found(extension: &Option<String>) -> String {
    extension
        .as_ref()
        .map_or_else(|| "and it has none".to_owned(), |e| format!("not `.{e}`"))
}

/// The output formats, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Svg,
    Png,
}

fn format_of(out: &Path) -> Result<Format, PlotError> {
    let extension = out.extension().map(|e| e.to_string_lossy().into_owned());
    match extension.as_deref().map(str::to_ascii_lowercase).as_deref() {
        Some("svg") => Ok(Format::Svg),
        Some("png") => Ok(Format::Png),
        _ => Err(PlotError::UnknownFormat {
            path: out.display().to_string(),
            extension,
        }),
    }
}

/// Registers the embedded font under [`FONT_FAMILY`], once per process.
fn register_embedded_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered = *REGISTERED
        .get_or_init(|| register_font(FONT_FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok());
    if registered {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// Draws the figure of `samples` (in time order) into `out`, `.svg` or `.png` by its extension,
/// `size_px` = (width, height) in px, with `title` above the panels.
pub fn render(
    samples: &[Sample],
    limits: &PlotLimits,
    title: &str,
    out: &Path,
    size_px: (u32, u32),
) -> Result<(), PlotError> {
    let shown = || out.display().to_string();
    let format = format_of(out)?;
    let (width_px, height_px) = size_px;
    let side = MIN_SIDE_PX..=MAX_SIDE_PX;
    if !side.contains(&width_px) || !side.contains(&height_px) {
        return Err(PlotError::Size {
            path: shown(),
            width_px,
            height_px,
        });
    }
    let figure = Figure::new(samples, limits, title)
        .ok_or_else(|| PlotError::NoSamples { path: shown() })?;
    register_embedded_font()?;
    let drawn = |error: String| PlotError::Draw {
        path: shown(),
        error,
    };
    match format {
        Format::Svg => {
            let mut svg = String::new();
            figure
                .draw(SVGBackend::with_string(&mut svg, size_px).into_drawing_area())
                .map_err(|e| drawn(e.to_string()))?;
            std::fs::write(out, svg).map_err(|error| PlotError::Write {
                path: shown(),
                error,
            })
        }
        Format::Png => {
            // The backend only writes the file once drawn: find out first that it can be created.
            std::fs::File::create(out).map_err(|error| PlotError::Write {
                path: shown(),
                error,
            })?;
            figure
                .draw(BitMapBackend::new(out, size_px).into_drawing_area())
                .map_err(|e| {
                    // Leave no empty or partial file behind.
                    let _ = std::fs::remove_file(out);
                    drawn(e.to_string())
                })
        }
    }
}

/// A line of a panel: connected runs of (time s, value) points.
struct Line {
    /// Its legend entry; `None` for the second of a pair of limit lines.
    label: Option<String>,
    color: RGBColor,
    dashed: bool,
    segments: Vec<Vec<(f64, f64)>>,
}

/// One panel: a title, the unit of its y axis and its lines.
struct Panel {
    title: String,
    y_unit: &'static str,
    lines: Vec<Line>,
}

/// Everything to draw, decimated.
struct Figure<'a> {
    title: &'a str,
    /// First and last sample time, s.
    time_s: (f64, f64),
    /// Row-major, 3 rows × 4 columns: force, rate, position, attitude.
    grid: Vec<Panel>,
    legs: Option<Panel>,
}

/// The samples as lines of (time s, value) points, `value` `None` (or not finite) breaking the
/// line, decimated by min/max bucketing (see the module docs).
fn decimate(samples: &[Sample], value: impl Fn(&Sample) -> Option<f64>) -> Vec<Vec<(f64, f64)>> {
    decimate_at(samples, |s| s.time_s, value)
}

/// [`decimate`] with each point at `time(sample)`: the simulated cues' own instant.
fn decimate_at(
    samples: &[Sample],
    time: impl Fn(&Sample) -> f64,
    value: impl Fn(&Sample) -> Option<f64>,
) -> Vec<Vec<(f64, f64)>> {
    /// A bucket's extremes: (position in the bucket, time s, value).
    struct Extremes {
        min: (usize, f64, f64),
        max: (usize, f64, f64),
    }
    fn flush(bucket: &mut Option<Extremes>, segment: &mut Vec<(f64, f64)>) {
        if let Some(Extremes { min, max }) = bucket.take() {
            let (first, second) = if min.0 <= max.0 {
                (min, max)
            } else {
                (max, min)
            };
            segment.push((first.1, first.2));
            if second.0 != first.0 {
                segment.push((second.1, second.2));
            }
        }
    }

    let bucket_len = samples.len().div_ceil(MAX_POINTS_PER_LINE / 2).max(1);
    let mut segments = Vec::new();
    let mut segment = Vec::new();
    let mut bucket: Option<Extremes> = None;
    for chunk in samples.chunks(bucket_len) {
        for (i, sample) in chunk.iter().enumerate() {
            let t = time(sample);
            let point = value(sample)
                .filter(|v| v.is_finite() && t.is_finite())
                .map(|v| (i, t, v));
            match (point, bucket.as_mut()) {
                (Some(p), Some(b)) => {
                    if p.2 < b.min.2 {
                        b.min = p;
                    }
                    if p.2 > b.max.2 {
                        b.max = p;
                    }
                }
                (Some(p), None) => bucket = Some(Extremes { min: p, max: p }),
                (None, _) => {
                    flush(&mut bucket, &mut segment);
                    if !segment.is_empty() {
                        segments.push(std::mem::take(&mut segment));
                    }
                }
            }
        }
        flush(&mut bucket, &mut segment);
    }
    if !segment.is_empty() {
        segments.push(segment);
    }
    segments
}

fn line(label: &str, color: RGBColor, segments: Vec<Vec<(f64, f64)>>) -> Line {
    Line {
        label: Some(label.to_owned()),
        color,
        dashed: false,
        segments,
    }
}

/// Dashed lines at `low` and `high` across the whole time span, one legend entry.
fn bounds(label: &str, (low, high): (f64, f64), (t0, t1): (f64, f64)) -> [Line; 2] {
    let level = |label: Option<String>, value: f64| Line {
        label,
        color: LIMIT,
        dashed: true,
        segments: vec![vec![(t0, value), (t1, value)]],
    };
    [level(Some(label.to_owned()), high), level(None, low)]
}

impl<'a> Figure<'a> {
    /// The figure's panels; `None` without samples.
    fn new(samples: &[Sample], limits: &PlotLimits, title: &'a str) -> Option<Self> {
        let times = samples.iter().map(|s| s.time_s).filter(|t| t.is_finite());
        let t0 = times.clone().reduce(f64::min)?;
        let t1 = times.reduce(f64::max)?;
        let time_s = (t0, if t1 > t0 { t1 } else { t0 + 1.0 });

        const FORCE: [&str; 3] = ["specific force x", "specific force y", "specific force z"];
        const RATE: [&str; 3] = ["roll rate p", "pitch rate q", "yaw rate r"];
        const POSITION: [&str; 3] = ["surge x", "sway y", "heave z"];
        const ATTITUDE: [&str; 3] = ["roll", "pitch", "yaw"];
        let mut grid = Vec::with_capacity(12);
        for axis in 0..3 {
            grid.push(Panel {
                title: FORCE[axis].to_owned(),
                y_unit: "m/s²",
                lines: vec![
                    line(
                        "vehicle",
                        VEHICLE,
                        decimate(samples, |s| s.vehicle.map(|v| v.specific_force_mps2[axis])),
                    ),
                    line(
                        "simulated",
                        SIMULATED,
                        decimate_at(
                            samples,
                            |s| s.simulated_time_s,
                            |s| Some(s.simulated.specific_force_mps2[axis]),
                        ),
                    ),
                ],
            });
            grid.push(Panel {
                title: RATE[axis].to_owned(),
                y_unit: "deg/s",
                lines: vec![
                    line(
                        "vehicle",
                        VEHICLE,
                        decimate(samples, |s| {
                            s.vehicle
                                .map(|v| v.angular_velocity_radps[axis].to_degrees())
                        }),
                    ),
                    line(
                        "simulated",
                        SIMULATED,
                        decimate_at(
                            samples,
                            |s| s.simulated_time_s,
                            |s| Some(s.simulated.angular_velocity_radps[axis].to_degrees()),
                        ),
                    ),
                ],
            });
            let limit_m = limits.position_si[axis];
            let [high, low] = bounds("±limit", (-limit_m, limit_m), time_s);
            grid.push(Panel {
                title: POSITION[axis].to_owned(),
                y_unit: "m",
                lines: vec![
                    line(
                        "platform",
                        PLATFORM,
                        decimate(samples, |s| Some(s.pose.position_m[axis])),
                    ),
                    high,
                    low,
                ],
            });
            let limit_deg = limits.position_si[3 + axis].to_degrees();
            let [high, low] = bounds("±limit", (-limit_deg, limit_deg), time_s);
            grid.push(Panel {
                title: ATTITUDE[axis].to_owned(),
                y_unit: "deg",
                lines: vec![
                    line(
                        "platform",
                        PLATFORM,
                        decimate(samples, |s| Some(s.pose.attitude_rad[axis].to_degrees())),
                    ),
                    high,
                    low,
                ],
            });
        }

        let leg_count = samples.iter().map(|s| s.legs_m.len()).max().unwrap_or(0);
        let legs = (leg_count > 0).then(|| {
            let mut lines: Vec<Line> = (0..leg_count)
                .map(|leg| {
                    line(
                        &format!("leg {}", leg + 1),
                        LEGS[leg % LEGS.len()],
                        decimate(samples, |s| s.legs_m.get(leg).copied()),
                    )
                })
                .collect();
            if let Some(stroke_m) = limits.leg_stroke_m {
                lines.extend(bounds("stroke", stroke_m, time_s));
            }
            Panel {
                title: "leg lengths".to_owned(),
                y_unit: "m",
                lines,
            }
        });
        Some(Self {
            title,
            time_s,
            grid,
            legs,
        })
    }

    /// Draws the figure on `root` and presents it (writes the file, for a file backend).
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (width_px, height_px) = root.dim_in_pixel();
        // Text grows with the figure, from the default size's.
        let scale = (f64::from(width_px) / f64::from(DEFAULT_SIZE_PX.0))
            .min(f64::from(height_px) / f64::from(DEFAULT_SIZE_PX.1))
            .clamp(0.75, 4.0);
        root.fill(&WHITE)?;
        let body = root.titled(self.title, (FONT_FAMILY, 24.0 * scale))?;
        let grid_area = match &self.legs {
            Some(legs) => {
                let rows_px = body.dim_in_pixel().1;
                let (grid_area, legs_area) = body.split_vertically(rows_px * 3 / 4);
                self.draw_panel(&legs_area, legs, scale)?;
                grid_area
            }
            None => body,
        };
        for (area, panel) in grid_area.split_evenly((3, 4)).iter().zip(&self.grid) {
            self.draw_panel(area, panel, scale)?;
        }
        root.present()
    }

    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        panel: &Panel,
        scale: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (low, high) = value_range(panel);
        let (t0, t1) = self.time_s;
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT_FAMILY, 15.0 * scale))
            .margin(4.0 * scale)
            .x_label_area_size(32.0 * scale)
            .y_label_area_size(52.0 * scale)
            .build_cartesian_2d(t0..t1, low..high)?;
        // A tick at zero computed as -1e-17 would read "-0.0".
        let zero_below = 1e-9 * (high - low);
        let tick = |v: &f64| RangedCoordf64::format(&if v.abs() < zero_below { 0.0 } else { *v });
        chart
            .configure_mesh()
            .x_desc("time, s")
            .y_desc(panel.y_unit)
            .x_labels(6)
            .y_labels(5)
            .y_label_formatter(&tick)
            .label_style((FONT_FAMILY, 11.0 * scale))
            .axis_desc_style((FONT_FAMILY, 12.0 * scale))
            .draw()?;
        let mut labelled = false;
        for line in &panel.lines {
            let style = line.color.stroke_width(1);
            for (i, segment) in line.segments.iter().enumerate() {
                let points = segment.iter().copied();
                let series = if line.dashed {
                    chart.draw_series(DashedLineSeries::new(
                        points,
                        6.0 * scale,
                        4.0 * scale,
                        style,
                    ))?
                } else {
                    chart.draw_series(LineSeries::new(points, style))?
                };
                if let (0, Some(label)) = (i, &line.label) {
                    let legend_px = (18.0 * scale) as i32;
                    series.label(label).legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + legend_px, y)], style)
                    });
                    labelled = true;
                }
            }
        }
        if labelled {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.4))
                .label_font((FONT_FAMILY, 11.0 * scale))
                .draw()?;
        }
        Ok(())
    }
}

/// The y range of a panel: its points with a 5 % margin, widened when they are all equal.
fn value_range(panel: &Panel) -> (f64, f64) {
    let values = panel
        .lines
        .iter()
        .flat_map(|l| &l.segments)
        .flatten()
        .map(|&(_, v)| v);
    let (low, high) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if low > high {
        return (-1.0, 1.0);
    }
    let margin = if high - low > 1e-9 {
        0.05 * (high - low)
    } else {
        0.05 * high.abs().max(1.0)
    };
    (low - margin, high + margin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion_proto::samples::{Cues, Pose};

    fn sample(time_s: f64, vehicle_fx: Option<f64>) -> Sample {
        let cues = |fx: f64| Cues {
            specific_force_mps2: [fx, 0.0, -9.81],
            angular_velocity_radps: [0.0; 3],
        };
        Sample {
            time_s,
            seq: 0,
            phase: "ACTIVE".to_owned(),
            rejected: false,
            vehicle: vehicle_fx.map(cues),
            simulated: cues(0.0),
            simulated_time_s: time_s,
            pose: Pose {
                position_m: [0.0; 3],
                attitude_rad: [0.0; 3],
            },
            servo_pose: None,
            legs_m: Vec::new(),
            joint_positions: Vec::new(),
        }
    }

    fn fx(s: &Sample) -> Option<f64> {
        s.vehicle.map(|v| v.specific_force_mps2[0])
    }

    #[test]
    fn short_series_are_drawn_whole() {
        let samples: Vec<Sample> = (0..10)
            .map(|i| sample(f64::from(i), Some(f64::from(i))))
            .collect();
        let segments = decimate(&samples, fx);
        let expected: Vec<(f64, f64)> = (0..10).map(|i| (f64::from(i), f64::from(i))).collect();
        assert_eq!(segments, [expected]);
    }

    #[test]
    fn bucketing_keeps_each_peak_and_the_point_budget() {
        // Over eight minutes at 200 Hz, with one-sample spikes.
        let n = 100_000;
        let samples: Vec<Sample> = (0..n)
            .map(|i| {
                let v = match i {
                    12_345 => 5.0,
                    65_432 => -7.0,
                    _ => (i as f64 * 1e-3).sin(),
                };
                sample(i as f64 * 0.005, Some(v))
            })
            .collect();
        let segments = decimate(&samples, fx);
        assert_eq!(segments.len(), 1);
        let points = &segments[0];
        assert!(points.len() <= MAX_POINTS_PER_LINE, "{}", points.len());
        assert!(points.len() > MAX_POINTS_PER_LINE / 2, "{}", points.len());
        assert!(points.contains(&(12_345.0 * 0.005, 5.0)));
        assert!(points.contains(&(65_432.0 * 0.005, -7.0)));
        assert!(points.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
    }

    #[test]
    fn missing_and_non_finite_values_break_the_line() {
        let values = [
            Some(1.0),
            Some(2.0),
            None,
            Some(3.0),
            Some(f64::NAN),
            Some(4.0),
            Some(5.0),
        ];
        let samples: Vec<Sample> = values
            .iter()
            .enumerate()
            .map(|(i, v)| sample(i as f64, *v))
            .collect();
        let segments = decimate(&samples, fx);
        assert_eq!(
            segments,
            [
                vec![(0.0, 1.0), (1.0, 2.0)],
                vec![(3.0, 3.0)],
                vec![(5.0, 4.0), (6.0, 5.0)]
            ]
        );
    }

    #[test]
    fn the_format_comes_from_the_extension() {
        assert_eq!(format_of(Path::new("a/cues.svg")).ok(), Some(Format::Svg));
        assert_eq!(format_of(Path::new("CUES.PNG")).ok(), Some(Format::Png));
        let e = format_of(Path::new("cues")).expect_err("no extension");
        assert_eq!(
            e.to_string(),
            "cues: the plot format comes from the extension, `.svg` or `.png`, and it has none"
        );
    }
}
