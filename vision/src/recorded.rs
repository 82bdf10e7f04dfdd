//! Frames on disk: a scan can save every frame it takes (a picture each, and a manifest of
//! where each was taken and with which camera), and a saved scan — from the twin or from a
//! real machine — can be recognised again later without the machine
//! (`honeycut scan --save-frames DIR`, `honeycut scan --frames DIR`).
//!
//! The manifest, `DIR/manifest.json`, names each frame's picture (PNG, JPEG or anything
//! OpenCV reads; relative to DIR) and the commanded position of the camera's optical axis,
//! machine frame, mm, in the order taken. It is rewritten after every frame, so a scan
//! that stops half way leaves the frames it took, usable.

use crate::camera::{check_frame, read_image, Camera, CameraError, CameraModel, Frame};
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `format` of a frames manifest.
pub const FRAMES_FORMAT: &str = "honeycut-frames";
pub const FRAMES_VERSION: u32 = 1;
/// The manifest's name in its folder.
pub const MANIFEST: &str = "manifest.json";

/// Where each frame of a saved scan was taken.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameManifest {
    pub format: String,
    pub version: u32,
    /// The camera that took the frames (its lens and scale: recognition needs them).
    pub camera: CameraModel,
    /// The ribbon direction (L) in the machine frame, degrees, when known.
    #[serde(default)]
    pub ribbon_deg: f64,
    /// The radius around each frame's centre the scan took nodes within, mm
    /// (`ScanOptions::take_within_mm`), when it took them only there: its frames stand
    /// that close, and recognised again they are read the same way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub take_within_mm: Option<f64>,
    pub frames: Vec<FrameEntry>,
}

/// One frame: its picture and where the camera's optical axis was commanded, machine
/// frame, mm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameEntry {
    pub file: String,
    pub x_mm: f64,
    pub y_mm: f64,
}

impl FrameEntry {
    pub fn centre_in_machine(&self) -> Vec2 {
        Vec2::new(self.x_mm, self.y_mm)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    #[error("{}: {why}", path.display())]
    Manifest { path: PathBuf, why: String },
    #[error("{}: frame {frame} ({file}): {why}", manifest.display())]
    Frame {
        manifest: PathBuf,
        frame: usize,
        file: String,
        why: String,
    },
}

impl FrameManifest {
    /// Reads and checks `dir`'s manifest: its format, the camera, every position, and that
    /// every frame's picture is there (all the missing ones are named at once).
    pub fn load(dir: &Path) -> Result<FrameManifest, FramesError> {
        let path = dir.join(MANIFEST);
        let bad = |why: String| FramesError::Manifest {
            path: path.clone(),
            why,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| {
            bad(format!(
                "cannot read the frames' manifest ({e}); give the folder `scan --save-frames` wrote"
            ))
        })?;
        let m: FrameManifest = serde_json::from_str(&text).map_err(|e| {
            bad(format!(
                "line {}, column {}: not a frames manifest: {e}",
                e.line(),
                e.column()
            ))
        })?;
        if m.format != FRAMES_FORMAT || m.version != FRAMES_VERSION {
            return Err(bad(format!(
                "format {:?} version {}: this build reads {FRAMES_FORMAT:?} version {FRAMES_VERSION}",
                m.format, m.version
            )));
        }
        let c = &m.camera;
        if !(c.px_per_mm > 0.0 && c.focal_px > 0.0 && c.width_px >= 64 && c.height_px >= 64) {
            return Err(bad(
                "the camera needs px_per_mm and focal_px > 0 and at least 64 × 64 px".into(),
            ));
        }
        if m.frames.is_empty() {
            return Err(bad("it lists no frames".into()));
        }
        if let Some(r) = m.take_within_mm {
            if !(r.is_finite() && r > 0.0) {
                return Err(bad(format!(
                    "take_within_mm {r}: give the radius nodes were taken within (mm, > 0), or leave it out"
                )));
            }
        }
        let frame_err = |k: usize, why: String| FramesError::Frame {
            manifest: path.clone(),
            frame: k + 1,
            file: m.frames[k].file.clone(),
            why,
        };
        let mut missing = Vec::new();
        for (k, f) in m.frames.iter().enumerate() {
            if !(f.x_mm.is_finite() && f.y_mm.is_finite()) {
                return Err(frame_err(k, "its position is not a number".into()));
            }
            let p = Path::new(&f.file);
            if f.file.is_empty() || p.is_absolute() || p.components().any(|c| c.as_os_str() == "..")
            {
                return Err(frame_err(
                    k,
                    "name the picture relative to the manifest's folder, inside it".into(),
                ));
            }
            if !dir.join(p).is_file() {
                missing.push(format!("{} ({})", k + 1, f.file));
            }
        }
        if !missing.is_empty() {
            return Err(bad(format!(
                "{} of {} frame(s) missing in {}: {}",
                missing.len(),
                m.frames.len(),
                dir.display(),
                missing.join(", ")
            )));
        }
        Ok(m)
    }

