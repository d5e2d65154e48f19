//! Animation: how the camera, the exposure and the stars move over time, as keys that a smooth
//! curve passes through, and the orbit shorthand.
//!
//! Each quantity is its own track, made of the keys that give it, so a key may move the eye
//! alone. Between keys a track follows a Catmull-Rom curve with non-uniform knots: a cubic
//! Hermite segment per pair of keys, with the tangent at each key the difference of its
//! neighbours over their time apart (one-sided at the ends). It passes through every key, and
//! its position and velocity are continuous there: no jumps. Before the first key and after the
//! last a track holds still.

use glam::Vec3;

use super::{check_coordinate, fmt_vec};
use crate::error::{Error, Result};

/// `[animation]` in a scene file.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct Animation {
    /// Length in seconds, in (0, 86400]. Default 10.
    pub duration: f32,
    /// Frames per second, in (0, 240]. Default 30.
    pub fps: f32,
    /// Turns of the eye about the target over the whole animation, counterclockwise seen from
    /// above (+y); negative turns the other way. Default 0.
    pub orbit: f32,
    /// `[[animation.keys]]`, in increasing time.
    pub keys: Vec<Key>,
}

impl Default for Animation {
    fn default() -> Self {
        Animation { duration: 10.0, fps: 30.0, orbit: 0.0, keys: Vec::new() }
    }
}

/// One key: a time and any of the quantities it sets.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct Key {
    /// Seconds from the start, in [0, duration].
    pub time: f32,
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub eye: Option<Vec3>,
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub target: Option<Vec3>,
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub up: Option<Vec3>,
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub fov: Option<f32>,
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub exposure: Option<f32>,
    /// Where the scene's stars are, one position per star in `[emission] star` order (each
    /// keeps its reach). `star` in scene files, as in `[emission]`.
    #[cfg_attr(feature = "serde", serde(rename = "star", skip_serializing_if = "Option::is_none"))]
    pub stars: Option<Vec<Vec3>>,
}

/// The most frames an animation may have: a day at 240 fps would be far more than any job.
pub const MAX_FRAMES: u32 = 1_000_000;

/// What moves, at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct Moment {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov: f32,
    pub exposure: f32,
    /// Star positions, where keys move them.
    pub stars: Option<Vec<Vec3>>,
}

impl Moment {
    /// The camera at this moment.
    pub fn camera(&self) -> super::Camera {
        super::Camera { eye: self.eye, target: self.target, up: self.up, fov_y_degrees: self.fov }
    }
}

impl Animation {
    /// Checks every field and key; `stars` is how many stars the scene has. The error names the
    /// key at fault.
    pub fn validate(&self, stars: usize) -> Result<()> {
        if !(self.duration > 0.0 && self.duration <= 86_400.0) {
            return Err(Error::invalid("duration", "seconds in (0, 86400]", self.duration));
        }
        if !(self.fps > 0.0 && self.fps <= 240.0) {
            return Err(Error::invalid("fps", "frames per second in (0, 240]", self.fps));
        }
        let frames = (f64::from(self.duration) * f64::from(self.fps)).round();
        if !(1.0..=f64::from(MAX_FRAMES)).contains(&frames) {
            return Err(Error::invalid(
                "fps",
                format!("a duration times fps of 1 to {MAX_FRAMES} frames"),
                frames,
            ));
        }
        if !(self.orbit.is_finite() && self.orbit.abs() <= 1000.0) {
            return Err(Error::invalid("orbit", "turns in [-1000, 1000]", self.orbit));
        }
        let mut previous: Option<f32> = None;
        for key in &self.keys {
            if !(key.time >= 0.0 && key.time <= self.duration) {
                return Err(Error::invalid(
                    "animation.keys.time",
                    format!("seconds in [0, {}] (the duration)", self.duration),
                    key.time,
                ));
            }
            if let Some(before) = previous
                && !(key.time > before)
            {
                return Err(Error::invalid(
                    "animation.keys.time",
                    format!("times in increasing order, each after {before}"),
                    key.time,
                ));
            }
            previous = Some(key.time);
            for (name, point) in [("animation.keys.eye", key.eye), ("animation.keys.target", key.target)] {
                if let Some(p) = point {
                    check_coordinate(name, p)?;
                }
            }
            if let Some(up) = key.up
                && !(up.is_finite() && up.length() > 1e-6)
            {
                return Err(Error::invalid("animation.keys.up", "a finite, non-zero direction", fmt_vec(up)));
            }
            if let Some(fov) = key.fov
                && !(fov > 0.0 && fov < 180.0)
            {
                return Err(Error::invalid("animation.keys.fov", "degrees in (0, 180)", fov));
            }
            if let Some(exposure) = key.exposure
                && !(exposure > 0.0 && exposure <= 1000.0)
            {
                return Err(Error::invalid("animation.keys.exposure", "a factor in (0, 1000]", exposure));
            }
            if let Some(positions) = &key.stars {
                if positions.len() != stars {
                    return Err(Error::invalid(
                        "animation.keys.star",
                        format!("one position per star of the scene ({stars})"),
                        positions.len(),
                    ));
                }
                for &p in positions {
                    check_coordinate("animation.keys.star", p)?;
                }
            }
        }
        Ok(())
    }

