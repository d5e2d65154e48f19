//! Mouse and keyboard on the view: orbit, look, zoom, fly, drag the star, reset, screenshot.

use egui::{Key, Rect};
use nebula::Vec3;

use super::ViewerApp;
use crate::rig;

impl ViewerApp {
    pub(super) fn controls(&mut self, ui: &mut egui::Ui, response: &egui::Response, rect: Rect) {
        let mut changed = false;
        let size = (rect.width(), rect.height());
        if response.drag_started_by(egui::PointerButton::Primary)
            && let Some(at) = response.interact_pointer_pos()
        {
            let stars: Vec<Vec3> = self.scene.emission.stars.iter().map(|s| s.position).collect();
            let at = at - rect.min;
            self.dragging_star = rig::pick(&self.scene.camera, &stars, size, (at.x, at.y), 12.0);
        }
        if response.dragged_by(egui::PointerButton::Secondary) {
            let delta = response.drag_delta();
            rig::look(&mut self.scene.camera, delta.x * 0.004, -delta.y * 0.004);
            changed = true;
        } else if response.dragged() {
            let delta = response.drag_delta();
            if let Some(star) = self.dragging_star.and_then(|k| self.scene.emission.stars.get_mut(k)) {
                let moved = rig::drag_point(&self.scene.camera, star.position, (delta.x, delta.y), size);
                // Within the sliders' range, or wherever the star was put beyond it.
                let bound = star.position.abs().max(Vec3::splat(1.5));
                star.position = moved.clamp(-bound, bound);
            } else {
                rig::orbit(&mut self.scene.camera, -delta.x * 0.008, delta.y * 0.008);
            }
            changed = true;
        }
        if response.drag_stopped() {
            self.dragging_star = None;
        }
        let (scroll, dt, keys) = ui.input(|i| {
            let keys = [Key::W, Key::S, Key::A, Key::D, Key::Q, Key::E].map(|k| i.key_down(k));
            (i.smooth_scroll_delta.y, i.stable_dt.min(0.1), keys)
        });
        if response.hovered() && scroll != 0.0 {
            rig::zoom(&mut self.scene.camera, (-scroll * 0.002).exp());
            changed = true;
        }
        // Fly only while no text field has the keyboard.
        if !ui.ctx().egui_wants_keyboard_input() {
            let speed = 0.8 * dt;
            let axis = |plus: bool, minus: bool| f32::from(u8::from(plus)) - f32::from(u8::from(minus));
            let [w, s, a, d, q, e] = keys;
            let (forward, right, up) = (axis(w, s), axis(d, a), axis(e, q));
            if forward != 0.0 || right != 0.0 || up != 0.0 {
                rig::fly(&mut self.scene.camera, forward * speed, right * speed, up * speed);
                changed = true;
            }
            if ui.input(|i| i.key_pressed(Key::R)) {
                self.scene.camera = self.initial_view.clone();
                changed = true;
            }
            if ui.input(|i| i.key_pressed(Key::F12) || i.key_pressed(Key::P)) {
                self.request_screenshot(ui.ctx(), None);
            }
        }
        if changed {
            self.moved();
            ui.ctx().request_repaint();
        }
    }
}
