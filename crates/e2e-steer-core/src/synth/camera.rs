//! The pinhole camera of the renderer: the Sekonix SF3324 of the reference
//! car as a 1920x1208, ~120 degree horizontal field of view pinhole camera
//! mounted ~1.5 m above a flat road, pitched down so that the horizon lies
//! near row 545 (as in `tests/data/frames`). With pitch only (no roll), each
//! image row below the horizon sees the ground at one forward distance, and
//! the lateral ground position is linear in the column; the renderer works
//! row by row on that.

/// Intrinsics and mounting of the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    pub width_px: usize,
    pub height_px: usize,
    /// Focal length in pixels (square pixels).
    pub focal_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    /// Downward pitch of the optical axis, rad.
    pub pitch_rad: f64,
    /// Height of the optical centre above the road, m.
    pub height_m: f64,
}

/// Where one image row meets the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundRow {
    /// Forward distance from the camera, m.
    pub forward_m: f64,
    /// Lateral ground position (m, positive = right of the optical axis) at column 0 ...
    pub right_at_col0_m: f64,
    /// ... and its increase per column, m.
    pub right_per_col_m: f64,
}

impl CameraModel {
    /// The reference camera: 1920x1208, 120 deg HFOV, 1.5 m high, horizon at row ~545.
    pub fn sekonix() -> Self {
        Self::with_size(1920, 1208)
    }

    /// The same optics scaled to `width_px` x `height_px` (e.g. half
    /// resolution for rendering that is upscaled afterwards).
    pub fn with_size(width_px: usize, height_px: usize) -> Self {
        let focal_px = (width_px as f64 / 2.0) / (60f64.to_radians()).tan();
        let cy_px = height_px as f64 / 2.0;
        // horizon 59 px above the centre at 1208 rows, scaled
        let horizon_px = 545.0 * height_px as f64 / 1208.0;
        let pitch_rad = ((cy_px - horizon_px) / focal_px).atan();
        Self {
            width_px,
            height_px,
            focal_px,
            cx_px: width_px as f64 / 2.0,
            cy_px,
            pitch_rad,
            height_m: 1.5,
        }
    }

    /// Image row (fractional) of the horizon.
    pub fn horizon_row(&self) -> f64 {
        self.cy_px - self.focal_px * self.pitch_rad.tan()
    }

    /// Ground intersection at the continuous row coordinate `v` (pixel row r
    /// has its centre at r + 0.5); columns: pixel c has its centre at c + 0.5;
    /// `None` at or above the horizon.
    pub fn ground_row(&self, v: f64) -> Option<GroundRow> {
        let yc = (v - self.cy_px) / self.focal_px; // camera y (down) per unit z
        let (s, c) = self.pitch_rad.sin_cos();
        let down = yc * c + s; // world down component of the ray (z_cam = 1)
        if down <= 1e-9 {
            return None;
        }
        let t = self.height_m / down;
        let forward_m = t * (c - yc * s);
        let per_col = t / self.focal_px;
        Some(GroundRow {
            forward_m,
            right_at_col0_m: (0.5 - self.cx_px) * per_col,
            right_per_col_m: per_col,
        })
    }

    /// Projects a ground point (forward m, left m) to (column, row); `None`
    /// behind the camera.
    pub fn project_ground(&self, forward_m: f64, left_m: f64) -> Option<(f64, f64)> {
        let (s, c) = self.pitch_rad.sin_cos();
        // world: x right, y down, z forward; camera pitched down by `pitch`
        let (xw, yw, zw) = (-left_m, self.height_m, forward_m);
        let yc = yw * c - zw * s;
        let zc = yw * s + zw * c;
        if zc <= 1e-6 {
            return None;
        }
        Some((
            self.cx_px + self.focal_px * xw / zc,
            self.cy_px + self.focal_px * yc / zc,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sekonix_geometry() {
        let cam = CameraModel::sekonix();
        assert!((cam.horizon_row() - 545.0).abs() < 1e-9);
        // 120 deg HFOV: the image edge is 60 deg off axis
        assert!(((cam.cx_px / cam.focal_px).atan().to_degrees() - 60.0).abs() < 1e-9);
        assert!(cam.ground_row(500.0).is_none());
    }

    #[test]
    fn ground_row_and_projection_agree() {
        let cam = CameraModel::sekonix();
        for v in [560.0, 700.0, 900.0, 1100.0] {
            let g = cam.ground_row(v).unwrap();
            let col = 1234.5;
            let right = g.right_at_col0_m + (col - 0.5) * g.right_per_col_m;
            let (u, vv) = cam.project_ground(g.forward_m, -right).unwrap();
            assert!((u - col).abs() < 1e-6 && (vv - v).abs() < 1e-6, "{u} {vv}");
        }
        // nearer rows see nearer ground
        let near = cam.ground_row(1000.0).unwrap().forward_m;
        let far = cam.ground_row(600.0).unwrap().forward_m;
        assert!(near < far && near > 1.0 && near < 3.0, "{near} {far}");
    }
}
