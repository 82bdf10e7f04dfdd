//! A machine held open between steps: the console's connection. Connect, home, jog and
//! the job itself go over one link, so nothing between them re-opens the port (a board
//! that restarts when its port opens, an Arduino's GRBL, would forget it was homed) or
//! soft-resets the controller, and the in-process twin keeps where it stands, what it
//! was homed to and the walls it has severed. The CLI's commands are one step each and
//! open a link of their own ([`Link::default`]).

use crate::target::{Opened, Target};
use driver::machine::{AlreadyConnected, ControllerInfo};
use scenes::machine::{Knife, MachineSettings};
use scenes::Block;

/// The connection a session holds: none, or one machine and what it said on connecting.
#[derive(Default)]
pub struct Link {
    held: Option<Held>,
}

pub(crate) struct Held {
    target: Target,
    pub(crate) opened: Opened,
    /// What the controller said when this link connected; None until it has (a job's
    /// runner connects itself the first time).
    info: Option<ControllerInfo>,
}

/// The same machine: the twin with the same injected faults (its pace may change), or
/// the same port at the same rate.
fn same_machine(a: &Target, b: &Target) -> bool {
    match (a, b) {
        (Target::Twin { faults: fa, .. }, Target::Twin { faults: fb, .. }) => fa == fb,
        (Target::Port { port: pa, baud: ba }, Target::Port { port: pb, baud: bb }) => {
            pa == pb && ba == bb
        }
        _ => false,
    }
}

impl Link {
    /// Whether a machine is held, and which.
    pub fn target(&self) -> Option<&Target> {
        self.held.as_ref().map(|h| &h.target)
    }

    /// Whether the held machine has connected (said what it is).
    pub fn connected(&self) -> bool {
        self.held.as_ref().is_some_and(|h| h.info.is_some())
    }

    /// The held machine, if any.
    pub(crate) fn held_mut(&mut self) -> Option<&mut Held> {
        self.held.as_mut()
    }

    /// Closes the link (the port is released; the twin is dropped).
    pub fn close(&mut self) {
        self.held = None;
    }

    /// The machine `target` names: the one held when it is the same machine, else a new
    /// one (the old link closed first). The twin is given the pace in `target`, the
    /// watchdog, and the block and knife its plunges cut.
    pub(crate) fn machine_for(
        &mut self,
        target: &Target,
        machine: &MachineSettings,
        knife: Knife,
        block: Option<Block>,
        watchdog_s: f64,
    ) -> &mut Held {
        let held = match self.held.take() {
            Some(mut h) if same_machine(&h.target, target) => {
                h.target = target.clone();
                h.opened.pace(target, watchdog_s);
                if let Opened::Twin(t) = &mut h.opened {
                    t.controller_mut().cut_into(block, knife);
                }
                h
            }
            other => {
                // Another machine: the old link is closed before the new one opens.
                drop(other);
                Held {
                    target: target.clone(),
                    opened: Opened::open(target, machine, knife, block, watchdog_s),
                    info: None,
                }
            }
        };
        self.held.insert(held)
    }
}

impl Held {
    /// The machine, connected: on the first use it connects (banner, `$I`, `$$`); later
    /// the link stays as it is and the runner's own connect only checks it answers.
    pub(crate) fn connected(
        &mut self,
    ) -> Result<AlreadyConnected<'_>, driver::machine::MachineError> {
        let info = match &self.info {
            Some(i) => i.clone(),
            None => {
                let i = self.opened.machine().connect()?;
                self.info = Some(i.clone());
                i
            }
        };
        Ok(AlreadyConnected {
            machine: self.opened.machine(),
            info,
        })
    }

    /// After a failed step: a controller that still answers keeps its link; one that does
    /// not is connected afresh next time.
    pub(crate) fn after_failure(&mut self) {
        if self.opened.machine().status().is_err() {
            self.info = None;
        }
    }

    /// Whether this link has connected.
    pub(crate) fn is_connected(&self) -> bool {
        self.info.is_some()
    }
}

/// Closes the held link when a step fails on a machine that no longer answers (so the
/// next step opens the port afresh), keeps it otherwise.
pub(crate) fn settle(link: &mut Link) {
    if let Some(h) = link.held.as_mut() {
        h.after_failure();
        if !h.is_connected() && matches!(h.target, Target::Port { .. }) {
            link.held = None;
        }
    }
}
