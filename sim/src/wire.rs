//! The simulator's images as protocol messages: a rendered view becomes the `CameraFrame` a
//! real camera driver would publish.

use hri_protocol::{CameraFrame, CameraId};

use crate::camera::Camera;
use crate::render::RgbdImage;

/// A rendered image as a bus frame: RGB u8, depth in mm, intrinsics, camera-to-world pose.
pub fn to_camera_frame(camera: CameraId, frame_id: u64, stamp_ns: u64, cam: &Camera, image: &RgbdImage) -> CameraFrame {
    CameraFrame {
        camera,
        frame_id,
        stamp_ns,
        intrinsics: cam.intrinsics,
        pose: cam.pose,
        rgb: image.rgb.clone(),
        depth_mm: image.depth_mm(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::render::Renderer;
    use hri_protocol::Validate;

    #[test]
    fn frame_conversion_is_valid_and_keeps_depth() {
        let world = crate::scene::SceneSpec::default().build(None).expect("scene").world;
        let cam = Camera::fixed(Intrinsics::square(48));
        let img = Renderer::default().render(&world, &cam).image;
        let f = to_camera_frame(CameraId::Kinect, 3, 5, &cam, &img);
        f.validate().expect("valid frame");
        assert_eq!(f.rgb.len(), 48 * 48 * 3);
        assert_eq!(f.depth_mm.len(), 48 * 48);
        let mid = (24 * 48 + 24) as usize;
        assert_eq!(f.depth_mm[mid], (img.depth[mid] * 1000.0).round() as u16);
        assert!(f.depth_mm[mid] > 500 && f.depth_mm[mid] < 3000, "{}", f.depth_mm[mid]);
        assert_eq!(f.pose, cam.pose);
    }
}
