//! The egui side panel: sliders and pickers over a [`SceneControls`]
//! snapshot, buttons that queue [`Command`]s, and the stats (frame rate, CPU
//! and per-pass GPU time, counters, adapter) with a frame-time plot drawn by
//! egui_plot, and under `--budget-ms` the frame budget with the frontier plotted.

use std::collections::VecDeque;

use egui::{Color32, ComboBox, Slider, Ui};
use egui_plot::{HLine, Line, Plot, PlotPoints, Points, VLine};
use engine::budget::{BudgetStatus, FrameTimeSource, Frontier};
use engine::core::components::{NoiseKind, ShadowFilter};
use engine::render::data::FrameStats;
use engine::render::timing::GpuTimings;

use crate::controls::{Command, SceneControls};

/// Frame times kept for the plot: the last few seconds.
pub const HISTORY: usize = 300;

/// What the stats section shows.
#[derive(Debug, Default)]
pub struct PanelStats {
    /// Frames presented per second, over the last second.
    pub fps: f64,
    /// CPU time of the last frame (update, render, present), milliseconds.
    pub cpu_ms: f64,
    /// Per-pass GPU times, a few frames late.
    pub gpu: GpuTimings,
    /// Counters of the last drawn frame.
    pub frame: FrameStats,
    /// Adapter and backend.
    pub adapter: String,
    /// Presentation mode and surface size.
    pub surface: String,
    /// Frame-to-frame times, milliseconds, oldest first.
    pub history: VecDeque<f32>,
    /// The frame budget's controller, when `--budget-ms` is given.
    pub budget: Option<BudgetStatus>,
    /// The frontier it moves along.
    pub frontier: Option<Frontier>,
}

impl PanelStats {
    /// Adds a frame-to-frame time to the plot's history.
    pub fn push_frame_time(&mut self, ms: f32) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(ms);
    }
}

/// Draws the panel; edits `controls` in place and pushes button commands.
pub fn show(root: &mut Ui, controls: &mut SceneControls, stats: &PanelStats, commands: &mut Vec<Command>) {
    egui::Panel::left("controls").default_size(300.0).show(root, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            stats_section(ui, stats);
            ui.separator();
            if let (Some(status), Some(frontier)) = (&stats.budget, &stats.frontier) {
                budget_section(ui, status, frontier, commands);
                ui.separator();
            }
            time_section(ui, controls, commands);
            egui::CollapsingHeader::new("Ripple").default_open(true).show(ui, |ui| ripple_section(ui, controls));
            egui::CollapsingHeader::new("Lights").default_open(false).show(ui, |ui| lights_section(ui, controls));
            egui::CollapsingHeader::new("Shadows").default_open(false).show(ui, |ui| shadow_section(ui, controls));
            egui::CollapsingHeader::new("Spheres").default_open(false).show(ui, |ui| spheres_section(ui, controls, commands));
            ui.separator();
            ui.label("LMB orbit · RMB pan · wheel zoom · R reset\nSpace pause · . step · N/Del spawn/remove\nF12 screenshot · F fullscreen · H panel · Esc quit");
        });
    });
}

fn stats_section(ui: &mut Ui, stats: &PanelStats) {
    ui.heading("Stats");
    ui.label(format!("{:.0} fps · CPU {:.2} ms/frame", stats.fps, stats.cpu_ms));
    if stats.gpu.supported {
        if stats.gpu.passes.is_empty() {
            ui.label("GPU: waiting for the first timed frame");
        } else {
            ui.label(format!(
                "GPU {:.3} ms (frame {})",
                stats.gpu.total_ms(),
                stats.gpu.frame
            ));
            for label in ["shadow", "lit", "upscale", "overlay", "compute"] {
                let n = stats.gpu.passes.iter().filter(|p| p.label == label).count();
                if n > 0 {
                    ui.label(format!(
                        "  {label}{}: {:.3} ms",
                        if n > 1 { format!(" ×{n}") } else { String::new() },
                        stats.gpu.ms_of(label)
                    ));
                }
            }
        }
    } else {
        ui.label("GPU time: this adapter has no timestamp queries");
    }
    let f = &stats.frame;
    ui.label(format!(
        "{} draws · {} triangles · {} passes · {} culled · {} hidden",
        f.draws, f.triangles, f.passes, f.culled, f.occluded
    ));
    ui.label(format!(
        "{} B uploaded · {} pipelines · {} resources created",
        f.bytes_uploaded, f.pipelines_created, f.resources_created
    ));
    ui.label(&stats.adapter);
    ui.label(&stats.surface);
    frame_time_plot(ui, &stats.history);
}

