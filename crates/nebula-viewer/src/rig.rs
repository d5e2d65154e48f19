//! Camera controls: orbit around the target, zoom toward it, fly through the cloud and look about, and the
//! projection that places the star's marker on screen.

use nebula::{Camera, Vec3};

/// Closest the eye may come to its target, in cube units.
const MIN_DISTANCE: f32 = 0.02;
/// Farthest.
const MAX_DISTANCE: f32 = 40.0;
/// Pitch stays this far from straight up or down, so that "up" stays defined.
const MAX_PITCH: f32 = 1.54;

fn parts(view: &Camera) -> (Vec3, Vec3, Vec3) {
    (view.eye, view.target, view.up.normalize_or(Vec3::Y))
}

/// Turns the eye around the target: `yaw` about the up axis, `pitch` about the right axis
/// (radians), keeping the distance.
pub fn orbit(view: &mut Camera, yaw: f32, pitch: f32) {
    let (eye, target, up) = parts(view);
    view.eye = turn_about(target, eye, up, yaw, pitch);
}

/// Turns the view around the eye (looking about while flying): the target moves, the eye stays.
/// Positive `yaw` turns right, positive `pitch` looks up, as dragging does.
pub fn look(view: &mut Camera, yaw: f32, pitch: f32) {
    let (eye, target, up) = parts(view);
    view.target = turn_about(eye, target, up, -yaw, pitch);
}

/// Moves `point` around `centre`: `yaw` about `up`, then `pitch` toward `up`, keeping the
/// distance, with the pitch clamped short of the poles.
fn turn_about(centre: Vec3, point: Vec3, up: Vec3, yaw: f32, pitch: f32) -> Vec3 {
    let offset = point - centre;
    let distance = offset.length().max(MIN_DISTANCE);
    let dir = offset / distance;
    // Current angles relative to `up`.
    let height = dir.dot(up).clamp(-1.0, 1.0);
    let new_pitch = (height.asin() + pitch).clamp(-MAX_PITCH, MAX_PITCH);
    let flat = (dir - up * height).normalize_or(up.any_orthonormal_vector());
    let rotated = rotate_about(flat, up, yaw);
    centre + (rotated * new_pitch.cos() + up * new_pitch.sin()) * distance
}

/// Moves the eye toward (factor < 1) or away from (factor > 1) the target.
pub fn zoom(view: &mut Camera, factor: f32) {
    let (eye, target, _) = parts(view);
    let offset = eye - target;
    let distance = (offset.length() * factor).clamp(MIN_DISTANCE, MAX_DISTANCE);
    view.eye = target + offset.normalize_or(Vec3::Z) * distance;
}

/// Moves eye and target together: `forward` along the view, `right` and `up` across it.
pub fn fly(view: &mut Camera, forward: f32, right: f32, up: f32) {
    let (eye, target, world_up) = parts(view);
    let ahead = (target - eye).normalize_or(Vec3::NEG_Z);
    let side = ahead.cross(world_up).normalize_or(Vec3::X);
    let delta = ahead * forward + side * right + world_up * up;
    view.eye = eye + delta;
    view.target = target + delta;
}

/// Rodrigues' rotation of `v` about the unit axis `k` by `angle`.
fn rotate_about(v: Vec3, k: Vec3, angle: f32) -> Vec3 {
    let (s, c) = angle.sin_cos();
    v * c + k.cross(v) * s + k * k.dot(v) * (1.0 - c)
}

/// Where a world point appears in an image of `size` pixels, or `None` behind the eye.
pub fn project(view: &Camera, point: Vec3, size: (f32, f32)) -> Option<(f32, f32)> {
    let (eye, target, up) = parts(view);
    let forward = (target - eye).normalize_or(Vec3::NEG_Z);
    let right = forward.cross(up).normalize_or(Vec3::X);
    let true_up = right.cross(forward);
    let v = point - eye;
    let depth = v.dot(forward);
    if depth <= 1e-4 {
        return None;
    }
    let half_h = (view.fov_y_degrees.to_radians() * 0.5).tan();
    let half_w = half_h * size.0 / size.1;
    let sx = v.dot(right) / (depth * half_w);
    let sy = v.dot(true_up) / (depth * half_h);
    Some(((sx + 1.0) * 0.5 * size.0, (1.0 - sy) * 0.5 * size.1))
}

