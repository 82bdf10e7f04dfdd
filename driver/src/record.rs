//! Rerun recordings (the `re_sdk` crate, pinned to 0.36.3: view them with
//! `pip install rerun-sdk==0.36.3`, then `rerun run.rrd`). Everything is logged in the
//! block frame, in mm, with y negated so that the viewer's y-down 2D view shows the
//! block as the pictures do.
//!
//! Entity paths (stable; tests check them):
//! - `block/walls/single`, `block/walls/double`, `block/outline`: the block map;
//! - `plan/contour`, `plan/cuts`, `plan/knife`, `plan/problems`: the plan;
//! - `machine/head`, `machine/knife`, `machine/plunges`: on the `machine_time` timeline
//!   (the head as the controller reports it; the plunges the twin made);
//! - `machine/plunges_reported`: the plunges where the controller reported the knife at
//!   the bottom (any machine), `twin/head`: where the machine twin has the head at that
//!   moment of the job, `scalars/deviation_mm`: the distance between the two;
//! - `scalars/feed_mm_min`, `scalars/z_mm`, `scalars/cuts_done`, `scalars/damage`;
//! - `camera/frame` (the grey image) and `camera/nodes` (the junctions recognised in it,
//!   image pixels) on the `frame` timeline, and `scan/nodes`, `scan/walls` (the map);
//! - `log`: status and fault messages.

use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{Image, LineStrips2D, Points2D, Scalars, TextLog};
use scenes::geom::Vec2;
use scenes::machine::{Knife, MachineSettings};
use scenes::Block;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot start the Rerun recording ({what}): {why}")]
    Start { what: String, why: String },
    #[error("cannot log {entity} to Rerun: {why}")]
    Log { entity: String, why: String },
}

/// What a plan shows, in the block frame: the part's contours, each cut's knife point,
/// angle and wall, the knife that makes them, and the problem points with their messages.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlanMarks {
    pub contours_mm: Vec<Vec<Vec2>>,
    pub cuts: Vec<CutMark>,
    pub knife: Knife,
    pub problems: Vec<(Vec2, String)>,
}

/// One cut: where the knife's point goes down, the blade's direction, the wall it severs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutMark {
    pub at_mm: Vec2,
    pub knife_deg: f64,
    pub wall: usize,
}

pub const APP_ID: &str = "honeycut";
/// The Rerun SDK version the recordings are written with (viewer: the same).
pub const RERUN_VERSION: &str = "0.36.3";

const SINGLE: [u8; 4] = [170, 170, 170, 255];
const DOUBLE: [u8; 4] = [235, 140, 40, 255];
const CONTOUR: [u8; 4] = [60, 140, 230, 255];
const CUT: [u8; 4] = [40, 200, 90, 255];
const PROBLEM: [u8; 4] = [230, 50, 50, 255];

fn pt(v: Vec2) -> [f32; 2] {
    [v.x as f32, -v.y as f32]
}

/// A recording: a file, a spawned viewer, or a viewer at a gRPC address.
pub struct Recorder {
    rec: RecordingStream,
    /// Where the block's origin is in the machine frame.
    origin: Vec2,
    machine: MachineSettings,
}

pub enum Sink<'a> {
    File(&'a Path),
    /// Spawn a viewer (the `rerun` executable on PATH), or connect to the one running.
    Spawn,
    /// A viewer listening at this gRPC URL (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(&'a str),
}

impl Recorder {
    pub fn new(sink: Sink<'_>, machine: &MachineSettings) -> Result<Recorder, RecordError> {
        let builder = RecordingStreamBuilder::new(APP_ID);
        let (what, rec) = match sink {
            Sink::File(p) => (format!("file {}", p.display()), builder.save(p)),
            Sink::Spawn => ("spawning a viewer".to_string(), builder.spawn()),
            Sink::Connect(url) => (
                format!("viewer at {url}"),
                builder.connect_grpc_opts(url.to_string()),
            ),
        };
        let rec = rec.map_err(|e| RecordError::Start {
            what,
            why: e.to_string(),
        })?;
        Ok(Recorder {
            rec,
            origin: Vec2::new(machine.block_origin_mm[0], machine.block_origin_mm[1]),
            machine: machine.clone(),
        })
    }

