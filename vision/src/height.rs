//! Where the camera stands over a block of a given height, and the parallax where the
//! scan takes nodes.

use crate::camera::CameraModel;
use scenes::geom::Vec2;

/// Where the camera must be for a block of a given height (the paper: "take into account
/// the parameters of the honeycomb block in order to control the height of the machine
/// vision camera"): the lens focused on the block's top face, so the top edges are sharp
/// at the camera's scale, and how far a wall's foot appears from its top edge where the
/// scan takes nodes (the parallax).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScanHeight {
    pub block_height_mm: f64,
    /// The pinhole over the block's top face (the focus distance) and over the table.
    pub over_top_mm: f64,
    pub over_table_mm: f64,
    /// How far a wall's foot appears from its top edge at the farthest corner of the
    /// area where nodes are taken (`border_mm` inside the frame), mm on the top face.
    pub parallax_mm: f64,
    /// What recognition was measured to handle with this light and foil, mm.
    pub parallax_handled_mm: f64,
    /// Nodes are taken only this close to each frame's centre (top face, mm), where the
    /// feet appear within what recognition handles: the frames then stand closer
    /// ([`ScanHeight::taking_within`]). `None`: all of the frame but its border band.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub take_within_mm: Option<f64>,
}

impl ScanHeight {
    pub fn plan(
        model: &CameraModel,
        block_height_mm: f64,
        border_mm: f64,
        parallax_handled_mm: f64,
    ) -> ScanHeight {
        let over_top = model.working_distance_mm();
        let half = model.view_mm() * 0.5;
        let corner = Vec2::new((half.x - border_mm).max(0.0), (half.y - border_mm).max(0.0));
        ScanHeight {
            block_height_mm,
            over_top_mm: over_top,
            over_table_mm: over_top + block_height_mm,
            parallax_mm: block_height_mm * corner.norm() / over_top,
            parallax_handled_mm,
            take_within_mm: None,
        }
    }

    pub fn within(&self) -> bool {
        // A plan taking nodes at exactly the radius handled is within (rounding aside).
        self.parallax_mm <= self.parallax_handled_mm + 1e-9
    }

    /// How far from a frame's centre (top face, mm) the feet appear within what
    /// recognition handles: parallax = block height × distance / height over the top.
    pub fn radius_handled_mm(&self) -> f64 {
        if self.block_height_mm > 0.0 {
            self.parallax_handled_mm * self.over_top_mm / self.block_height_mm
        } else {
            f64::INFINITY
        }
    }

    /// This plan with nodes taken only within `radius_mm` of each frame's centre (never
    /// farther than the border band allows): the parallax where nodes are taken is then
    /// the feet's offset at that radius.
    pub fn taking_within(&self, radius_mm: f64) -> ScanHeight {
        let radius_mm = radius_mm.max(0.0);
        let r =
            (self.parallax_mm * self.over_top_mm / self.block_height_mm.max(1e-9)).min(radius_mm);
        ScanHeight {
            parallax_mm: self.block_height_mm * r / self.over_top_mm,
            take_within_mm: Some(radius_mm),
            ..self.clone()
        }
    }
}