/// The point whose projection lies nearest `at` (in image pixels) and within `radius` of it.
pub fn pick(view: &Camera, points: &[Vec3], size: (f32, f32), at: (f32, f32), radius: f32) -> Option<usize> {
    points
        .iter()
        .enumerate()
        .filter_map(|(k, &p)| {
            let (x, y) = project(view, p, size)?;
            let d = ((x - at.0).powi(2) + (y - at.1).powi(2)).sqrt();
            (d < radius).then_some((k, d))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(k, _)| k)
}

/// Moves a world point by a screen drag of (dx, dy) pixels, keeping its depth.
pub fn drag_point(view: &Camera, point: Vec3, drag: (f32, f32), size: (f32, f32)) -> Vec3 {
    let (eye, target, up) = parts(view);
    let forward = (target - eye).normalize_or(Vec3::NEG_Z);
    let right = forward.cross(up).normalize_or(Vec3::X);
    let true_up = right.cross(forward);
    let depth = (point - eye).dot(forward).max(1e-3);
    let half_h = (view.fov_y_degrees.to_radians() * 0.5).tan();
    let per_pixel = 2.0 * half_h * depth / size.1;
    point + right * (drag.0 * per_pixel) - true_up * (drag.1 * per_pixel)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view() -> Camera {
        Camera { eye: Vec3::new(0.0, 0.0, 3.0), target: Vec3::ZERO, up: Vec3::Y, fov_y_degrees: 90.0 }
    }

    fn distance(v: &Camera) -> f32 {
        (v.eye - v.target).length()
    }

    #[test]
    fn picking_takes_the_nearest_marker_in_reach() {
        let view = Camera::default();
        let size = (400.0, 300.0);
        let points = [Vec3::ZERO, Vec3::new(0.2, 0.0, 0.0), Vec3::new(0.0, 0.5, 0.0)];
        let screen: Vec<(f32, f32)> = points.iter().map(|&p| project(&view, p, size).unwrap()).collect();
        for (k, &(x, y)) in screen.iter().enumerate() {
            assert_eq!(pick(&view, &points, size, (x + 2.0, y - 1.0), 12.0), Some(k));
        }
        // Far from all of them: nothing.
        assert_eq!(pick(&view, &points, size, (0.0, 0.0), 12.0), None);
    }

    #[test]
    fn orbiting_keeps_the_distance_and_turns_the_eye() {
        let mut v = view();
        orbit(&mut v, std::f32::consts::FRAC_PI_2, 0.0);
        assert!((distance(&v) - 3.0).abs() < 1e-5);
        // A quarter turn about +y takes the eye from +z to +x.
        assert!((v.eye - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-4, "{:?}", v.eye);
        orbit(&mut v, 0.0, 10.0);
        assert!(v.eye.y < 3.0 && v.eye.y > 2.9, "pitch is clamped short of the pole: {:?}", v.eye);
    }

    #[test]
    fn looking_keeps_the_eye_and_turns_the_target() {
        let mut v = view();
        look(&mut v, std::f32::consts::FRAC_PI_2, 0.0);
        assert_eq!(v.eye, Vec3::new(0.0, 0.0, 3.0));
        assert!((distance(&v) - 3.0).abs() < 1e-5);
        // Looking down -z, a quarter turn right looks down +x.
        assert!((v.target - Vec3::new(3.0, 0.0, 3.0)).length() < 1e-4, "{:?}", v.target);
        look(&mut v, 0.0, 0.5);
        assert!(v.target.y > 1.0, "a positive pitch looks up: {:?}", v.target);
    }

    #[test]
    fn zoom_and_fly() {
        let mut v = view();
        zoom(&mut v, 0.5);
        assert!((distance(&v) - 1.5).abs() < 1e-5);
        zoom(&mut v, 1e-9);
        assert!((distance(&v) - MIN_DISTANCE).abs() < 1e-6);
        let mut v = view();
        fly(&mut v, 1.0, 0.5, 0.25);
        assert_eq!(v.eye, Vec3::new(0.5, 0.25, 2.0));
        assert_eq!(v.target, Vec3::new(0.5, 0.25, -1.0));
    }

    #[test]
    fn projection_puts_the_target_in_the_middle_and_drags_invert_it() {
        let v = view();
        let size = (200.0, 100.0);
        assert_eq!(project(&v, Vec3::ZERO, size), Some((100.0, 50.0)));
        assert_eq!(project(&v, Vec3::new(0.0, 0.0, 5.0), size), None);
        let moved = drag_point(&v, Vec3::ZERO, (20.0, -10.0), size);
        let (x, y) = project(&v, moved, size).unwrap();
        assert!((x - 120.0).abs() < 1e-3 && (y - 40.0).abs() < 1e-3, "({x}, {y})");
    }
}