/// Frame-to-frame times as an egui_plot line, milliseconds against frames
/// ago, with the 60 fps budget drawn for scale. Fixed in place: no zoom or
/// drag, so the panel's scroll and the camera keep the mouse.
fn frame_time_plot(ui: &mut Ui, history: &VecDeque<f32>) {
    let max = history.iter().copied().fold(0.0f32, f32::max);
    ui.label(format!("frame time, last {} frames (max {max:.1} ms)", history.len()));
    let newest = history.len() as f64 - 1.0;
    let points: PlotPoints = history
        .iter()
        .enumerate()
        .map(|(i, &ms)| [i as f64 - newest, f64::from(ms)])
        .collect();
    Plot::new("frame time")
        .height(90.0)
        .include_y(0.0)
        .include_y(1000.0 / 60.0)
        .include_x(-(HISTORY as f64 - 1.0))
        .include_x(0.0)
        .allow_zoom(false)
        .allow_drag(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .x_axis_label("frames ago")
        .y_axis_label("ms")
        .show(ui, |plot| {
            plot.hline(HLine::new("60 fps", 1000.0 / 60.0).color(Color32::DARK_GRAY));
            plot.line(Line::new("frame time", points).color(Color32::LIGHT_GREEN));
        });
}

/// The frame budget: the budget (editable), the measured frame time, the
/// configuration in use, and the frontier as calibrated time against FLIP
/// with the current point marked and the budget less the overlay as a
/// vertical line.
fn budget_section(ui: &mut Ui, status: &BudgetStatus, frontier: &Frontier, commands: &mut Vec<Command>) {
    ui.heading("Frame budget");
    let mut budget = status.budget_ms;
    ui.horizontal(|ui| {
        ui.label("budget");
        let drag = egui::DragValue::new(&mut budget)
            .range(0.1..=1000.0)
            .speed(0.1)
            .suffix(" ms");
        if ui.add(drag).changed() {
            commands.push(Command::SetBudget(budget));
        }
    });
    let measured = status.frame_ms.map_or("—".to_owned(), |ms| format!("{ms:.2} ms"));
    ui.label(format!(
        "frame {measured} ({}) · {} switches",
        match status.source {
            FrameTimeSource::GpuTimestamps => "GPU",
            FrameTimeSource::CpuWall => "CPU wall",
            FrameTimeSource::None => "not yet measured",
        },
        status.switches
    ));
    ui.label(format!("#{} {}", status.index, status.label));
    if status.fixed_ms > 0.0 {
        ui.label(format!("overlay {:.2} ms off the budget", status.fixed_ms));
    }
    if status.unreachable {
        ui.colored_label(Color32::LIGHT_RED, "over budget even at the cheapest configuration");
    }
    let points: Vec<[f64; 2]> = frontier.points.iter().map(|p| [p.ms, p.flip]).collect();
    let current = frontier.points.get(status.index).map(|p| [p.ms, p.flip]);
    Plot::new("frontier")
        .height(140.0)
        .include_x(status.budget_ms - status.fixed_ms)
        .allow_zoom(false)
        .allow_drag(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .x_axis_label(format!("calibrated ms ({})", frontier.time_source))
        .y_axis_label("FLIP")
        .show(ui, |plot| {
            plot.line(Line::new("frontier", PlotPoints::from(points.clone())).color(Color32::GRAY));
            plot.points(
                Points::new("configurations", PlotPoints::from(points))
                    .radius(2.5)
                    .color(Color32::LIGHT_BLUE),
            );
            if let Some(p) = current {
                plot.points(
                    Points::new("in use", PlotPoints::from(vec![p]))
                        .radius(6.0)
                        .color(Color32::RED),
                );
            }
            // The knobs' share of the budget, comparable with the calibrated times.
            plot.vline(
                VLine::new("budget less the overlay", status.budget_ms - status.fixed_ms).color(Color32::DARK_GRAY),
            );
        });
}

fn time_section(ui: &mut Ui, c: &mut SceneControls, commands: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        ui.checkbox(&mut c.paused, "paused");
        if ui.button("step").clicked() {
            commands.push(Command::StepFrame);
        }
        if ui.button("screenshot").clicked() {
            commands.push(Command::Screenshot);
        }
    });
    ui.add(Slider::new(&mut c.time_scale, 0.0..=10.0).text("time scale"));
    ComboBox::from_label("MSAA")
        .selected_text(format!("{}×", c.msaa))
        .show_ui(ui, |ui| {
            for n in [1, 2, 4, 8] {
                ui.selectable_value(&mut c.msaa, n, format!("{n}×"));
            }
        });
}

fn ripple_section(ui: &mut Ui, c: &mut SceneControls) {
    let r = &mut c.ripple;
    ui.add(Slider::new(&mut r.amplitude, 0.0..=0.5).text("amplitude"));
    ui.add(Slider::new(&mut r.frequency, 0.0..=40.0).text("frequency"));
    ui.add(Slider::new(&mut r.speed, -10.0..=10.0).text("speed"));
    ui.add(Slider::new(&mut r.noise_scale, 0.1..=10.0).text("noise scale"));
    ComboBox::from_label("noise")
        .selected_text(match r.noise {
            NoiseKind::Value => "value noise (PCG)",
            NoiseKind::SeedHash => "seed's sin hash",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut r.noise, NoiseKind::Value, "value noise (PCG)");
            ui.selectable_value(&mut r.noise, NoiseKind::SeedHash, "seed's sin hash");
        });
}