    /// How many frames: duration times fps, rounded.
    pub fn frame_count(&self) -> u32 {
        (f64::from(self.duration) * f64::from(self.fps)).round() as u32
    }

    /// The time of frame `frame`, in seconds.
    pub fn time_of(&self, frame: u32) -> f32 {
        (f64::from(frame) / f64::from(self.fps)) as f32
    }

    /// Whether any key moves the stars (each frame then bakes its own light).
    pub fn moves_stars(&self) -> bool {
        self.keys.iter().any(|k| k.stars.is_some())
    }

    /// Everything that moves at time `t`, starting from `start` where no key says otherwise.
    pub fn at(&self, t: f32, start: &Moment) -> Moment {
        let track = |get: &dyn Fn(&Key) -> Option<Vec3>, default: Vec3| {
            let points: Vec<(f32, Vec3)> =
                self.keys.iter().filter_map(|k| get(k).map(|v| (k.time, v))).collect();
            spline(&points, t).unwrap_or(default)
        };
        let scalar = |get: &dyn Fn(&Key) -> Option<f32>, default: f32| {
            track(&|k| get(k).map(Vec3::splat), Vec3::splat(default)).x
        };
        let target = track(&|k| k.target, start.target);
        let eye = track(&|k| k.eye, start.eye);
        // The orbit turns the eye about the target, counterclockwise seen from +y (and leaves a
        // keyed eye exactly where its key puts it when there is no orbit).
        let eye = if self.orbit == 0.0 {
            eye
        } else {
            let angle = std::f32::consts::TAU * self.orbit * (t / self.duration);
            target + glam::Quat::from_rotation_y(angle) * (eye - target)
        };
        let stars = start.stars.as_ref().map(|positions| {
            positions
                .iter()
                .enumerate()
                .map(|(s, &p)| track(&|k| k.stars.as_ref().map(|v| v[s]), p))
                .collect()
        });
        Moment {
            eye,
            target,
            up: track(&|k| k.up, start.up),
            // Clamped so that a curve overshooting between keys stays valid.
            fov: scalar(&|k| k.fov, start.fov).clamp(1e-3, 179.999),
            exposure: scalar(&|k| k.exposure, start.exposure).max(1e-6),
            stars,
        }
    }
}