    fn log(
        &self,
        entity: &str,
        what: &impl re_sdk::AsComponents,
        fixed: bool,
    ) -> Result<(), RecordError> {
        let r = if fixed {
            self.rec.log_static(entity, what)
        } else {
            self.rec.log(entity, what)
        };
        r.map_err(|e| RecordError::Log {
            entity: entity.to_string(),
            why: e.to_string(),
        })
    }

    /// The block: single walls grey, double walls orange, the outline.
    pub fn block(&self, block: &Block) -> Result<(), RecordError> {
        for (double, entity, color, radius) in [
            (false, "block/walls/single", SINGLE, 0.05f32),
            (true, "block/walls/double", DOUBLE, 0.1),
        ] {
            let strips: Vec<Vec<[f32; 2]>> = block
                .walls
                .iter()
                .filter(|w| w.double == double)
                .map(|w| w.points.iter().map(|p| pt(*p)).collect())
                .collect();
            self.log(
                entity,
                &LineStrips2D::new(strips)
                    .with_colors([color])
                    .with_radii([radius]),
                true,
            )?;
        }
        let mut outline: Vec<[f32; 2]> = block.outline.iter().map(|p| pt(*p)).collect();
        if let Some(first) = outline.first().copied() {
            outline.push(first);
        }
        self.log(
            "block/outline",
            &LineStrips2D::new([outline]).with_colors([[255, 255, 255, 255]]),
            true,
        )
    }

    /// The plan: contours, cuts with knife footprints and angles, problem points.
    pub fn plan(&self, plan: &PlanMarks) -> Result<(), RecordError> {
        let contours: Vec<Vec<[f32; 2]>> = plan
            .contours_mm
            .iter()
            .map(|c| {
                let mut v: Vec<[f32; 2]> = c.iter().map(|p| pt(*p)).collect();
                if let Some(f) = v.first().copied() {
                    v.push(f);
                }
                v
            })
            .collect();
        self.log(
            "plan/contour",
            &LineStrips2D::new(contours).with_colors([CONTOUR]),
            true,
        )?;
        let points: Vec<[f32; 2]> = plan.cuts.iter().map(|c| pt(c.at_mm)).collect();
        let labels: Vec<String> = plan
            .cuts
            .iter()
            .enumerate()
            .map(|(i, c)| format!("cut {i}: wall {}, {:.1}°", c.wall, c.knife_deg))
            .collect();
        self.log(
            "plan/cuts",
            &Points2D::new(points)
                .with_colors([CUT])
                .with_radii([0.3f32])
                .with_labels(labels)
                .with_show_labels(false),
            true,
        )?;
        let footprints: Vec<Vec<[f32; 2]>> = plan
            .cuts
            .iter()
            .map(|c| {
                let centre = c.at_mm;
                let along = Vec2::from_angle(c.knife_deg.to_radians());
                let (u, v) = (
                    along * (0.5 * plan.knife.width_mm),
                    along.perp() * (0.5 * plan.knife.thickness_mm),
                );
                [u + v, u - v, -u - v, -u + v, u + v]
                    .iter()
                    .map(|d| pt(centre + *d))
                    .collect()
            })
            .collect();
        self.log(
            "plan/knife",
            &LineStrips2D::new(footprints).with_colors([CUT]),
            true,
        )?;
        let problems: Vec<[f32; 2]> = plan.problems.iter().map(|(at, _)| pt(*at)).collect();
        let messages: Vec<String> = plan.problems.iter().map(|(_, m)| m.clone()).collect();
        self.log(
            "plan/problems",
            &Points2D::new(problems)
                .with_colors([PROBLEM])
                .with_radii([1.0f32])
                .with_labels(messages),
            true,
        )
    }