    fn save(&self, dir: &Path) -> Result<(), CameraError> {
        let path = dir.join(MANIFEST);
        let err = |why: String| CameraError::Read {
            device: path.display().to_string(),
            why,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| err(e.to_string()))?;
        // Written beside and renamed: a manifest on disk is always whole.
        let tmp = dir.join(format!("{MANIFEST}.part"));
        std::fs::write(&tmp, text + "\n").map_err(|e| err(format!("cannot write: {e}")))?;
        std::fs::rename(&tmp, &path).map_err(|e| err(format!("cannot write: {e}")))
    }
}

/// A camera that saves every frame it takes: another camera's frames, each written as a
/// PNG into a folder with the manifest.
pub struct FrameRecorder<'c> {
    inner: &'c mut dyn Camera,
    dir: PathBuf,
    manifest: FrameManifest,
}

impl<'c> FrameRecorder<'c> {
    /// Records into `dir` (made if missing; a manifest already there is replaced), for a
    /// scan that takes nodes within `take_within_mm` of each frame's centre (None: whole
    /// frames).
    pub fn new(
        inner: &'c mut dyn Camera,
        dir: &Path,
        ribbon_deg: f64,
        take_within_mm: Option<f64>,
    ) -> Result<FrameRecorder<'c>, CameraError> {
        std::fs::create_dir_all(dir).map_err(|e| CameraError::Read {
            device: dir.display().to_string(),
            why: format!("cannot make the frames' folder: {e}"),
        })?;
        let manifest = FrameManifest {
            format: FRAMES_FORMAT.into(),
            version: FRAMES_VERSION,
            camera: inner.model().clone(),
            ribbon_deg,
            take_within_mm,
            frames: Vec::new(),
        };
        manifest.save(dir)?;
        Ok(FrameRecorder {
            inner,
            dir: dir.to_path_buf(),
            manifest,
        })
    }
}

impl Camera for FrameRecorder<'_> {
    fn model(&self) -> &CameraModel {
        self.inner.model()
    }

    fn grab(&mut self, centre_in_machine: Vec2) -> Result<Frame, CameraError> {
        let frame = self.inner.grab(centre_in_machine)?;
        let file = format!("frame-{:04}.png", self.manifest.frames.len() + 1);
        frame.image.save(&self.dir.join(&file))?;
        self.manifest.frames.push(FrameEntry {
            file,
            x_mm: centre_in_machine.x,
            y_mm: centre_in_machine.y,
        });
        self.manifest.save(&self.dir)?;
        Ok(frame)
    }
}

/// A saved scan played back: each frame from its picture, in the manifest's order.
pub struct RecordedCamera {
    dir: PathBuf,
    manifest: FrameManifest,
    next: usize,
}

impl RecordedCamera {
    /// Opens `dir` (checked: [`FrameManifest::load`]); `model` replaces the manifest's
    /// camera (a newer calibration of the same camera), if given.
    pub fn open(dir: &Path, model: Option<CameraModel>) -> Result<RecordedCamera, FramesError> {
        let mut manifest = FrameManifest::load(dir)?;
        if let Some(m) = model {
            if (m.width_px, m.height_px) != (manifest.camera.width_px, manifest.camera.height_px) {
                return Err(FramesError::Manifest {
                    path: dir.join(MANIFEST),
                    why: format!(
                        "the frames are from a {} × {} px camera, the calibration given is for {} × {}",
                        manifest.camera.width_px, manifest.camera.height_px, m.width_px, m.height_px
                    ),
                });
            }
            manifest.camera = m;
        }
        Ok(RecordedCamera {
            dir: dir.to_path_buf(),
            manifest,
            next: 0,
        })
    }

    pub fn manifest(&self) -> &FrameManifest {
        &self.manifest
    }

    /// Where the frames were taken, in order: the positions to scan.
    pub fn positions(&self) -> Vec<Vec2> {
        self.manifest
            .frames
            .iter()
            .map(FrameEntry::centre_in_machine)
            .collect()
    }
}

impl Camera for RecordedCamera {
    fn model(&self) -> &CameraModel {
        &self.manifest.camera
    }

    fn grab(&mut self, centre_in_machine: Vec2) -> Result<Frame, CameraError> {
        let k = self.next;
        let device = self.dir.join(MANIFEST).display().to_string();
        let err = |file: &str, why: String| CameraError::Read {
            device: device.clone(),
            why: format!("frame {} ({file}): {why}", k + 1),
        };
        let Some(entry) = self.manifest.frames.get(k) else {
            return Err(err(
                "-",
                format!(
                    "the scan asks for more frames than the {} saved",
                    self.manifest.frames.len()
                ),
            ));
        };
        if entry.centre_in_machine().dist(centre_in_machine) > 1e-6 {
            return Err(err(
                &entry.file,
                format!(
                    "taken at X {:.3} Y {:.3}, asked for at X {:.3} Y {:.3}: scan the frames' own positions",
                    entry.x_mm, entry.y_mm, centre_in_machine.x, centre_in_machine.y
                ),
            ));
        }
        let image = read_image(&self.dir.join(&entry.file)).map_err(|e| {
            let why = match e {
                CameraError::Read { why, .. } => why,
                other => other.to_string(),
            };
            err(&entry.file, why)
        })?;
        let model = &self.manifest.camera;
        if (image.width, image.height) != (model.width_px, model.height_px) {
            return Err(err(
                &entry.file,
                format!(
                    "the picture is {} × {} px, the camera {} × {}",
                    image.width, image.height, model.width_px, model.height_px
                ),
            ));
        }
        check_frame(
            &image,
            &format!("{device}, frame {} ({})", k + 1, entry.file),
        )?;
        self.next += 1;
        Ok(Frame {
            image,
            centre_in_machine,
        })
    }
}