/// The Catmull-Rom curve through `points` (times increasing) at time `t`; `None` without points.
pub fn spline(points: &[(f32, Vec3)], t: f32) -> Option<Vec3> {
    let (&(first_t, first), &(last_t, last)) = (points.first()?, points.last()?);
    if points.len() == 1 || t <= first_t {
        return Some(first);
    }
    if t >= last_t {
        return Some(last);
    }
    let i = points.iter().rposition(|&(time, _)| time <= t).expect("t is after the first key");
    let ((t0, p0), (t1, p1)) = (points[i], points[i + 1]);
    let tangent = |k: usize| {
        let (before, after) = (points[k.saturating_sub(1)], points[(k + 1).min(points.len() - 1)]);
        (after.1 - before.1) / (after.0 - before.0)
    };
    let (m0, m1) = (tangent(i), tangent(i + 1));
    let h = t1 - t0;
    let s = (t - t0) / h;
    let (s2, s3) = (s * s, s * s * s);
    Some(
        p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + m0 * (h * (s3 - 2.0 * s2 + s))
            + p1 * (-2.0 * s3 + 3.0 * s2)
            + m1 * (h * (s3 - s2)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points() -> Vec<(f32, Vec3)> {
        vec![
            (0.0, Vec3::new(0.0, 0.0, 3.0)),
            (1.0, Vec3::new(2.0, 1.0, 0.0)),
            (3.0, Vec3::new(0.0, -1.0, -3.0)),
            (3.5, Vec3::new(-1.0, 0.0, 0.0)),
        ]
    }

    #[test]
    fn the_curve_passes_through_every_key_and_holds_outside() {
        let p = points();
        for &(t, v) in &p {
            assert!((spline(&p, t).unwrap() - v).length() < 1e-6, "at {t}");
        }
        assert_eq!(spline(&p, -1.0), Some(p[0].1));
        assert_eq!(spline(&p, 9.0), Some(p[3].1));
        assert_eq!(spline(&[], 0.5), None);
        assert_eq!(spline(&p[..1], 7.0), Some(p[0].1));
    }

    #[test]
    fn no_jumps_at_keys_in_position_or_velocity() {
        let p = points();
        let e = 1e-3;
        for &(t, _) in &p[1..3] {
            let (before, at, after) =
                (spline(&p, t - e).unwrap(), spline(&p, t).unwrap(), spline(&p, t + e).unwrap());
            // Continuous: both sides close to the key.
            assert!((before - at).length() < 0.02 && (after - at).length() < 0.02, "jump at {t}");
            // Smooth: the velocity just before equals the velocity just after.
            let (v_in, v_out) = ((at - before) / e, (after - at) / e);
            assert!((v_in - v_out).length() < 0.05 * v_in.length().max(1.0), "kink at {t}: {v_in} {v_out}");
        }
    }

    #[test]
    fn the_tangent_at_a_key_is_the_neighbours_difference() {
        // Catmull-Rom: at key 1 the velocity is (p2 - p0) / (t2 - t0).
        let p = points();
        let e = 1e-3;
        let v = (spline(&p, 1.0 + e).unwrap() - spline(&p, 1.0 - e).unwrap()) / (2.0 * e);
        let want = (p[2].1 - p[0].1) / (p[2].0 - p[0].0);
        assert!((v - want).length() < 1e-2, "{v} vs {want}");
    }

    fn start() -> Moment {
        Moment {
            eye: Vec3::new(0.0, 1.0, 3.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov: 45.0,
            exposure: 1.0,
            stars: None,
        }
    }

    #[test]
    fn an_orbit_keeps_distance_and_height_and_comes_round() {
        let animation = Animation { orbit: 1.0, ..Animation::default() };
        let s = start();
        for k in 0..=20 {
            let t = animation.duration * k as f32 / 20.0;
            let m = animation.at(t, &s);
            assert!(((m.eye - m.target).length() - (s.eye - s.target).length()).abs() < 1e-5);
            assert!((m.eye.y - s.eye.y).abs() < 1e-6);
        }
        assert!((animation.at(animation.duration, &s).eye - s.eye).length() < 1e-4);
        // A quarter turn counterclockwise seen from +y takes +z to +x.
        let quarter = animation.at(animation.duration / 4.0, &s).eye;
        assert!((quarter - Vec3::new(3.0, 1.0, 0.0)).length() < 1e-4, "{quarter}");
    }

    #[test]
    fn tracks_are_independent_and_default_to_the_start() {
        let animation = Animation {
            keys: vec![
                Key { time: 0.0, fov: Some(30.0), ..Key::default() },
                Key { time: 5.0, fov: Some(60.0), ..Key::default() },
            ],
            ..Animation::default()
        };
        let m = animation.at(2.5, &start());
        assert_eq!(m.eye, start().eye);
        assert!((m.fov - 45.0).abs() < 1e-4, "the middle of a two-key track: {}", m.fov);
        assert_eq!(animation.at(9.0, &start()).fov, 60.0);
    }

    #[test]
    fn keys_out_of_order_or_at_equal_times_are_refused() {
        let at = |times: &[f32]| Animation {
            keys: times.iter().map(|&time| Key { time, ..Key::default() }).collect(),
            ..Animation::default()
        };
        assert!(at(&[0.0, 1.0, 2.0]).validate(0).is_ok());
        for bad in [&[1.0, 0.5][..], &[1.0, 1.0], &[0.0, 11.0], &[-1.0]] {
            let e = at(bad).validate(0).unwrap_err().to_string();
            assert!(e.contains("animation.keys.time"), "{e}");
        }
        let mut stars = at(&[0.0]);
        stars.keys[0].stars = Some(vec![Vec3::ZERO; 2]);
        assert!(stars.validate(1).is_err());
        assert!(stars.validate(2).is_ok());
    }

    #[test]
    fn frames_follow_duration_and_fps() {
        let a = Animation { duration: 10.0, fps: 30.0, ..Animation::default() };
        assert_eq!(a.frame_count(), 300);
        assert_eq!(a.time_of(150), 5.0);
        assert!(Animation { fps: 0.0, ..a.clone() }.validate(0).is_err());
        assert!(Animation { duration: f32::NAN, ..a }.validate(0).is_err());
    }
}
