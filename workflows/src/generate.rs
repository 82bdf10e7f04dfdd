//! `generate`: a synthetic irregular block (HOBE process), checked and saved.

use crate::error::{read_json, refuse};
use crate::progress::{Progress, Step};
use crate::text::stats_text;
use crate::Result;
use scenes::generate::{GeneratorParams, Preset};
use scenes::stats::BlockStats;
use scenes::Block;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What block to generate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenerateRequest {
    /// The parameter preset (ignored when `params` is given).
    pub preset: Preset,
    /// JSON file of generator parameters that replace the preset's.
    pub params: Option<PathBuf>,
    /// The same seed gives the same block, byte for byte.
    pub seed: u64,
    pub size_mm: [f64; 2],
    /// Where to write the block map.
    pub output: PathBuf,
}

impl Default for GenerateRequest {
    fn default() -> Self {
        GenerateRequest {
            preset: Preset::Typical,
            params: None,
            seed: 1,
            size_mm: [1000.0, 800.0],
            output: PathBuf::from("block.json"),
        }
    }
}

/// What was generated.
#[derive(Clone, Debug, Serialize)]
pub struct GenerateReport {
    pub output: PathBuf,
    pub preset: String,
    pub seed: u64,
    pub size_mm: [f64; 2],
    pub dents: usize,
    pub stats: BlockStats,
    /// The block itself, as written to `output` (a caller holding it need not read it back).
    #[serde(skip)]
    pub block: Block,
}

/// The generator parameters a request means: its file's, or its preset's.
pub fn params_of(r: &GenerateRequest) -> Result<GeneratorParams> {
    match &r.params {
        Some(p) => read_json(p, "generator parameters"),
        None => Ok(r.preset.params()),
    }
}

/// Generates the block, checks it as any loaded map is checked, and writes it.
pub fn generate(r: &GenerateRequest, progress: &dyn Progress) -> Result<GenerateReport> {
    let params = params_of(r)?;
    let step = Step::new(progress, "generating block", None);
    let g = scenes::generate::generate(&params, r.size_mm[0], r.size_mm[1], r.seed)?;
    let problems = g.block.problems();
    if let Some(p) = problems.first() {
        refuse!(
            "the generator made an invalid block (a bug; please report the preset, seed and size): {p}"
        );
    }
    g.block.save(&r.output)?;
    drop(step);
    Ok(GenerateReport {
        output: r.output.clone(),
        preset: if r.params.is_some() {
            "custom".into()
        } else {
            r.preset.to_string()
        },
        seed: r.seed,
        size_mm: r.size_mm,
        dents: g.dents.len(),
        stats: BlockStats::of(&g.block),
        block: g.block,
    })
}

impl std::fmt::Display for GenerateReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "generated {} block {} × {} mm (seed {}) → {}\n  {} dent(s)\n{}",
            self.preset,
            self.size_mm[0],
            self.size_mm[1],
            self.seed,
            self.output.display(),
            self.dents,
            stats_text(&self.stats)
        )
    }
}
