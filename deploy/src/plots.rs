//! PNG plots of the paper's figure types (plotters, bitmap backend, embedded DejaVu font so
//! no system font is needed).

use crate::{analysis::ReachReport, sim::SimRun};
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

/// A named line.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: RGBColor,
    /// Dashed (references).
    pub dashed: bool,
}

/// One panel.
pub struct Panel {
    /// Title.
    pub title: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Colour `i` of the palette.
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    let step = points.len().div_ceil(max).max(1);
    points.iter().step_by(step).copied().collect()
}

/// Draws panels stacked vertically into one PNG, x axis `x_label`.
pub fn draw(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<()> {
    register_font();
    let height = 260 * panels.len() as u32 + 60;
    let root = BitMapBackend::new(path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(|e| anyhow!("{e}"))?;
    for (area, panel) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
        let pts: Vec<&(f64, f64)> = panel.series.iter().flat_map(|s| s.points.iter()).collect();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for &&(x, y) in &pts {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if !x0.is_finite() {
            continue;
        }
        let pad = ((y1 - y0) * 0.08).max(1e-6);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
            .map_err(|e| anyhow!("{e}"))?;
        chart.configure_mesh().x_desc(x_label).y_desc(&panel.y_label).label_style(("sans-serif", 13)).draw().map_err(|e| anyhow!("{e}"))?;
        for s in &panel.series {
            let c = s.color;
            let data = thin(&s.points, 2000);
            let style = ShapeStyle::from(&c).stroke_width(if s.dashed { 1 } else { 2 });
            let drawn = if s.dashed {
                chart.draw_series(DashedLineSeries::new(data, 6, 4, style))
            } else {
                chart.draw_series(LineSeries::new(data, style))
            }
            .map_err(|e| anyhow!("{e}"))?;
            drawn.label(&s.label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present().map_err(|e| anyhow!("failed to write {}: {e}", path.display()))?;
    Ok(())
}

const CHANNEL_TITLES: [(&str, &str, f64); 4] = [
    ("height z", "z [m]", 1.0),
    ("roll φ", "φ [deg]", 57.29577951308232),
    ("pitch θ", "θ [deg]", 57.29577951308232),
    ("yaw ψ", "ψ [deg]", 57.29577951308232),
];

/// Tracking panels (reference dashed) for one or more runs.
pub fn tracking_panels(runs: &[(&str, &SimRun)]) -> Vec<Panel> {
    (0..4)
        .map(|c| {
            let (title, unit, k) = CHANNEL_TITLES[c];
            let mut series: Vec<Series> = runs
                .iter()
                .enumerate()
                .map(|(i, (name, r))| Series {
                    label: name.to_string(),
                    points: r.samples.iter().map(|s| (s.t_s, s.actual[c] * k)).collect(),
                    color: color(i),
                    dashed: false,
                })
                .collect();
            series.push(Series {
                label: "reference".into(),
                points: runs[0].1.samples.iter().map(|s| (s.t_s, s.reference[c] * k)).collect(),
                color: BLACK,
                dashed: true,
            });
            Panel { title: title.into(), y_label: unit.into(), series }
        })
        .collect()
}

/// Tracking-error panels for one or more runs.
pub fn error_panels(runs: &[(&str, &SimRun)]) -> Vec<Panel> {
    (0..4)
        .map(|c| {
            let (title, unit, k) = CHANNEL_TITLES[c];
            let series = runs
                .iter()
                .enumerate()
                .map(|(i, (name, r))| Series {
                    label: name.to_string(),
                    points: r.samples.iter().map(|s| (s.t_s, (s.actual[c] - s.reference[c]) * k)).collect(),
                    color: color(i),
                    dashed: false,
                })
                .collect();
            Panel { title: format!("{title} error"), y_label: unit.into(), series }
        })
        .collect()
}

/// Virtual-input panels [T_z, τ_x, τ_y, τ_z].
pub fn virtual_input_panels(run: &SimRun) -> Vec<Panel> {
    let names = [("thrust Tz", "Tz [N]"), ("roll moment τx", "τx [N m]"), ("pitch moment τy", "τy [N m]"), ("yaw moment τz", "τz [N m]")];
    (0..4)
        .map(|c| Panel {
            title: names[c].0.into(),
            y_label: names[c].1.into(),
            series: vec![Series {
                label: names[c].0.into(),
                points: run.samples.iter().map(|s| (s.t_s, s.tau[c])).collect(),
                color: color(c),
                dashed: false,
            }],
        })
        .collect()
}

/// Motor-input panel.
pub fn motor_panel(run: &SimRun) -> Panel {
    let series = run
        .ids
        .iter()
        .enumerate()
        .map(|(i, id)| Series {
            label: format!("u{id}"),
            points: run.samples.iter().enumerate().map(|(k, s)| (s.t_s, run.u_at(k)[i])).collect(),
            color: color(i),
            dashed: false,
        })
        .collect();
    Panel { title: "motor inputs".into(), y_label: "u [PWM]".into(), series }
}

/// Sum of thrusts against the required lift.
pub fn thrust_panel(run: &SimRun, gravity: f64) -> Panel {
    Panel {
        title: "sum of thrusts vs required lift".into(),
        y_label: "force [N]".into(),
        series: vec![
            Series {
                label: "Σ Kf u_i".into(),
                points: run.samples.iter().map(|s| (s.t_s, s.thrust_sum_n)).collect(),
                color: color(0),
                dashed: false,
            },
            Series {
                label: "commanded Tz".into(),
                points: run.samples.iter().map(|s| (s.t_s, s.tau[0])).collect(),
                color: color(1),
                dashed: true,
            },
            Series {
                label: "weight m_A g".into(),
                points: vec![(0.0, run.mass_kg * gravity), (run.samples.last().map_or(1.0, |s| s.t_s), run.mass_kg * gravity)],
                color: BLACK,
                dashed: true,
            },
        ],
    }
}

/// Fig. 5: reaching-law trajectories and the bound.
pub fn reaching_panel(r: &ReachReport) -> Panel {
    let mut series: Vec<Series> = r
        .runs
        .iter()
        .enumerate()
        .map(|(i, run)| Series {
            label: format!("x0 = {}", run.x0),
            points: run.trace.iter().filter(|p| p.0 <= 2.0).copied().collect(),
            color: color(i),
            dashed: false,
        })
        .collect();
    series.push(Series {
        label: format!("T_max = {:.3} s", r.tmax_s),
        points: vec![(r.tmax_s, -15.0), (r.tmax_s, 20.0)],
        color: BLACK,
        dashed: true,
    });
    Panel { title: "reaching law (21), d(t) = sin(10t)".into(), y_label: "x".into(), series }
}

/// The plots `mrfa sim --out` writes.
pub fn sim_plots(run: &SimRun, dir: &Path, gravity: f64) -> Result<Vec<String>> {
    let name = format!("{} on {} ({:?})", run.summary.scenario, run.summary.array, run.summary.controller);
    let files = [
        ("tracking.png", format!("tracking: {name}"), tracking_panels(&[(&format!("{:?}", run.summary.controller), run)])),
        ("virtual_inputs.png", format!("virtual inputs: {name}"), virtual_input_panels(run)),
        ("motor_inputs.png", format!("motor inputs and thrust: {name}"), vec![motor_panel(run), thrust_panel(run, gravity)]),
    ];
    let mut written = Vec::new();
    for (file, title, panels) in files {
        draw(&dir.join(file), &title, "t [s]", &panels)?;
        written.push(file.to_string());
    }
    Ok(written)
}
