//! The world cube [-1, 1]^3 and where voxels and rays sit in it.

use glam::Vec3;

/// The world coordinate of the centre of voxel `index` along an axis of `size` voxels.
pub fn voxel_centre(index: usize, size: usize) -> f32 {
    -1.0 + (index as f32 + 0.5) * 2.0 / size as f32
}

/// Where the segment from `origin` along `dir` enters and leaves the cube [-1, 1]^3, as distances
/// along `dir` (a unit vector); `None` when the line misses the cube.
pub fn intersect_cube(origin: Vec3, dir: Vec3) -> Option<(f32, f32)> {
    let mut t_near = f32::NEG_INFINITY;
    let mut t_far = f32::INFINITY;
    for axis in 0..3 {
        let (o, d) = (origin[axis], dir[axis]);
        if d == 0.0 {
            // Parallel to this pair of faces: inside the slab for every t, or never.
            if o.abs() > 1.0 {
                return None;
            }
            continue;
        }
        let (a, b) = ((-1.0 - o) / d, (1.0 - o) / d);
        t_near = t_near.max(a.min(b));
        t_far = t_far.min(a.max(b));
    }
    (t_near <= t_far).then_some((t_near, t_far))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_centres_follow_the_convention() {
        assert_eq!(voxel_centre(0, 8), -0.875);
        assert_eq!(voxel_centre(7, 8), 0.875);
        assert_eq!(voxel_centre(128, 256), 1.0 / 256.0);
    }

    #[test]
    fn cube_intersection() {
        let (t0, t1) = intersect_cube(Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z).unwrap();
        assert_eq!((t0, t1), (2.0, 4.0));
        let (t0, t1) = intersect_cube(Vec3::ZERO, Vec3::X).unwrap();
        assert_eq!((t0, t1), (-1.0, 1.0));
        assert!(intersect_cube(Vec3::new(0.0, 2.0, 3.0), Vec3::NEG_Z).is_none());
        // Grazing a face exactly still counts; a ray parallel to a face outside it does not.
        assert!(intersect_cube(Vec3::new(0.0, 1.0, 3.0), Vec3::NEG_Z).is_some());
        assert!(intersect_cube(Vec3::new(0.0, 1.5, 3.0), Vec3::NEG_Z).is_none());
    }
}
