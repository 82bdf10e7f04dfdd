//! A real camera on the head, through OpenCV's videoio (V4L2 on Linux): the one camera
//! device honeycut opens. What it gives, and everything done with it, is the vision
//! crate's.

use scenes::geom::Vec2;
use vision::camera::{check_frame, Camera, CameraError, CameraModel, Frame, GrayImage};

/// A real camera through OpenCV's videoio (V4L2 on Linux), grey frames.
pub struct RealCamera {
    device: String,
    capture: opencv::videoio::VideoCapture,
    model: CameraModel,
}

impl RealCamera {
    /// Opens `/dev/videoN` (or an index); `model` comes from calibration.
    pub fn open(device: &str, model: CameraModel) -> Result<RealCamera, CameraError> {
        use opencv::prelude::*;
        use opencv::videoio;
        let err = |why: String| CameraError::Open {
            device: device.to_string(),
            why,
        };
        let capture = match device.parse::<i32>() {
            Ok(i) => videoio::VideoCapture::new(i, videoio::CAP_V4L2),
            Err(_) => videoio::VideoCapture::from_file(device, videoio::CAP_V4L2),
        }
        .map_err(|e| err(e.to_string()))?;
        if !capture.is_opened().map_err(|e| err(e.to_string()))? {
            return Err(err("no such video device, or it is busy (check `ls /dev/video*` and that no other program holds it)".into()));
        }
        Ok(RealCamera {
            device: device.to_string(),
            capture,
            model,
        })
    }
}

impl Camera for RealCamera {
    fn model(&self) -> &CameraModel {
        &self.model
    }

    fn grab(&mut self, centre_in_machine: Vec2) -> Result<Frame, CameraError> {
        use opencv::prelude::*;
        let err = |why: String| CameraError::Read {
            device: self.device.clone(),
            why,
        };
        let mut bgr = opencv::core::Mat::default();
        if !self
            .capture
            .read(&mut bgr)
            .map_err(|e| err(e.to_string()))?
            || bgr.empty()
        {
            return Err(err("no frame (unplugged, or the stream ended)".into()));
        }
        let mut grey = opencv::core::Mat::default();
        opencv::imgproc::cvt_color(&bgr, &mut grey, opencv::imgproc::COLOR_BGR2GRAY, 0)
            .map_err(|e| err(e.to_string()))?;
        let (w, h) = (grey.cols() as usize, grey.rows() as usize);
        if (w, h) != (self.model.width_px, self.model.height_px) {
            return Err(err(format!(
                "frames are {w} × {h} pixels, the calibration is for {} × {}",
                self.model.width_px, self.model.height_px
            )));
        }
        let image = GrayImage {
            width: w,
            height: h,
            data: grey.data_bytes().map_err(|e| err(e.to_string()))?.to_vec(),
        };
        check_frame(&image, &self.device)?;
        Ok(Frame {
            image,
            centre_in_machine,
        })
    }
}
