//! How the block is lit and what its foil is: what the twin camera renders, and what
//! recognition was measured to handle.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Light {
    /// A ring light round the lens.
    #[default]
    Ring,
    /// A diffuse dome over the block.
    Diffuse,
}

/// The foil's surface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Surface {
    /// Aluminium: top edges glint, faces darker.
    #[default]
    Aluminium,
    /// Aramid paper (Nomex): matte.
    Aramid,
}
