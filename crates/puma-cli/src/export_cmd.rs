//! `puma export urdf|mjcf`: the model in ROS 2's and MuJoCo's formats, from the parameter set
//! given with `--params`, with the supervisor's speed and torque limits.

use std::io::Write as _;
use std::path::Path;

use anyhow::Context as _;
use puma_export::ExportLimits;
use puma_model::Model;

/// The formats `puma export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// URDF (ROS 2, Pinocchio, RViz, Foxglove): no rotor armature, mean Coulomb friction.
    Urdf,
    /// MJCF (MuJoCo): armature, damping and friction loss per joint, torque motors.
    Mjcf,
}

/// Writes `model` as `format` into `out` (stdout without), the inertia changes an MJCF needed
/// on stderr.
pub fn run(model: &Model, format: Format, out: Option<&Path>) -> anyhow::Result<()> {
    let limits = ExportLimits::supervisor(&puma_hw::IoConfig::puma560());
    let text = match format {
        Format::Urdf => puma_export::urdf::urdf(model, &limits)?,
        Format::Mjcf => {
            let (text, changes) = puma_export::mjcf::mjcf(model, &limits)?;
            for c in changes {
                eprintln!(
                    "puma export: link {} inertia changed for MuJoCo ({}; largest change {:.3e} kg m^2)",
                    c.link,
                    c.note,
                    c.change_norm_kg_m2()
                );
            }
            text
        }
    };
    match out {
        Some(path) => std::fs::write(path, text)
            .with_context(|| format!("--out {}: writing the file", path.display()))?,
        None => std::io::stdout()
            .lock()
            .write_all(text.as_bytes())
            .context("writing to stdout")?,
    }
    Ok(())
}