fn lights_section(ui: &mut Ui, c: &mut SceneControls) {
    for (i, l) in c.lights.iter_mut().enumerate() {
        ui.push_id(i, |ui| {
            ui.label(format!("light {}", i + 1));
            ui.horizontal(|ui| {
                let mut rgb = l.light.color.to_array();
                if ui.color_edit_button_rgb(&mut rgb).changed() {
                    l.light.color = rgb.into();
                }
                ui.checkbox(&mut l.cycling, "cycle");
                ui.checkbox(&mut l.light.casts_shadow, "shadow");
            });
            ui.add(Slider::new(&mut l.light.intensity, 0.0..=20.0).text("intensity"));
            if let Some(o) = l.orbit.as_mut() {
                ui.add(Slider::new(&mut o.radius, 0.0..=15.0).text("orbit radius"));
                ui.add(Slider::new(&mut o.height, -5.0..=15.0).text("height"));
                ui.add(Slider::new(&mut o.angular_speed, -5.0..=5.0).text("speed"));
            }
        });
        ui.separator();
    }
}

fn shadow_section(ui: &mut Ui, c: &mut SceneControls) {
    let s = &mut c.shadow;
    ui.add(Slider::new(&mut s.factor, 0.0..=1.0).text("factor"));
    ui.add(Slider::new(&mut s.constant_bias, 0..=32).text("constant bias"));
    ui.add(Slider::new(&mut s.slope_bias, 0.0..=8.0).text("slope bias"));
    ComboBox::from_label("map size")
        .selected_text(format!("{0}×{0}", s.map_size))
        .show_ui(ui, |ui| {
            for n in [256, 512, 1024, 2048, 4096] {
                ui.selectable_value(&mut s.map_size, n, format!("{n}×{n}"));
            }
        });
    ComboBox::from_label("filter")
        .selected_text(s.filter.label())
        .show_ui(ui, |ui| {
            for f in ShadowFilter::ALL {
                ui.selectable_value(&mut s.filter, f, f.label());
            }
        });
}

fn spheres_section(ui: &mut Ui, c: &mut SceneControls, commands: &mut Vec<Command>) {
    ui.horizontal(|ui| {
        if ui.button("spawn sphere").clicked() {
            commands.push(Command::SpawnSphere);
        }
        if ui.button("remove sphere").clicked() {
            commands.push(Command::RemoveSphere);
        }
    });
    ui.label(format!("{} spheres", c.spheres.len()));
    for (i, s) in c.spheres.iter_mut().enumerate().take(8) {
        ui.push_id(i, |ui| {
            ui.label(format!("sphere {}", i + 1));
            ui.add(Slider::new(&mut s.sphere.radius, 0.05..=5.0).text("radius"));
            ui.add(Slider::new(&mut s.sphere.lat_bands, 3..=256).text("latitude bands"));
            ui.add(Slider::new(&mut s.sphere.lon_bands, 3..=256).text("longitude bands"));
            ui.add(Slider::new(&mut s.material.roughness, 0.0..=1.0).text("roughness"));
            ui.add(Slider::new(&mut s.material.metallic, 0.0..=1.0).text("metallic"));
            ui.checkbox(&mut s.material.ripple, "ripple");
        });
    }
    if c.spheres.len() > 8 {
        ui.label(format!("(the first 8 of {} shown)", c.spheres.len()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine::App;
    use engine::core::CorePlugin;
    use engine::core::scene::spawn_default_scene;
    use engine::render::RenderSettings;

    /// The panel runs in a headless egui context (no window, no GPU): it lays
    /// out every section, and a frame without input edits nothing.
    #[test]
    fn the_panel_lays_out_and_edits_nothing_without_input() {
        let mut app = App::new();
        app.add_plugin(CorePlugin);
        app.world.init_resource::<RenderSettings>();
        spawn_default_scene(&mut app.world);
        app.update();
        let before = SceneControls::read(&mut app.world);
        let mut controls = before.clone();
        let ctx = egui::Context::default();
        crate::fonts::install(&ctx);
        let mut commands = Vec::new();
        let stats = PanelStats::default();
        for _ in 0..2 {
            let mut output = ctx.run_ui(egui::RawInput::default(), |ui| {
                show(ui, &mut controls, &stats, &mut commands)
            });
            output.textures_delta.clear();
            let shapes = ctx.tessellate(output.shapes, output.pixels_per_point);
            assert!(!shapes.is_empty(), "the panel draws something");
        }
        assert_eq!(controls, before);
        assert!(commands.is_empty());
    }
}
