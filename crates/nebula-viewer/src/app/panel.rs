//! The control panel: status, the scene's parameters, view reset, screenshots, scene files.

use std::path::PathBuf;

use egui::{Color32, SliderClamping};
use nebula::params::Spikes;
use nebula::{Model, Palette, ToneMap};

use super::ViewerApp;
use crate::scene;

impl ViewerApp {
    pub(super) fn panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("nebula");
        ui.label(&self.status);
        let fps = super::cast_rate(&self.cast_times, std::time::Instant::now());
        ui.label(format!(
            "frame {:.1} ms · {:.1} fps · cast at {:.0}%",
            self.last_render.as_secs_f64() * 1e3,
            fps,
            if self.settled() { 100.0 } else { self.scale * 100.0 }
        ));
        if let Some((label, fraction)) = self.scenes.progress.status() {
            ui.add(egui::ProgressBar::new(fraction).text(label));
        }
        if let Some(e) = &self.error {
            ui.colored_label(Color32::from_rgb(255, 120, 100), e);
        }
        ui.separator();

        // Only the CPU back end has a choice of casters; the GPU casts rays.
        let on_the_cpu = matches!(self.engine, super::backends::Engine::Cpu(_));
        let s = &mut self.scene;
        egui::Grid::new("scene").num_columns(2).show(ui, |ui| {
            ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.gas.seed));
            ui.end_row();
            ui.label("size");
            egui::ComboBox::from_id_salt("size").selected_text(format!("{}³", s.gas.size)).show_ui(
                ui,
                |ui| {
                    for size in [64, 128, 192, 256, 384, 512] {
                        ui.selectable_value(&mut s.gas.size, size, format!("{size}³"));
                    }
                },
            );
            ui.end_row();
            ui.label("frequency");
            ui.add(egui::Slider::new(&mut s.gas.base_frequency, 0.5..=12.0).clamping(SliderClamping::Edits));
            ui.end_row();
            ui.label("octave gain");
            ui.add(egui::Slider::new(&mut s.gas.gain, 0.3..=1.0).clamping(SliderClamping::Edits));
            ui.end_row();
            ui.label("contrast");
            ui.add(egui::Slider::new(&mut s.gas.contrast, 0.0..=12.0).clamping(SliderClamping::Edits));
            ui.end_row();
            ui.label("coupling");
            ui.add(egui::Slider::new(&mut s.gas.coupling, 0.0..=1.0));
            ui.end_row();
            ui.label("ridges");
            ui.add(egui::Slider::new(&mut s.gas.ridges, 0.0..=1.0));
            ui.end_row();
            ui.label("warp");
            ui.add(egui::Slider::new(&mut s.gas.warp, 0.0..=0.5));
            ui.end_row();
            let count = s.emission.stars.len();
            let mut remove = None;
            for (k, star) in s.emission.stars.iter_mut().enumerate() {
                for (axis, name) in ["x", "y", "z"].iter().enumerate() {
                    ui.label(format!("star {} {name}", k + 1));
                    ui.add(
                        egui::Slider::new(&mut star.position[axis], -1.5..=1.5)
                            .clamping(SliderClamping::Edits),
                    );
                    ui.end_row();
                }
                let physical = s.emission.model == Model::Physical;
                let per_star = physical && s.emission.physical.ionizing_photons.len() > 1;
                ui.label(format!("star {} {}", k + 1, if per_star { "photons/s" } else { "reach" }));
                ui.horizontal(|ui| {
                    if per_star {
                        // The physical model reads each star's photon rate; the reach is the
                        // thesis model's.
                        let rate = &mut s.emission.physical.ionizing_photons[k];
                        ui.add(photon_rate_slider(rate));
                    } else if !physical {
                        ui.add(
                            egui::Slider::new(&mut star.reach, 0.1..=4.0)
                                .logarithmic(true)
                                .clamping(SliderClamping::Edits),
                        );
                    }
                    if count > 1 && ui.small_button("remove").clicked() {
                        remove = Some(k);
                    }
                });
                ui.end_row();
            }
            if let Some(k) = remove {
                s.emission.stars.remove(k);
                if s.emission.physical.ionizing_photons.len() > 1 {
                    s.emission.physical.ionizing_photons.remove(k);
                }
            }
            ui.label("");
            if ui.add_enabled(count < nebula::Star::MAX_COUNT, egui::Button::new("add a star")).clicked() {
                // Beside the last one, so that its marker is seen and can be dragged away.
                let last = s.emission.stars.last().map_or(nebula::Vec3::ZERO, |s| s.position);
                s.emission.stars.push(nebula::Star::at(last + nebula::Vec3::new(0.3, 0.0, 0.0)));
                let rates = &mut s.emission.physical.ionizing_photons;
                if rates.len() > 1 {
                    rates.push(*rates.last().expect("several"));
                }
            }
            ui.end_row();
            ui.label("model");
            egui::ComboBox::from_id_salt("model").selected_text(s.emission.model.name()).show_ui(ui, |ui| {
                for m in Model::ALL {
                    ui.selectable_value(&mut s.emission.model, m, m.name());
                }
            });
            ui.end_row();
            if s.emission.model == Model::Physical {
                let p = &mut s.emission.physical;
                if p.ionizing_photons.len() == 1 {
                    ui.label("Q (photons/s)");
                    ui.add(photon_rate_slider(&mut p.ionizing_photons[0]));
                    ui.end_row();
                }
                ui.label("N0 (cm⁻³)");
                ui.add(quantity_slider(&mut p.hydrogen_density, 0.01..=1e5));
                ui.end_row();
                ui.label("cube side (pc)");
                ui.add(quantity_slider(&mut p.cube_size_pc, 0.1..=1000.0));
                ui.end_row();
                ui.label("temperature (K)");
                ui.add(
                    quantity_slider(&mut p.temperature, 3000.0..=30000.0)
                        .custom_formatter(|v, _| format!("{v:.0}")),
                );
                ui.end_row();
                ui.label("age (Myr)");
                ui.horizontal(|ui| {
                    let mut timed = p.age.is_some();
                    ui.checkbox(&mut timed, "");
                    let longest = p.max_age();
                    let mut age = p.age.unwrap_or(longest / 20.0).min(longest);
                    if timed {
                        ui.add(
                            egui::Slider::new(&mut age, longest * 1e-4..=longest)
                                .logarithmic(true)
                                .custom_formatter(|v, _| format!("{v:.2e}")),
                        );
                    } else {
                        ui.label("equilibrium");
                    }
                    p.age = timed.then_some(age);
                });
                ui.end_row();
            }
            ui.label("palette");
            egui::ComboBox::from_id_salt("palette").selected_text(s.emission.palette.name()).show_ui(
                ui,
                |ui| {
                    for p in Palette::ALL {
                        ui.selectable_value(&mut s.emission.palette, p, p.name());
                    }
                },
            );
            ui.end_row();
            ui.label("band sharpness");
            ui.add(egui::Slider::new(
                &mut s.emission.sharpness,
                nebula::Ramp::THESIS_SHARPNESS..=nebula::EmissionParams::MAX_SHARPNESS,
            ));
            ui.end_row();
            ui.label("exposure");
            ui.add(
                egui::Slider::new(&mut s.tone.exposure, 0.1..=10.0)
                    .logarithmic(true)
                    .clamping(SliderClamping::Edits),
            );
            ui.end_row();
            ui.label("tone map");
            egui::ComboBox::from_id_salt("tone").selected_text(s.tone.tone_map.name()).show_ui(ui, |ui| {
                for t in ToneMap::ALL {
                    ui.selectable_value(&mut s.tone.tone_map, t, t.name());
                }
            });
            ui.end_row();
            ui.label("sRGB");
            ui.checkbox(&mut s.tone.srgb, "");
            ui.end_row();
            // Metered on the CPU back end's first view of each nebula; the GPU's is not metered.
            ui.label("meter");
            ui.checkbox(&mut s.tone.meter, "");
            ui.end_row();
            ui.label("samples per side");
            let mut per_side = (2.0 / s.render.step).round();
            if ui
                .add(
                    egui::Slider::new(&mut per_side, 50.0..=1000.0)
                        .logarithmic(true)
                        .clamping(SliderClamping::Edits),
                )
                .changed()
            {
                s.render.step = 2.0 / per_side;
            }
            ui.end_row();
            ui.label("jitter");
            ui.checkbox(&mut s.render.jitter, "");
            ui.end_row();
            ui.label("stars");
            if ui.checkbox(&mut self.draw_stars, "").changed() {
                self.dirty.frame = true;
            }
            ui.end_row();
            ui.label("spikes");
            egui::ComboBox::from_id_salt("spikes").selected_text(s.spikes.name()).show_ui(ui, |ui| {
                for kind in Spikes::ALL {
                    ui.selectable_value(&mut s.spikes, kind, kind.name());
                }
            });
            ui.end_row();
            // Both casters render every look; the rays are the thesis's and the reference.
            if on_the_cpu {
                ui.label("CPU caster");
                ui.horizontal(|ui| {
                    for caster in nebula::Caster::ALL {
                        ui.selectable_value(&mut s.render.caster, caster, caster.name());
                    }
                });
                ui.end_row();
            }
            ui.label("detail");
            ui.add(egui::Slider::new(&mut s.render.detail, 0.0..=nebula::RenderParams::MAX_DETAIL));
            ui.end_row();
            ui.label("fronts");
            ui.add(egui::Slider::new(&mut s.render.fronts, 0.0..=nebula::RenderParams::MAX_FRONTS));
            ui.end_row();
            ui.label("reddening");
            ui.add(egui::Slider::new(&mut s.render.reddening, 0.0..=1.0));
            ui.end_row();
            ui.label("field of view");
            ui.add(
                egui::Slider::new(&mut s.camera.fov_y_degrees, 10.0..=120.0)
                    .suffix("°")
                    .clamping(SliderClamping::Edits),
            );
            ui.end_row();
        });
        ui.separator();
        if ui.button("Reset view (R)").clicked() {
            self.scene.camera = self.initial_view.clone();
        }
        if ui.button("Screenshot (F12)").clicked() {
            self.request_screenshot(ui.ctx(), None);
        }
        ui.horizontal(|ui| {
            ui.label("scene");
            ui.text_edit_singleline(&mut self.scene_path);
        });
        ui.horizontal(|ui| {
            if ui.button("Save").clicked() {
                let path = PathBuf::from(&self.scene_path);
                match scene::save(&self.scene, &path) {
                    Ok(()) => self.status_line(format!("saved {}", path.display())),
                    Err(e) => self.error = Some(e),
                }
            }
            if ui.button("Load").clicked() {
                match scene::load(&PathBuf::from(&self.scene_path)) {
                    Ok(scene) => {
                        // R now returns to the loaded scene's view.
                        self.initial_view = scene.camera.clone();
                        self.scene = scene;
                        self.error = None;
                    }
                    Err(e) => self.error = Some(e),
                }
            }
        });
        ui.separator();
        ui.small("drag: orbit · right-drag: look · wheel: zoom · WASD/QE: fly · drag the ring: move the star · R: reset · F12: screenshot");
    }
}

/// A star's ionizing photons per second, on a logarithmic slider from a B0 star to a cluster.
fn photon_rate_slider(rate: &mut f64) -> egui::Slider<'_> {
    egui::Slider::new(rate, 1e46..=1e51)
        .logarithmic(true)
        .clamping(SliderClamping::Edits)
        .custom_formatter(|v, _| format!("{v:.2e}"))
}

/// A physical quantity on a logarithmic slider, shown to three significant figures (a value of
/// many digits would widen the panel over the view).
fn quantity_slider(value: &mut f64, range: std::ops::RangeInclusive<f64>) -> egui::Slider<'_> {
    egui::Slider::new(value, range)
        .logarithmic(true)
        .clamping(SliderClamping::Edits)
        .custom_formatter(|v, _| format!("{v:.3}"))
}