    /// The head at machine time `t_s` from its position in work coordinates (the
    /// program's frame): its centre and the knife point (block frame), feed and Z.
    pub fn head(&self, t_s: f64, work_mm: [f64; 4], feed_mm_min: f64) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        let head = Vec2::new(work_mm[0], work_mm[1]);
        let knife = self.machine.knife_for_head(head, work_mm[3]);
        self.log(
            "machine/head",
            &Points2D::new([pt(head - self.origin)]).with_radii([2.0f32]),
            false,
        )?;
        let down = work_mm[2] < 0.0;
        self.log(
            "machine/knife",
            &Points2D::new([pt(knife - self.origin)])
                .with_radii([if down { 1.0f32 } else { 0.5 }])
                .with_colors([if down { PROBLEM } else { CUT }]),
            false,
        )?;
        self.log("scalars/feed_mm_min", &Scalars::single(feed_mm_min), false)?;
        self.log("scalars/z_mm", &Scalars::single(work_mm[2]), false)
    }

    /// Cuts done so far at machine time `t_s`.
    pub fn cuts_done(&self, t_s: f64, done: usize) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        self.log("scalars/cuts_done", &Scalars::single(done as f64), false)
    }

    /// Every plunge carried out so far (block frame).
    pub fn plunges(&self, t_s: f64, knife_in_block: &[Vec2]) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        let pts: Vec<[f32; 2]> = knife_in_block.iter().map(|p| pt(*p)).collect();
        self.log(
            "machine/plunges",
            &Points2D::new(pts).with_colors([CUT]).with_radii([0.6f32]),
            false,
        )
    }

    /// Where the machine twin has the head at machine time `t_s` of the job, and how far
    /// the reported head is from it.
    pub fn twin_head(
        &self,
        t_s: f64,
        expected: [f64; 4],
        deviation_mm: f64,
    ) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        let head = Vec2::new(expected[0], expected[1]);
        self.log(
            "twin/head",
            &Points2D::new([pt(head - self.origin)])
                .with_radii([2.0f32])
                .with_colors([CONTOUR]),
            false,
        )?;
        self.log(
            "scalars/deviation_mm",
            &Scalars::single(deviation_mm),
            false,
        )
    }

    /// The plunges so far where the controller reported the knife at the bottom (block
    /// frame).
    pub fn reported_plunges(&self, t_s: f64, knife_in_block: &[Vec2]) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        let pts: Vec<[f32; 2]> = knife_in_block.iter().map(|p| pt(*p)).collect();
        self.log(
            "machine/plunges_reported",
            &Points2D::new(pts)
                .with_colors([PROBLEM])
                .with_radii([0.8f32]),
            false,
        )
    }

    /// A damage score for cut `index` (a sequence on its own timeline).
    pub fn damage(&self, index: usize, score: f64) -> Result<(), RecordError> {
        self.rec
            .set_time("cut", re_sdk::TimeCell::from_sequence(index as i64));
        self.log("scalars/damage", &Scalars::single(score), false)
    }

    /// A message at machine time `t_s`.
    pub fn text(&self, t_s: f64, level: &str, text: &str) -> Result<(), RecordError> {
        self.rec.set_duration_secs("machine_time", t_s);
        self.log(
            "log",
            &TextLog::new(text.to_string()).with_level(level.to_string()),
            false,
        )
    }

    /// A camera frame (grey, row-major) and the nodes recognised in it (image pixels).
    pub fn camera_frame(
        &self,
        index: usize,
        width: usize,
        height: usize,
        grey: &[u8],
        nodes_px: &[Vec2],
    ) -> Result<(), RecordError> {
        self.rec
            .set_time("frame", re_sdk::TimeCell::from_sequence(index as i64));
        self.log(
            "camera/frame",
            &Image::from_l8(grey.to_vec(), [width as u32, height as u32]),
            false,
        )?;
        let pts: Vec<[f32; 2]> = nodes_px.iter().map(|p| [p.x as f32, p.y as f32]).collect();
        self.log(
            "camera/nodes",
            &Points2D::new(pts)
                .with_colors([PROBLEM])
                .with_radii([4.0f32]),
            false,
        )
    }

    /// A scanned map (machine frame): nodes, walls single grey and double orange.
    pub fn scanned(
        &self,
        nodes: &[Vec2],
        walls: &[(usize, usize, bool)],
    ) -> Result<(), RecordError> {
        let shift = |p: Vec2| pt(p - self.origin);
        self.log(
            "scan/nodes",
            &Points2D::new(nodes.iter().map(|p| shift(*p)).collect::<Vec<_>>())
                .with_radii([0.3f32]),
            true,
        )?;
        for (double, entity, color) in [
            (false, "scan/walls/single", SINGLE),
            (true, "scan/walls/double", DOUBLE),
        ] {
            let strips: Vec<Vec<[f32; 2]>> = walls
                .iter()
                .filter(|w| w.2 == double)
                .map(|w| vec![shift(nodes[w.0]), shift(nodes[w.1])])
                .collect();
            self.log(
                entity,
                &LineStrips2D::new(strips).with_colors([color]),
                true,
            )?;
        }
        Ok(())
    }

    /// Writes out everything logged (the file is complete when the recorder is dropped).
    pub fn flush(&self) {
        let _ = self.rec.flush_blocking();
    }
}
